//! Pre-planned reference trajectories of the virtual leader (the paper's X_0).
//!
//! Each trajectory gives position, velocity and acceleration at any time, so the
//! controllers can feed the leader's acceleration forward. Speeds ramp with a cubic
//! smoothstep, so velocity and acceleration are continuous everywhere.
//!
//! World frame: x east, y north, z up. Course angles are measured clockwise from
//! north, so a course of 90° flies along +x.

use nalgebra::Vector3;
pub use skein_math::reference::ReferenceSample;

/// Errors in trajectory definitions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("`{field}` is invalid: {reason}")]
    Invalid { field: &'static str, reason: String },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> TrajectoryError {
    TrajectoryError::Invalid {
        field,
        reason: reason.into(),
    }
}

/// Speed that rises from 0 to `speed` over `ramp_s` with `h(x) = 3x² − 2x³`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedRamp {
    pub speed_mps: f64,
    pub ramp_s: f64,
}

impl SpeedRamp {
    /// Distance, speed and acceleration along the path at time `t` (≥ 0).
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (v, tr) = (self.speed_mps, self.ramp_s);
        if t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if tr <= 0.0 {
            return (v * t, v, 0.0);
        }
        if t < tr {
            let x = t / tr;
            let s = v * tr * (x * x * x - 0.5 * x * x * x * x);
            let sd = v * (3.0 * x * x - 2.0 * x * x * x);
            let sdd = v / tr * 6.0 * x * (1.0 - x);
            (s, sd, sdd)
        } else {
            (v * tr * 0.5 + v * (t - tr), v, 0.0)
        }
    }
}

/// A rest-to-rest move over `length_m`: ramp up, cruise, ramp down.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RestToRest {
    length_m: f64,
    ramp: SpeedRamp,
    duration_s: f64,
}

impl RestToRest {
    fn new(length_m: f64, speed_mps: f64, ramp_s: f64) -> Self {
        // Ramp up and down each cover speed·ramp/2; shorter moves lower the peak speed.
        let peak = if ramp_s > 0.0 {
            speed_mps.min(length_m / ramp_s)
        } else {
            speed_mps
        };
        let duration_s = if peak > 0.0 {
            length_m / peak + ramp_s.max(0.0)
        } else {
            0.0
        };
        Self {
            length_m,
            ramp: SpeedRamp {
                speed_mps: peak,
                ramp_s,
            },
            duration_s,
        }
    }

    fn eval(&self, t: f64) -> (f64, f64, f64) {
        if t >= self.duration_s {
            return (self.length_m, 0.0, 0.0);
        }
        let (s_up, v_up, a_up) = self.ramp.eval(t);
        let (s_dn, v_dn, a_dn) = self.ramp.eval(t - (self.duration_s - self.ramp.ramp_s));
        // Superpose a negative ramp that starts ramp_s before the end.
        (s_up - s_dn, v_up - v_dn, a_up - a_dn)
    }
}

/// The leader's pre-planned trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// Stay at one point.
    Hover {
        position_m: Vector3<f64>,
        yaw_rad: f64,
    },
    /// Straight horizontal line from `start_m` at `course_deg` (clockwise from north).
    Line {
        start_m: Vector3<f64>,
        course_deg: f64,
        ramp: SpeedRamp,
        yaw_rad: f64,
    },
    /// Counter-clockwise circle about `center_m` in the horizontal plane.
    Circle {
        center_m: Vector3<f64>,
        radius_m: f64,
        phase_deg: f64,
        ramp: SpeedRamp,
        yaw_rad: f64,
    },
    /// Straight segments between points, each flown rest to rest.
    Waypoints {
        points_m: Vec<Vector3<f64>>,
        segments: Vec<WaypointSegment>,
        hold_s: f64,
        yaw_rad: f64,
    },
}

/// One segment of a waypoint trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointSegment {
    start_s: f64,
    motion: RestToRest,
}

impl Trajectory {
    pub fn hover(position_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Trajectory::Hover {
            position_m,
            yaw_rad,
        }
    }

    pub fn line(
        start_m: Vector3<f64>,
        speed_mps: f64,
        course_deg: f64,
        ramp_s: f64,
        yaw_rad: f64,
    ) -> Result<Self, TrajectoryError> {
        check_speed(speed_mps, ramp_s)?;
        Ok(Trajectory::Line {
            start_m,
            course_deg,
            ramp: SpeedRamp { speed_mps, ramp_s },
            yaw_rad,
        })
    }

    pub fn circle(
        center_m: Vector3<f64>,
        radius_m: f64,
        speed_mps: f64,
        phase_deg: f64,
        ramp_s: f64,
        yaw_rad: f64,
    ) -> Result<Self, TrajectoryError> {
        check_speed(speed_mps, ramp_s)?;
        if !(radius_m > 0.0 && radius_m.is_finite()) {
            return Err(invalid(
                "radius_m",
                format!("must be positive, got {radius_m}"),
            ));
        }
        Ok(Trajectory::Circle {
            center_m,
            radius_m,
            phase_deg,
            ramp: SpeedRamp { speed_mps, ramp_s },
            yaw_rad,
        })
    }

