//! When a UAV updates its control and talks: the triggering rules.
//!
//! All rules share an absolute floor (so a relative threshold cannot chatter once
//! z reaches the noise floor), a minimum dwell time and a maximum interval.

use crate::design::FormationDesign;
use nalgebra::{Vector3, Vector6};
use skein_vehicle::actuation::{LagTransient, TransientPropagator};

/// The two self-triggering rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelfTriggerRule {
    /// Eqs 25–28 as the control notes read them (a worst-case bound).
    Paper,
    /// Skein's rule: predict z over the coming interval from the model and schedule
    /// the first instant at which the event condition h1 would trip.
    Predictive,
    /// Model-based (not in the paper; docs/control.md): the UAV feeds its own live
    /// estimate back every control step, its neighbours' extrapolated from their
    /// last messages as they do, and talks when its own estimate leaves what its
    /// neighbours extrapolate of it ([`broadcast_error_trips`]); each message
    /// promises the next at the instant [`model_delay_s`] predicts.
    Model,
}

/// When to trigger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TriggerMode {
    /// Every control step.
    Continuous,
    /// At a fixed rate.
    Periodic {
        rate_hz: f64,
    },
    /// Eqs 19–20, monitored every control step with continuous neighbour data.
    Event {
        use_h2: bool,
    },
    SelfTriggered(SelfTriggerRule),
}

impl TriggerMode {
    pub fn name(&self) -> &'static str {
        match self {
            TriggerMode::Continuous => "continuous",
            TriggerMode::Periodic { .. } => "periodic",
            TriggerMode::Event { .. } => "event",
            TriggerMode::SelfTriggered(SelfTriggerRule::Paper) => "self-paper",
            TriggerMode::SelfTriggered(SelfTriggerRule::Predictive) => "self-predictive",
            TriggerMode::SelfTriggered(SelfTriggerRule::Model) => "self-model",
        }
    }
}

/// The floor of the rules on z when a scenario gives none (units of z).
pub const DEFAULT_FLOOR: f64 = 0.015;

impl TriggerMode {
    /// Whether this is the model-based self-trigger, whose defaults (floor,
    /// dwell, ξ1) and control step are its own.
    pub fn is_model(&self) -> bool {
        matches!(self, TriggerMode::SelfTriggered(SelfTriggerRule::Model))
    }

    /// Whether this is the predictive self-trigger, the one rule that leads its
    /// hold ([`crate::design::FormationGains::hold_lead`]).
    pub fn is_predictive(&self) -> bool {
        matches!(
            self,
            TriggerMode::SelfTriggered(SelfTriggerRule::Predictive)
        )
    }

    /// This rule's floor when a scenario gives none: [`DEFAULT_MODEL_FLOOR`] for
    /// the model-based rule, whose threshold is on the own broadcast error, else
    /// [`DEFAULT_FLOOR`].
    pub fn default_floor(&self) -> f64 {
        match self {
            TriggerMode::SelfTriggered(SelfTriggerRule::Model) => DEFAULT_MODEL_FLOOR,
            _ => DEFAULT_FLOOR,
        }
    }

    /// This rule's shortest time between triggers when a scenario gives none,
    /// before the design is known: [`DEFAULT_MODEL_MIN_DWELL_S`] for the
    /// model-based rule (shortened from the design by [`model_min_dwell_s`]),
    /// else [`DEFAULT_MIN_DWELL_S`].
    pub fn default_min_dwell_s(&self) -> f64 {
        match self {
            TriggerMode::SelfTriggered(SelfTriggerRule::Model) => DEFAULT_MODEL_MIN_DWELL_S,
            _ => DEFAULT_MIN_DWELL_S,
        }
    }
}

/// The shortest time between triggers when a scenario gives none (s).
pub const DEFAULT_MIN_DWELL_S: f64 = 0.01;

