//! The per-UAV avoider: it shapes the formation controller's acceleration command
//! so the UAV keeps clear of obstacles and of the other UAVs (§3.1).
//!
//! - **APF** (the paper's method): the formation command is the attraction to the
//!   UAV's slot; Khatib's repulsion `k (1/ρ − 1/ρ₀) / ρ²` pushes along the clearance
//!   gradient from every obstacle whose surface is within the influence range ρ₀,
//!   an approach faster than what can stop at the barrier (`min_clearance_m`) at
//!   `braking_accel_mps2` is braked (not in the paper: Khatib's field alone acts on
//!   position only and lets a fast UAV through), and UAVs closer than the safety
//!   distance (body to body) repel and brake for each other the same way.
//! - **CBF** (beyond the paper): a second-order control barrier function per
//!   obstacle and per nearby UAV, `h = ρ − ρ_min`, `ḧ + 2α ḣ + α² h ≥ 0`, enforced
//!   by projecting the command onto the half-spaces it defines together with the
//!   vehicle's acceleration envelope (a small QP, [`crate::qp`]). Inter-UAV
//!   constraints are shared: each UAV takes half (reciprocal avoidance).
//! - **Stall detection and escape**: a UAV that has barely moved for `stall_time_s`
//!   while something is in range and its slot is farther than `stall_distance_m`
//!   is in a local minimum; it adds a tangential acceleration along the obstacle,
//!   on the side of its slot (ties: always the same side relative to the push, so
//!   that UAVs meeting head-on pass each other; the side flips after a timeout),
//!   until it has closed `escape_progress_m` on its slot.
//! - **Planning** (beyond the paper, [`crate::plan`]): given a roadmap, while the
//!   straight way to the slot is blocked the UAV flies the roadmap's way in place
//!   of the formation's horizontal command (`route`), and no stall is looked for.

mod barrier;
mod route;

use crate::plan::{PlannerMode, Roadmap, Route};
use crate::world::ObstacleMap;
use nalgebra::Vector3;
use skein_vehicle::position::saturate_accel;
use std::sync::Arc;

/// Which shaping runs on the formation command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AvoidanceMethod {
    None,
    Apf,
    Cbf,
    ApfCbf,
}

impl AvoidanceMethod {
    pub fn name(self) -> &'static str {
        match self {
            AvoidanceMethod::None => "none",
            AvoidanceMethod::Apf => "apf",
            AvoidanceMethod::Cbf => "cbf",
            AvoidanceMethod::ApfCbf => "apf+cbf",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "none" => AvoidanceMethod::None,
            "apf" => AvoidanceMethod::Apf,
            "cbf" => AvoidanceMethod::Cbf,
            "apf+cbf" => AvoidanceMethod::ApfCbf,
            _ => return None,
        })
    }

    fn uses_apf(self) -> bool {
        matches!(self, AvoidanceMethod::Apf | AvoidanceMethod::ApfCbf)
    }

    fn uses_cbf(self) -> bool {
        matches!(self, AvoidanceMethod::Cbf | AvoidanceMethod::ApfCbf)
    }
}

/// Parameters of the avoider (scenario `[avoidance]`; defaults in [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidanceConfig {
    pub method: AvoidanceMethod,
    /// ρ₀: obstacle repulsion acts while the clearance (surface to surface) is below.
    pub influence_range_m: f64,
    /// UAVs repel each other while the gap between their bodies is below this.
    pub safety_distance_m: f64,
    /// Khatib gain k of the obstacle repulsion (m³/s²).
    pub repulsion_gain: f64,
    /// The same for the inter-UAV repulsion.
    pub inter_uav_gain: f64,
    /// The approach speed towards anything sensed is limited to what stops at the
    /// barrier with this deceleration (m/s²)...
    pub braking_accel_mps2: f64,
    /// ...the inward acceleration being capped at this gain times the margin to
    /// that speed (1/s).
    pub braking_gain_per_s: f64,
    /// The barrier: clearance (and inter-UAV gap) the CBF keeps (m).
    pub min_clearance_m: f64,
    /// α of the second-order barrier (1/s).
    pub cbf_rate_per_s: f64,
    /// Obstacles and UAVs within this clearance enter the barrier filter (m).
    pub sensing_range_m: f64,
    /// Detect stalls and escape them (off: a plain APF).
    pub escape: bool,
    pub stall_time_s: f64,
    pub stall_speed_mps: f64,
    pub stall_distance_m: f64,
    pub escape_accel_mps2: f64,
    pub escape_timeout_s: f64,
    pub escape_progress_m: f64,
    /// Speed limit while anything is within the sensing range (m/s): the APF's
    /// short influence range can only stop a slow UAV.
    pub max_speed_near_mps: f64,
    /// Whether the UAV plans its way round the field ([`crate::plan`]): read by
    /// whoever builds the avoider ([`Roadmap::wanted`]); an avoider plans only
    /// once given a roadmap ([`Avoider::with_roadmap`]).
    pub planner: PlannerMode,
}