    pub fn waypoints(
        points_m: Vec<Vector3<f64>>,
        speed_mps: f64,
        ramp_s: f64,
        hold_s: f64,
        yaw_rad: f64,
    ) -> Result<Self, TrajectoryError> {
        check_speed(speed_mps, ramp_s)?;
        if speed_mps <= 0.0 {
            return Err(invalid("speed_mps", "must be positive for waypoints"));
        }
        if points_m.len() < 2 {
            return Err(invalid(
                "points_m",
                format!("needs at least two points, got {}", points_m.len()),
            ));
        }
        if !(hold_s >= 0.0 && hold_s.is_finite()) {
            return Err(invalid(
                "hold_s",
                format!("must be non-negative, got {hold_s}"),
            ));
        }
        let mut segments = Vec::with_capacity(points_m.len() - 1);
        let mut t = 0.0;
        for (i, pair) in points_m.windows(2).enumerate() {
            let length = (pair[1] - pair[0]).norm();
            if length < 1e-9 {
                return Err(invalid(
                    "points_m",
                    format!("points {i} and {} coincide", i + 1),
                ));
            }
            let motion = RestToRest::new(length, speed_mps, ramp_s);
            segments.push(WaypointSegment { start_s: t, motion });
            t += motion.duration_s + hold_s;
        }
        Ok(Trajectory::Waypoints {
            points_m,
            segments,
            hold_s,
            yaw_rad,
        })
    }

    /// Where the trajectory starts.
    pub fn start_m(&self) -> Vector3<f64> {
        self.sample(0.0).position_m
    }

    /// Nominal cruise speed (0 for hover).
    pub fn cruise_speed_mps(&self) -> f64 {
        match self {
            Trajectory::Hover { .. } => 0.0,
            Trajectory::Line { ramp, .. } | Trajectory::Circle { ramp, .. } => ramp.speed_mps,
            Trajectory::Waypoints { segments, .. } => segments
                .iter()
                .map(|s| s.motion.ramp.speed_mps)
                .fold(0.0, f64::max),
        }
    }

    /// Time at which the trajectory comes to rest for good (None if it never does).
    pub fn end_time_s(&self) -> Option<f64> {
        match self {
            Trajectory::Hover { .. } => Some(0.0),
            Trajectory::Line { .. } | Trajectory::Circle { .. } => None,
            Trajectory::Waypoints { segments, .. } => {
                segments.last().map(|s| s.start_s + s.motion.duration_s)
            }
        }
    }

    /// Position, velocity, acceleration and yaw at time `t_s`.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        match self {
            Trajectory::Hover {
                position_m,
                yaw_rad,
            } => ReferenceSample {
                position_m: *position_m,
                velocity_mps: Vector3::zeros(),
                accel_mps2: Vector3::zeros(),
                yaw_rad: *yaw_rad,
            },
            Trajectory::Line {
                start_m,
                course_deg,
                ramp,
                yaw_rad,
            } => {
                let (s, v, a) = ramp.eval(t_s);
                let c = course_deg.to_radians();
                let dir = Vector3::new(c.sin(), c.cos(), 0.0);
                ReferenceSample {
                    position_m: start_m + dir * s,
                    velocity_mps: dir * v,
                    accel_mps2: dir * a,
                    yaw_rad: *yaw_rad,
                }
            }
            Trajectory::Circle {
                center_m,
                radius_m,
                phase_deg,
                ramp,
                yaw_rad,
            } => {
                let (s, v, a) = ramp.eval(t_s);
                let th = phase_deg.to_radians() + s / radius_m;
                let radial = Vector3::new(th.cos(), th.sin(), 0.0);
                let tangent = Vector3::new(-th.sin(), th.cos(), 0.0);
                ReferenceSample {
                    position_m: center_m + radial * *radius_m,
                    velocity_mps: tangent * v,
                    accel_mps2: tangent * a - radial * (v * v / radius_m),
                    yaw_rad: *yaw_rad,
                }
            }
            Trajectory::Waypoints {
                points_m,
                segments,
                yaw_rad,
                ..
            } => {
                let idx = segments
                    .partition_point(|s| s.start_s <= t_s)
                    .saturating_sub(1);
                let seg = &segments[idx];
                let (s, v, a) = seg.motion.eval(t_s - seg.start_s);
                let (p0, p1) = (points_m[idx], points_m[idx + 1]);
                let dir = (p1 - p0) / seg.motion.length_m;
                ReferenceSample {
                    position_m: p0 + dir * s,
                    velocity_mps: dir * v,
                    accel_mps2: dir * a,
                    yaw_rad: *yaw_rad,
                }
            }
        }
    }
}