/// The model-based rule's longest default dwell (s): at most ten messages per
/// second while the formation assembles. Its own loop is closed every step, so
/// the dwell only spaces the neighbours' data; against 0.05 s it cut the tracking
/// pair's messages from 5.0–5.1 to 4.5–4.7 per UAV per second at the same error
/// on every preset (docs/control.md). A design with faster consensus modes gets a
/// shorter one ([`model_min_dwell_s`]).
pub const DEFAULT_MODEL_MIN_DWELL_S: f64 = 0.1;

/// The largest phase the model rule's default dwell may span of the consensus
/// loop's fastest mode (rad): dwell ≤ this / ω_fast. Measured on the shipped
/// ring of five with the commanded observer (ω_fast 22.7 rad/s), five seeds: a
/// dwell of 0.05 / 0.065 / 0.08 s (1.1 / 1.5 / 1.8 rad) held 0.014 / 0.013 /
/// 0.015 m, 0.1 s (2.3 rad) lost the formation (0.82 m); the pairs fly 13.2 rad/s
/// at 0.1 s (1.3 rad; docs/control.md).
pub const MODEL_DWELL_PHASE_RAD: f64 = 1.4;

/// The model rule's dwell when the scenario gives none: the longest
/// ([`DEFAULT_MODEL_MIN_DWELL_S`]), shortened so that it spans at most
/// [`MODEL_DWELL_PHASE_RAD`] of the consensus loop's fastest mode; never below
/// the other rules' default. Without a computed mode, the longest.
pub fn model_min_dwell_s(fastest_mode_radps: Option<f64>) -> f64 {
    match fastest_mode_radps {
        Some(w) if w.is_finite() && w > 0.0 => {
            (MODEL_DWELL_PHASE_RAD / w).clamp(DEFAULT_MIN_DWELL_S, DEFAULT_MODEL_MIN_DWELL_S)
        }
        _ => DEFAULT_MODEL_MIN_DWELL_S,
    }
}

/// The periodic rule's rate when a scenario gives none (Hz): one message per
/// control step of the default 100 Hz outer loop, the densest periodic schedule.
pub const DEFAULT_PERIODIC_RATE_HZ: f64 = 100.0;

/// Triggering settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerConfig {
    pub mode: TriggerMode,
    /// Absolute floor added to every threshold (units of z: m and m/s mixed).
    pub floor: f64,
    /// No two triggers closer than this.
    pub min_dwell_s: f64,
    /// Trigger at least this often (a heartbeat).
    pub max_interval_s: f64,
    /// ϑ of Eq 28: neighbours' z clipped to ϑ ‖z_i‖.
    pub clip_ratio: f64,
}

impl Default for TriggerConfig {
    fn default() -> Self {
        Self {
            mode: TriggerMode::SelfTriggered(SelfTriggerRule::Predictive),
            floor: DEFAULT_FLOOR,
            min_dwell_s: DEFAULT_MIN_DWELL_S,
            max_interval_s: 1.0,
            clip_ratio: 2.0,
        }
    }
}

/// The event condition h1 (Eq 19): ‖z(t_k) − z(t)‖ ≥ ξ1 ‖z(t)‖ + floor.
pub fn h1_trips(held_z: &Vector6<f64>, z_now: &Vector6<f64>, xi1: f64, floor: f64) -> bool {
    (held_z - z_now).norm() >= xi1 * z_now.norm() + floor
}

/// The event condition h2 (Eq 20): ‖Ỹ(t)‖ ≥ ξ2 ‖z(t)‖ + floor.
pub fn h2_trips(output_error: &Vector3<f64>, z_now: &Vector6<f64>, xi2: f64, floor: f64) -> bool {
    output_error.norm() >= xi2 * z_now.norm() + floor
}

/// The floor of the model-based rule when a scenario gives none: its threshold is
/// on the UAV's own broadcast error, which position noise moves less than it moves
/// z (docs/control.md).
pub const DEFAULT_MODEL_FLOOR: f64 = 0.005;