impl Default for AvoidanceConfig {
    fn default() -> Self {
        Self {
            method: AvoidanceMethod::Apf,
            influence_range_m: 0.5,
            safety_distance_m: 0.5,
            repulsion_gain: 0.02,
            inter_uav_gain: 0.02,
            braking_accel_mps2: 2.0,
            braking_gain_per_s: 6.0,
            min_clearance_m: 0.1,
            cbf_rate_per_s: 2.0,
            sensing_range_m: 2.0,
            escape: true,
            stall_time_s: 1.0,
            stall_speed_mps: 0.1,
            stall_distance_m: 0.3,
            escape_accel_mps2: 2.0,
            escape_timeout_s: 6.0,
            escape_progress_m: 0.5,
            max_speed_near_mps: 2.0,
            planner: PlannerMode::Auto,
        }
    }
}

impl AvoidanceConfig {
    /// The first field that makes the configuration meaningless, with the reason.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("influence_range_m", self.influence_range_m),
            ("safety_distance_m", self.safety_distance_m),
            ("cbf_rate_per_s", self.cbf_rate_per_s),
            ("braking_accel_mps2", self.braking_accel_mps2),
            ("sensing_range_m", self.sensing_range_m),
            ("stall_time_s", self.stall_time_s),
            ("stall_speed_mps", self.stall_speed_mps),
            ("escape_timeout_s", self.escape_timeout_s),
            ("escape_progress_m", self.escape_progress_m),
            ("max_speed_near_mps", self.max_speed_near_mps),
        ];
        let non_negative = [
            ("repulsion_gain", self.repulsion_gain),
            ("inter_uav_gain", self.inter_uav_gain),
            ("braking_gain_per_s", self.braking_gain_per_s),
            ("min_clearance_m", self.min_clearance_m),
            ("stall_distance_m", self.stall_distance_m),
            ("escape_accel_mps2", self.escape_accel_mps2),
        ];
        for (f, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((f, format!("must be finite and positive, got {v}")));
            }
        }
        for (f, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((f, format!("must be finite and non-negative, got {v}")));
            }
        }
        if self.min_clearance_m >= self.influence_range_m && self.method.uses_apf() {
            return Err((
                "min_clearance_m",
                format!(
                    "{} is not below influence_range_m = {}: the repulsion would start inside the barrier",
                    self.min_clearance_m, self.influence_range_m
                ),
            ));
        }
        if self.sensing_range_m < self.influence_range_m.max(self.safety_distance_m) {
            return Err((
                "sensing_range_m",
                format!(
                    "{} is shorter than the influence range or the safety distance",
                    self.sensing_range_m
                ),
            ));
        }
        Ok(())
    }
}

/// Position and velocity of a UAV (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
}

/// What one avoidance step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidanceOutput {
    pub accel_mps2: Vector3<f64>,
    /// Something (obstacle within the influence range, UAV within the safety
    /// distance) is close enough to shape the command.
    pub engaged: bool,
    /// The barrier filter changed the command.
    pub filtered: bool,
    /// The barrier constraints could not all be met within the acceleration
    /// envelope; the command is the envelope's best effort.
    pub infeasible: bool,
    /// A stall was detected at this step.
    pub stall_detected: bool,
    pub escaping: bool,
    /// The roadmap's way replaced the formation's horizontal command (the slot
    /// is behind something the UAV goes round).
    pub detouring: bool,
}