fn check_speed(speed_mps: f64, ramp_s: f64) -> Result<(), TrajectoryError> {
    if !(speed_mps >= 0.0 && speed_mps.is_finite()) {
        return Err(invalid(
            "speed_mps",
            format!("must be a non-negative number, got {speed_mps}"),
        ));
    }
    if !(ramp_s >= 0.0 && ramp_s.is_finite()) {
        return Err(invalid(
            "ramp_s",
            format!("must be a non-negative number, got {ramp_s}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Velocity and acceleration must be the derivatives of position.
    fn check_derivatives(traj: &Trajectory, t_end: f64) {
        let h = 1e-5;
        let mut t = 0.013;
        while t < t_end {
            let a = traj.sample(t - h);
            let b = traj.sample(t + h);
            let m = traj.sample(t);
            let v_num = (b.position_m - a.position_m) / (2.0 * h);
            let a_num = (b.velocity_mps - a.velocity_mps) / (2.0 * h);
            assert!(
                (v_num - m.velocity_mps).norm() < 1e-4,
                "v at {t}: {v_num} vs {}",
                m.velocity_mps
            );
            assert!(
                (a_num - m.accel_mps2).norm() < 1e-3,
                "a at {t}: {a_num} vs {}",
                m.accel_mps2
            );
            t += 0.0731;
        }
    }

    #[test]
    fn line_at_course_90_flies_east_at_speed() {
        let traj = Trajectory::line(Vector3::new(0.0, 0.0, 10.0), 25.0, 90.0, 5.0, 0.0).unwrap();
        let s = traj.sample(20.0);
        assert!((s.velocity_mps - Vector3::new(25.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((s.position_m.x - (25.0 * 2.5 + 25.0 * 15.0)).abs() < 1e-9);
        check_derivatives(&traj, 12.0);
    }

    #[test]
    fn circle_derivatives_and_radius() {
        let traj =
            Trajectory::circle(Vector3::new(1.0, 2.0, 5.0), 10.0, 2.0, 30.0, 3.0, 0.0).unwrap();
        check_derivatives(&traj, 20.0);
        let s = traj.sample(17.0);
        assert!(((s.position_m - Vector3::new(1.0, 2.0, 5.0)).norm() - 10.0).abs() < 1e-9);
        assert!((s.accel_mps2.norm() - 0.4).abs() < 1e-9);
    }

    #[test]
    fn waypoints_visit_every_point_and_stop_at_the_end() {
        let pts = vec![
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(10.0, 0.0, 5.0),
            Vector3::new(10.0, 10.0, 8.0),
        ];
        let traj = Trajectory::waypoints(pts.clone(), 2.0, 2.0, 0.0, 0.0).unwrap();
        check_derivatives(&traj, 15.0);
        let end = traj.end_time_s().unwrap();
        let first = (pts[1] - pts[0]).norm() / 2.0 + 2.0;
        assert!((traj.sample(first).position_m - pts[1]).norm() < 1e-9);
        assert!((traj.sample(end + 1.0).position_m - pts[2]).norm() < 1e-9);
        assert_eq!(traj.sample(end + 1.0).velocity_mps, Vector3::zeros());
        // Cruise speed is reached and never exceeded.
        let vmax = (0..2000)
            .map(|k| traj.sample(k as f64 * 0.01).velocity_mps.norm())
            .fold(0.0, f64::max);
        assert!((vmax - 2.0).abs() < 1e-6, "{vmax}");
    }

    #[test]
    fn rejects_bad_definitions() {
        assert!(Trajectory::waypoints(vec![Vector3::zeros()], 1.0, 1.0, 0.0, 0.0).is_err());
        assert!(Trajectory::waypoints(
            vec![Vector3::zeros(), Vector3::zeros()],
            1.0,
            1.0,
            0.0,
            0.0
        )
        .is_err());
        assert!(Trajectory::line(Vector3::zeros(), f64::NAN, 0.0, 1.0, 0.0).is_err());
        assert!(Trajectory::circle(Vector3::zeros(), 0.0, 1.0, 0.0, 1.0, 0.0).is_err());
    }

    proptest! {
        #[test]
        fn short_segments_stay_continuous(len in 0.05..30.0f64, speed in 0.2..10.0f64, ramp in 0.0..4.0f64) {
            let traj = Trajectory::waypoints(vec![Vector3::zeros(), Vector3::new(len, 0.0, 0.0)], speed, ramp, 0.0, 0.0).unwrap();
            let end = traj.end_time_s().unwrap();
            prop_assert!((traj.sample(end).position_m.x - len).abs() < 1e-9);
            let vmax = (0..=400).map(|k| traj.sample(end * k as f64 / 400.0).velocity_mps.x).fold(f64::MIN, f64::max);
            prop_assert!(vmax <= speed + 1e-9);
            let vmin = (0..=400).map(|k| traj.sample(end * k as f64 / 400.0).velocity_mps.x).fold(f64::MAX, f64::min);
            prop_assert!(vmin >= -1e-9);
        }
    }
}