/// The largest relative part of the model-based rule's threshold (units of z):
/// however far the formation is from its slots, a receiver's data of this UAV is
/// never more than this plus the floor wrong, so that no message makes its
/// feedback jump by more than about η1 (kp, kv) times it. Without it the
/// relative part (40 % of a 10 m take-off error) let the light, slow iris corner
/// of the robustness grid oscillate for 20 s (docs/control.md).
pub const MODEL_RELATIVE_CAP: f64 = 0.1;

/// The model-based rule's event (docs/control.md): the UAV's own estimate `own`
/// has left what its receivers extrapolate of it, `extrapolated`, by the relative
/// threshold on its consensus error `z_now` (at most [`MODEL_RELATIVE_CAP`]) plus
/// the floor: ‖δ̂_i(t) − δ̂_i^ext(t)‖ ≥ min(ξ ‖z_i(t)‖, cap) + floor.
pub fn broadcast_error_trips(
    own: &Vector6<f64>,
    extrapolated: &Vector6<f64>,
    z_now: &Vector6<f64>,
    xi: f64,
    floor: f64,
) -> bool {
    (own - extrapolated).norm() >= (xi * z_now.norm()).min(MODEL_RELATIVE_CAP) + floor
}

/// What the model-based rule plans from at a trigger instant: the own estimate
/// (which is also what the receivers will extrapolate, with `feedback`), the
/// neighbours' extrapolated estimates and held feedbacks, and the law's gains.
#[derive(Debug, Clone, Copy)]
pub struct ModelPlan<'a> {
    pub own: Vector6<f64>,
    pub feedback: Vector3<f64>,
    pub neighbours: &'a [(Vector6<f64>, Vector3<f64>)],
    pub leader_gain: f64,
    pub kp: f64,
    pub kv: f64,
    pub eta1: f64,
    pub xi: f64,
    pub floor: f64,
}

/// The model-based rule's promise: the first multiple of `dt_s` at which
/// [`broadcast_error_trips`] would trip on the model (each UAV a double
/// integrator; the own feedback Eq 18's on the live z, recomputed every step; the
/// neighbours and the own message extrapolated with their held feedbacks),
/// capped at `max_s`.
pub fn model_delay_s(plan: &ModelPlan<'_>, dt_s: f64, max_s: f64) -> f64 {
    let steps = (max_s / dt_s).ceil().max(1.0) as usize;
    let c_plus_n = plan.leader_gain + plan.neighbours.len() as f64;
    let mut own = plan.own;
    let mut neighbours_sum = plan
        .neighbours
        .iter()
        .fold(Vector6::zeros(), |acc, (d, _)| acc + d);
    let neighbours_accel = plan
        .neighbours
        .iter()
        .fold(Vector3::zeros(), |acc, (_, w)| acc + w);
    let mut z = own * c_plus_n - neighbours_sum;
    for k in 1..=steps {
        let s = k as f64 * dt_s;
        let zp = z.fixed_rows::<3>(0);
        let zv = z.fixed_rows::<3>(3);
        let u = -(zp * plan.kp + zv * plan.kv) * plan.eta1;
        own = predict_z(&own, &u, dt_s);
        neighbours_sum = predict_z(&neighbours_sum, &neighbours_accel, dt_s);
        z = own * c_plus_n - neighbours_sum;
        let extrapolated = predict_z(&plan.own, &plan.feedback, s);
        if broadcast_error_trips(&own, &extrapolated, &z, plan.xi, plan.floor) {
            return s;
        }
    }
    max_s.max(dt_s)
}

/// What a neighbour last told us, as the paper's rule uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourReport {
    pub z: Vector6<f64>,
    pub output_error: Vector3<f64>,
}