/// What the vehicle can do with an acceleration command: its envelope (horizontal
/// magnitude, vertical bound) and how long the inner loops take to realise it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelLimits {
    pub horizontal_mps2: f64,
    pub vertical_mps2: f64,
    pub response_lag_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Escape {
    side: f64,
    since_s: f64,
    distance_at_stall_m: f64,
}

/// One UAV's avoider and its stall memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Avoider {
    cfg: AvoidanceConfig,
    id: u32,
    body_radius_m: f64,
    limits: AccelLimits,
    /// Start of the current no-motion window: time and position.
    window: Option<(f64, Vector3<f64>)>,
    /// Last time something was in range.
    last_engaged_s: Option<f64>,
    escape: Option<Escape>,
    /// Side of the next escape (flips after an escape that timed out).
    next_side: Option<f64>,
    stalls: u32,
    /// The command of the previous step (still being realised by the inner loops).
    previous_mps2: Vector3<f64>,
    /// The free-space roadmap, where the UAV plans ([`Avoider::with_roadmap`]).
    roadmap: Option<Arc<Roadmap>>,
    /// The last way planned, and when.
    route: Option<(f64, Route)>,
}

/// What one UAV senses in one step: the obstacles within reach, and the other
/// UAVs as (unit normal towards this one, gap between bodies, closing speed).
pub(crate) struct Sensed {
    pub(crate) obstacles: Vec<crate::world::Proximity>,
    pub(crate) uavs: Vec<(Vector3<f64>, f64, f64)>,
}

/// How hard the speed limit near obstacles brakes (1/s).
const SPEED_LIMIT_GAIN_PER_S: f64 = 4.0;
/// Clearances are floored here inside the repulsion so it stays finite.
const MIN_RHO_M: f64 = 0.01;

/// Khatib's repulsion magnitude at clearance `rho` with influence `rho0`.
pub fn khatib(gain: f64, rho: f64, rho0: f64) -> f64 {
    if rho >= rho0 {
        return 0.0;
    }
    let r = rho.max(MIN_RHO_M);
    gain * (1.0 / r - 1.0 / rho0) / (r * r)
}

impl Avoider {
    pub fn new(cfg: AvoidanceConfig, id: u32, body_radius_m: f64, limits: AccelLimits) -> Self {
        Self {
            cfg,
            id,
            body_radius_m,
            limits,
            window: None,
            last_engaged_s: None,
            escape: None,
            next_side: None,
            stalls: 0,
            previous_mps2: Vector3::zeros(),
            roadmap: None,
            route: None,
        }
    }

    /// The avoider planning its way on `roadmap` (built for this vehicle's body
    /// and this map): while the straight way to the slot is blocked, it flies
    /// the roadmap's way in place of the formation's horizontal command.
    pub fn with_roadmap(mut self, roadmap: Arc<Roadmap>) -> Self {
        self.roadmap = Some(roadmap);
        self
    }

    pub fn id(&self) -> u32 {
        self.id
    }

    pub fn config(&self) -> &AvoidanceConfig {
        &self.cfg
    }

    pub fn stall_count(&self) -> u32 {
        self.stalls
    }

    pub fn is_escaping(&self) -> bool {
        self.escape.is_some()
    }

