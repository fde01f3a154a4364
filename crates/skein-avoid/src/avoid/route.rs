//! The way flown while the roadmap plans ([`crate::plan`]): a velocity loop
//! towards the way's first waypoint in place of the formation's horizontal
//! command.

use super::{AvoidanceConfig, Avoider, Kinematics};
use crate::plan::{Roadmap, Route};
use crate::world::ObstacleMap;
use nalgebra::Vector3;

/// The way is planned again this often (s), and whenever its waypoint is reached
/// within [`WAYPOINT_REACHED_M`].
const REPLAN_PERIOD_S: f64 = 0.05;
const WAYPOINT_REACHED_M: f64 = 0.1;
/// The velocity loop that flies the way: its gain is this over the vehicle's
/// response lag (a quarter of the lag's bandwidth: well damped through it),
/// capped at [`ROUTE_GAIN_MAX_PER_S`].
const ROUTE_GAIN_LAG: f64 = 0.25;
const ROUTE_GAIN_MAX_PER_S: f64 = 2.0;
/// The speed on the way is at most this times gain × clearance: a first-order
/// velocity loop turning by θ lags the way by about speed / gain × sin θ, and the
/// roadmap's turns are mostly its polygons' 30°.
const ROUTE_TURN_FACTOR: f64 = 1.5;

impl AvoidanceConfig {
    /// The roadmap a UAV of `body_radius_m` with this avoider plans on in `map`,
    /// where `planner` asks for one ([`Roadmap::wanted`]): planned with the
    /// influence range (a way clear of the repulsion) and, where that has none or
    /// a far longer one, with twice the barrier clearance, capped at the influence
    /// range (a narrow way that leaves the barrier room for the tracking error).
    pub fn roadmap(&self, map: &ObstacleMap, body_radius_m: f64) -> Option<Roadmap> {
        Roadmap::wanted(self.planner, map, body_radius_m, self.min_clearance_m).then(|| {
            let narrow_m = (2.0 * self.min_clearance_m).min(self.influence_range_m);
            Roadmap::new(
                map,
                &[
                    body_radius_m + self.influence_range_m,
                    body_radius_m + narrow_m,
                ],
            )
        })
    }
}

impl Avoider {
    /// The gain of the velocity loop that flies a way (1/s).
    pub(super) fn route_gain_per_s(&self) -> f64 {
        match self.limits.response_lag_s {
            lag if lag > 0.0 => (ROUTE_GAIN_LAG / lag).min(ROUTE_GAIN_MAX_PER_S),
            _ => ROUTE_GAIN_MAX_PER_S,
        }
    }

    /// The fastest a way keeping `clearance_m` is flown (m/s): no faster than
    /// the velocity loop can turn within the clearance (it lags the way by speed
    /// / gain at a corner), nor than the speed allowed near obstacles.
    pub(super) fn way_speed_mps(&self, clearance_m: f64) -> f64 {
        (self.cfg.max_speed_near_mps).min(ROUTE_TURN_FACTOR * self.route_gain_per_s() * clearance_m)
    }

    /// The command that flies the roadmap's way while the slot is behind
    /// something: a velocity loop towards the way's first waypoint at the speed
    /// allowed near obstacles (less where the way ends sooner than that speed
    /// brakes), the formation's vertical command kept, with the clearance the way
    /// keeps; `None` on the straight way.
    pub(super) fn follow_route(
        &mut self,
        t_s: f64,
        own: &Kinematics,
        goal_m: &Vector3<f64>,
        nominal_mps2: &Vector3<f64>,
    ) -> Option<(Vector3<f64>, f64)> {
        let roadmap = self.roadmap.as_ref()?;
        let p = own.position_m.xy();
        let stale = self.route.is_none_or(|(t0, r)| {
            t_s - t0 >= REPLAN_PERIOD_S - 1e-9
                || matches!(r, Route::Via { waypoint_m, .. } if (waypoint_m - p).norm() < WAYPOINT_REACHED_M)
        });
        if stale {
            self.route = Some((t_s, roadmap.route(&p, &goal_m.xy())));
        }
        let Some((
            _,
            Route::Via {
                waypoint_m,
                length_m,
                margin_m,
            },
        )) = self.route
        else {
            return None;
        };
        let cfg = &self.cfg;
        let to = waypoint_m - p;
        let gain = self.route_gain_per_s();
        // The way's speed; slower where the way ends sooner than that speed
        // brakes, and in its last metres a position loop a quarter as fast as the
        // velocity loop.
        let clearance_m = margin_m - self.body_radius_m;
        let speed = self
            .way_speed_mps(clearance_m)
            .min((cfg.braking_accel_mps2 * length_m).sqrt())
            .min(0.25 * gain * length_m);
        let wanted = if to.norm() > 1e-9 {
            to.normalize() * speed
        } else {
            to
        };
        let a = (wanted - own.velocity_mps.xy()) * gain;
        Some((Vector3::new(a.x, a.y, nominal_mps2.z), clearance_m))
    }
}