/// Eqs 25–28 solved in closed form (control notes): the next interval
/// `max(dt, min(τ1, τ2))` with ‖A‖ = 1.
pub fn paper_interval_s(
    design: &FormationDesign,
    z_i: &Vector6<f64>,
    output_error_i: &Vector3<f64>,
    leader_gain: f64,
    neighbours: &[NeighbourReport],
    clip_ratio: f64,
    dt_s: f64,
) -> f64 {
    let norm_a = 1.0;
    let g = &design.gains;
    let zn = z_i.norm();
    let bbtp = g.eta1 * design.norm_bbt_p;
    let mut theta = norm_a * zn;
    for nb in neighbours {
        // Eq 28: clip the neighbour's z to ϑ ‖z_i‖ (the paper's "t" is this ratio).
        let mut zj = nb.z;
        let limit = clip_ratio * zn;
        if zj.norm() >= limit && zj.norm() > 0.0 {
            zj *= limit / zj.norm();
        }
        theta +=
            bbtp * (zj - z_i).norm() + design.norm_h * (nb.output_error - output_error_i).norm();
    }
    theta += leader_gain * (bbtp * zn + design.norm_h * output_error_i.norm());
    let s1 = g.xi1 / (1.0 + g.xi1);
    let tau1 = if theta > 0.0 {
        (1.0 + norm_a * s1 * zn / theta).ln() / norm_a
    } else {
        f64::INFINITY
    };
    dt_s.max(tau1.min(design.tau2_s))
}

/// z(s) of the double integrator from `z0` with the consensus input `g` held:
/// position part `zp + s zv + s²/2 g`, velocity part `zv + s g`.
#[inline(always)]
pub fn predict_z(z0: &Vector6<f64>, g: &Vector3<f64>, s: f64) -> Vector6<f64> {
    let zp = z0.fixed_rows::<3>(0);
    let zv = z0.fixed_rows::<3>(3);
    let p = zp + zv * s + g * (0.5 * s * s);
    let v = zv + g * s;
    Vector6::new(p.x, p.y, p.z, v.x, v.y, v.z)
}

/// The predictive rule: the first multiple of `dt_s` after `elapsed_s` (time since
/// the held z was taken) at which h1 would trip for the prediction from `z_now`,
/// capped at `max_s` after the trigger. Returns the delay from now. With `lag`, the
/// prediction goes through the inner loop: the transient in z (the own and the
/// neighbours' unsettled responses, [`skein_vehicle::actuation::LagTransient`])
/// adds its effect to the double integrator's (`lag`'s step must be `dt_s`).
#[allow(clippy::too_many_arguments)]
pub fn predictive_delay_s(
    held_z: &Vector6<f64>,
    z_now: &Vector6<f64>,
    g: &Vector3<f64>,
    xi1: f64,
    floor: f64,
    dt_s: f64,
    elapsed_s: f64,
    max_s: f64,
    lag: Option<(&TransientPropagator, &LagTransient)>,
) -> f64 {
    // With no deadline the search runs to the horizon and always answers.
    predictive_delay_before_s(
        held_z,
        z_now,
        g,
        xi1,
        floor,
        dt_s,
        elapsed_s,
        max_s,
        lag,
        f64::INFINITY,
    )
    .unwrap_or((max_s - elapsed_s).max(dt_s))
}

/// [`predictive_delay_s`] where only a delay up to `before_s` matters (a re-plan
/// that may only bring the next instant forward): the same delay when it is at
/// most `before_s`, None when it is later, found without predicting past
/// `before_s` plus one step.
#[allow(clippy::too_many_arguments)]
pub fn predictive_delay_before_s(
    held_z: &Vector6<f64>,
    z_now: &Vector6<f64>,
    g: &Vector3<f64>,
    xi1: f64,
    floor: f64,
    dt_s: f64,
    elapsed_s: f64,
    max_s: f64,
    lag: Option<(&TransientPropagator, &LagTransient)>,
    before_s: f64,
) -> Option<f64> {
    let prediction = Prediction {
        held_z,
        z_now,
        g,
        xi1,
        floor,
        dt_s,
        lag,
    };
    let horizon = (max_s - elapsed_s).max(dt_s);
    let steps = (horizon / dt_s).ceil() as usize;
    // Steps up to the first multiple of dt_s strictly beyond before_s.
    let needed = ((before_s / dt_s).ceil().max(0.0) as usize).saturating_add(1);
    match prediction.first_crossing_s(steps.min(needed)) {
        Some(s) => Some(s),
        None if needed >= steps => Some(horizon),
        None => None,
    }
}