    /// Shapes `nominal_mps2` (the formation command, already within the envelope)
    /// for a UAV at `own` whose slot is at `goal_m`, with the obstacle map and the
    /// other UAVs it senses (their bodies have the same radius): repulsion,
    /// braking, the escape from a stall, the speed limit near anything, and the
    /// barrier filter, in that order.
    pub fn command(
        &mut self,
        t_s: f64,
        own: &Kinematics,
        goal_m: &Vector3<f64>,
        nominal_mps2: &Vector3<f64>,
        others: &[Kinematics],
        map: &ObstacleMap,
    ) -> AvoidanceOutput {
        let cfg = self.cfg;
        let v = own.velocity_mps;
        let mut out = AvoidanceOutput {
            accel_mps2: *nominal_mps2,
            engaged: false,
            filtered: false,
            infeasible: false,
            stall_detected: false,
            escaping: false,
            detouring: false,
        };
        if cfg.method == AvoidanceMethod::None {
            return out;
        }
        // On a planned way the repulsion acts only inside the way's own clearance
        // (the way keeps it; farther out it would push the UAV off the way).
        let (nominal, influence_m) = match self.follow_route(t_s, own, goal_m, nominal_mps2) {
            Some((a, clearance_m)) => {
                out.detouring = true;
                self.window = None;
                (a, cfg.influence_range_m.min(clearance_m))
            }
            None => (*nominal_mps2, cfg.influence_range_m),
        };
        let speed = v.norm();
        let near = self.sense(own, speed, others, map);
        let (mut a, push) = self.repel(&nominal, &near, influence_m, &mut out);
        self.brake(&mut a, v, &near, &mut out);
        // The way is the escape: no stall is looked for while on it.
        if cfg.escape && !out.detouring {
            self.escape_stall(t_s, &own.position_m, goal_m, &push, &mut a, &mut out);
            // The escape's push along the boundary is held to the braking curves
            // too: it must not drive the UAV into the next obstacle faster than
            // it can stop.
            if out.escaping {
                self.brake(&mut a, v, &near, &mut out);
            }
        }
        // Near anything, slow down to the speed the avoidance can handle.
        let sensed = !near.obstacles.is_empty() || !near.uavs.is_empty();
        match &self.roadmap {
            None => {
                if sensed && speed > cfg.max_speed_near_mps {
                    a -= v * (SPEED_LIMIT_GAIN_PER_S * (speed - cfg.max_speed_near_mps) / speed);
                }
            }
            // A UAV that plans is held to the speed of its widest way there, and
            // as a hard limit (the command along the velocity at most k (limit −
            // speed)): the formation's catch-up, saturated, would outrun the soft
            // limit and meet a way faster than it can fly it.
            Some(_) if sensed && speed > 1e-9 => {
                let limit = self.way_speed_mps(cfg.influence_range_m);
                let along = v / speed;
                let cap = SPEED_LIMIT_GAIN_PER_S * (limit - speed);
                let ahead = a.dot(&along);
                if ahead > cap {
                    a -= along * (ahead - cap);
                }
            }
            Some(_) => {}
        }
        a = saturate(a, &self.limits);
        if cfg.method.uses_cbf() {
            a = barrier::filter(&cfg, &self.limits, a, v, &near, &mut out);
        }
        out.accel_mps2 = a;
        self.previous_mps2 = a;
        out
    }

    /// What the UAV at `own` senses within reach at `speed`: obstacles, and the
    /// other UAVs as (unit normal towards this one, gap between bodies, closing
    /// speed).
    fn sense(
        &self,
        own: &Kinematics,
        speed: f64,
        others: &[Kinematics],
        map: &ObstacleMap,
    ) -> Sensed {
        let p = own.position_m;
        let v = own.velocity_mps;
        let r = self.body_radius_m;
        // The barrier must see an obstacle while it can still brake for it: from
        // |v|/α (where the barrier's first-order condition ḣ + αh ≥ 0 starts to
        // bind) plus the braking distance at full deceleration.
        let range = self.reach_m(speed, 1.0);
        let obstacles = map.within(&p, r, range);
        let uavs = others
            .iter()
            .filter_map(|o| {
                let d = p - o.position_m;
                let dist = d.norm();
                let gap = dist - 2.0 * r;
                let reach = self.reach_m(speed + o.velocity_mps.norm(), 2.0);
                (gap < reach && dist > 1e-9).then(|| {
                    let n = d / dist;
                    (n, gap, n.dot(&(v - o.velocity_mps)))
                })
            })
            .collect();
        Sensed { obstacles, uavs }
    }