/// What the predictive rule predicts from: the held and the current z, the held
/// consensus input and the inner loop's transient.
struct Prediction<'a> {
    held_z: &'a Vector6<f64>,
    z_now: &'a Vector6<f64>,
    g: &'a Vector3<f64>,
    xi1: f64,
    floor: f64,
    dt_s: f64,
    lag: Option<(&'a TransientPropagator, &'a LagTransient)>,
}

impl Prediction<'_> {
    skein_math::avx2_or_baseline! {
        /// The first `k dt_s`, k = 1 … `steps`, at which h1 trips on the
        /// prediction; compiled for AVX2 too (the search is bound by its
        /// instruction count, docs/performance.md).
        fn first_crossing_s(&self, steps: usize) -> Option<f64>
            => first_crossing_avx2_s, first_crossing_baseline_s
    }

    #[inline(always)]
    fn first_crossing_baseline_s(&self, steps: usize) -> Option<f64> {
        let mut transient = self
            .lag
            .map(|(prop, e)| (prop, TransientPropagator::start(e)));
        let screen = H1Screen::new(self.xi1, self.floor);
        for k in 1..=steps {
            let s = k as f64 * self.dt_s;
            let mut z = predict_z(self.z_now, self.g, s);
            if let Some((prop, st)) = &mut transient {
                prop.advance(st);
                z += st.position_velocity();
            }
            if screen.is_some_and(|screen| screen.rules_out(self.held_z, &z)) {
                continue;
            }
            if h1_trips(self.held_z, &z, self.xi1, self.floor) {
                return Some(s);
            }
        }
        None
    }
}

/// A test that [`h1_trips`] is false, on squared norms and without its two
/// square roots, for the prediction's steps far from the threshold (most of
/// them). It says "no trip" only where h1 computed in floating point is false:
/// ‖d‖² < (ξ1² ‖z‖² + floor²)(1 − 10⁻⁹) gives ‖d‖ < (ξ1 ‖z‖ + floor)(1 − 4·10⁻¹⁰)
/// (as (ξ1‖z‖ + floor)² ≥ ξ1²‖z‖² + floor² for ξ1, floor ≥ 0), and the few
/// roundings of either side (each under 2⁻⁵³ relative, on the same squared
/// norms `h1_trips` takes the roots of) are far inside that margin. Built only
/// where that argument holds: ξ1 ≥ 0 and the floor positive, both finite and
/// small enough that their squares are normal numbers; a bound that overflows
/// or a NaN falls through to `h1_trips`.
#[derive(Debug, Clone, Copy)]
struct H1Screen {
    /// ξ1² (1 − margin).
    xi1_sq: f64,
    /// floor² (1 − margin).
    floor_sq: f64,
}

impl H1Screen {
    /// The margin, relative, on the squared threshold.
    const MARGIN: f64 = 1e-9;

    fn new(xi1: f64, floor: f64) -> Option<Self> {
        let usable = (0.0..=1e100).contains(&xi1) && (1e-100..=1e100).contains(&floor);
        // Both squares taken down by the margin once, here.
        usable.then_some(Self {
            xi1_sq: xi1 * xi1 * (1.0 - Self::MARGIN),
            floor_sq: floor * floor * (1.0 - Self::MARGIN),
        })
    }

    /// True only where `h1_trips(held_z, z, ξ1, floor)` is false.
    #[inline(always)]
    fn rules_out(&self, held_z: &Vector6<f64>, z: &Vector6<f64>) -> bool {
        let bound = self.xi1_sq * z.norm_squared() + self.floor_sq;
        bound.is_finite() && (held_z - z).norm_squared() < bound
    }
}

#[cfg(test)]
#[path = "trigger_tests.rs"]
mod tests;