    /// The nominal command with the potential field's repulsion inside the
    /// influence ranges (APF methods), and the push away from everything close
    /// (the escape's boundary normal).
    fn repel(
        &self,
        nominal_mps2: &Vector3<f64>,
        near: &Sensed,
        influence_m: f64,
        out: &mut AvoidanceOutput,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let cfg = self.cfg;
        let mut push = Vector3::zeros();
        let mut a = *nominal_mps2;
        for q in &near.obstacles {
            if q.clearance_m < influence_m {
                out.engaged = true;
                if cfg.method.uses_apf() {
                    let f = khatib(cfg.repulsion_gain, q.clearance_m, influence_m);
                    a += q.normal * f;
                    push += q.normal * f;
                } else {
                    push += q.normal * (influence_m - q.clearance_m);
                }
            }
        }
        for &(n, gap, _) in &near.uavs {
            if gap < cfg.safety_distance_m {
                out.engaged = true;
                if cfg.method.uses_apf() {
                    let f = khatib(cfg.inter_uav_gain, gap, cfg.safety_distance_m);
                    a += n * f;
                }
                push += n * (cfg.safety_distance_m - gap) * 0.5;
            }
        }
        (a, push)
    }

    /// Braking (APF methods), for everything sensed (not only inside the influence
    /// range: a fast UAV must start braking before it), as a speed limit along
    /// each normal: the inward acceleration may be at most k_b (allowed −
    /// predicted approach speed), negative (braking) above the limit; far below it
    /// the cap does not bind.
    fn brake(
        &self,
        a: &mut Vector3<f64>,
        v: Vector3<f64>,
        near: &Sensed,
        out: &mut AvoidanceOutput,
    ) {
        let cfg = self.cfg;
        if !cfg.method.uses_apf() {
            return;
        }
        // Excess approach speed towards something at distance h from its barrier,
        // along n (pointing away from it): the previous command keeps acting for
        // the response lag, so the UAV arrives with s' = s + a·lag at h' = h − s·lag
        // − a·lag²/2 and must stop there at the braking deceleration.
        let lag = self.limits.response_lag_s;
        let prev = self.previous_mps2;
        let excess = |n: &Vector3<f64>, closing_mps: f64, h: f64, decel: f64| {
            let a_in = (-prev.dot(n)).max(0.0);
            let s1 = closing_mps + a_in * lag;
            let h1 = h - closing_mps * lag - 0.5 * a_in * lag * lag;
            s1 - (2.0 * decel * h1.max(0.0)).sqrt()
        };
        // (normal, approach speed beyond what stops at the barrier at the braking
        // deceleration; negative below that) of everything sensed.
        let mut brakes: Vec<(Vector3<f64>, f64)> = Vec::new();
        for q in &near.obstacles {
            let e = excess(
                &q.normal,
                -q.normal.dot(&v),
                q.clearance_m - cfg.min_clearance_m,
                cfg.braking_accel_mps2,
            );
            brakes.push((q.normal, e));
        }
        for &(n, gap, closing) in &near.uavs {
            // Both UAVs brake: the pair closes at twice the deceleration.
            let e = excess(
                &n,
                -closing,
                gap - cfg.min_clearance_m,
                2.0 * cfg.braking_accel_mps2,
            );
            brakes.push((n, e));
        }
        for (n, excess) in &brakes {
            let cap = -cfg.braking_gain_per_s * excess;
            let inward = -a.dot(n);
            if inward > cap {
                *a += n * (inward - cap);
                out.engaged = true;
            }
        }
    }

    /// Stall detection and the escape: once stalled, follow the boundary (drop
    /// what pushes into it, move along it).
    fn escape_stall(
        &mut self,
        t_s: f64,
        p: &Vector3<f64>,
        goal_m: &Vector3<f64>,
        push: &Vector3<f64>,
        a: &mut Vector3<f64>,
        out: &mut AvoidanceOutput,
    ) {
        let to_goal = goal_m - p;
        let distance = to_goal.norm();
        let tangent = escape_tangent(push, &to_goal);
        let lateral = tangent.dot(&to_goal);
        let goal_side = (lateral.abs() > 0.05 * distance).then(|| lateral.signum());
        self.update_stall(t_s, p, distance, out.engaged, goal_side, out);
        if let Some(esc) = self.escape {
            if push.norm() > 1e-9 {
                let pn = push.normalize();
                let into = a.dot(&pn);
                if into < 0.0 {
                    *a -= pn * into;
                }
            }
            *a += tangent * (esc.side * self.cfg.escape_accel_mps2);
            out.escaping = true;
        }
    }

    /// How far (clearance or gap) the avoider looks for something approached at
    /// `closing_mps`, braked for by `brakers` vehicles: the sensing range, or
    /// farther when the barrier's first-order condition (ḣ + αh ≥ 0 from |v|/α)
    /// or the braking distance with the response lag needs it.
    pub fn reach_m(&self, closing_mps: f64, brakers: f64) -> f64 {
        let cfg = &self.cfg;
        let decel = (brakers * cfg.braking_accel_mps2).min(brakers * self.limits.horizontal_mps2);
        cfg.sensing_range_m.max(
            closing_mps / cfg.cbf_rate_per_s
                + closing_mps * (self.limits.response_lag_s + closing_mps / (2.0 * decel))
                + cfg.min_clearance_m,
        )
    }

    fn update_stall(
        &mut self,
        t_s: f64,
        p: &Vector3<f64>,
        distance_m: f64,
        engaged: bool,
        goal_side: Option<f64>,
        out: &mut AvoidanceOutput,
    ) {
        let cfg = &self.cfg;
        if let Some(esc) = self.escape {
            let progressed = distance_m < esc.distance_at_stall_m - cfg.escape_progress_m
                || distance_m < cfg.stall_distance_m;
            let timed_out = t_s - esc.since_s >= cfg.escape_timeout_s;
            if progressed || timed_out {
                self.escape = None;
                self.window = None;
                // A timed-out escape tries the other side next time.
                self.next_side = timed_out.then_some(-esc.side);
            }
            return;
        }
        if distance_m < cfg.stall_distance_m {
            self.window = None;
            return;
        }
        // Engagement that flickers (a UAV bouncing in and out of range) counts as
        // continuous; the window closes after half a stall time free of it.
        if engaged {
            self.last_engaged_s = Some(t_s);
        } else if self
            .last_engaged_s
            .is_none_or(|t0| t_s - t0 >= 0.5 * cfg.stall_time_s)
        {
            self.window = None;
            return;
        }
        let (t0, p0) = *self.window.get_or_insert((t_s, *p));
        let elapsed = t_s - t0;
        if elapsed >= cfg.stall_time_s - 1e-9 {
            if (p - p0).norm() < cfg.stall_speed_mps * elapsed {
                self.stalls += 1;
                out.stall_detected = true;
                // The side of the slot; with the slot straight ahead, every UAV
                // turns the same way relative to what repels it (a roundabout: two
                // UAVs head-on then pass each other); after a timed-out escape, the
                // other side.
                let side = self.next_side.take().or(goal_side).unwrap_or(1.0);
                self.escape = Some(Escape {
                    side,
                    since_s: t_s,
                    distance_at_stall_m: distance_m,
                });
            } else {
                self.window = Some((t_s, *p));
            }
        }
    }
}

/// Unit horizontal direction along the obstacle: the push (the sum of what repels
/// the UAV) turned by +90° in the horizontal plane; the caller picks the side. Falls
/// back to the perpendicular of the goal direction.
fn escape_tangent(push: &Vector3<f64>, to_goal: &Vector3<f64>) -> Vector3<f64> {
    let base = if push.xy().norm() > 1e-6 {
        push.xy().normalize()
    } else if to_goal.xy().norm() > 1e-6 {
        -to_goal.xy().normalize()
    } else {
        nalgebra::Vector2::x()
    };
    Vector3::new(-base.y, base.x, 0.0)
}

fn saturate(a: Vector3<f64>, lim: &AccelLimits) -> Vector3<f64> {
    saturate_accel(a, lim.horizontal_mps2, lim.vertical_mps2)
}
