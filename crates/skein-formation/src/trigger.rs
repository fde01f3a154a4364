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
    /// The first `k dt_s`, k = 1 … `steps`, at which h1 trips on the prediction.
    fn first_crossing_s(&self, steps: usize) -> Option<f64> {
        let mut transient = self
            .lag
            .map(|(prop, e)| (prop, TransientPropagator::start(e)));
        for k in 1..=steps {
            let s = k as f64 * self.dt_s;
            let mut z = predict_z(self.z_now, self.g, s);
            if let Some((prop, st)) = &mut transient {
                prop.advance(st);
                z += st.position_velocity();
            }
            if h1_trips(self.held_z, &z, self.xi1, self.floor) {
                return Some(s);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::FormationGains;
    use crate::graph::Graph;

    /// The model rule's default dwell: the longest for the pairs' 13.2 rad/s
    /// design, shortened for the commanded ring's 22.7 rad/s below the 0.08 s it
    /// was measured to hold (0.1 s lost it), never below the other rules' default,
    /// the longest where no mode was computed.
    #[test]
    fn the_model_dwell_spans_a_bounded_phase_of_the_fastest_mode() {
        assert_eq!(model_min_dwell_s(Some(13.226)), DEFAULT_MODEL_MIN_DWELL_S);
        let ring = model_min_dwell_s(Some(22.723));
        assert!((ring - MODEL_DWELL_PHASE_RAD / 22.723).abs() < 1e-15);
        assert!(ring < 0.08 && ring > 0.05, "{ring}");
        assert_eq!(model_min_dwell_s(Some(1e6)), DEFAULT_MIN_DWELL_S);
        for none in [None, Some(f64::NAN), Some(0.0), Some(-1.0)] {
            assert_eq!(model_min_dwell_s(none), DEFAULT_MODEL_MIN_DWELL_S);
        }
    }

    #[test]
    fn prediction_is_exact_for_the_double_integrator() {
        let z0 = Vector6::new(1.0, -2.0, 0.5, 0.3, 0.1, -0.2);
        let g = Vector3::new(0.2, -0.4, 1.0);
        // Integrate ż = A z + B g with small steps and compare.
        let mut z = z0;
        let dt = 1e-4;
        for _ in 0..10_000 {
            let zv = z.fixed_rows::<3>(3).into_owned();
            let dp = zv * dt + g * (0.5 * dt * dt);
            z[0] += dp.x;
            z[1] += dp.y;
            z[2] += dp.z;
            z[3] += g.x * dt;
            z[4] += g.y * dt;
            z[5] += g.z * dt;
        }
        assert!((z - predict_z(&z0, &g, 1.0)).norm() < 1e-9);
    }

    #[test]
    fn the_predictive_delay_is_the_first_h1_crossing() {
        let z0 = Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
        let g = Vector3::new(-1.0, 0.0, 0.0);
        let d = predictive_delay_s(&z0, &z0, &g, 0.2, 0.0, 0.001, 0.0, 2.0, None);
        // Just before: no trip; at d: trip.
        assert!(!h1_trips(&z0, &predict_z(&z0, &g, d - 0.001), 0.2, 0.0));
        assert!(h1_trips(&z0, &predict_z(&z0, &g, d), 0.2, 0.0));
        assert!(d > 0.05 && d < 1.0, "{d}");
    }

    #[test]
    fn the_paper_rule_solves_eq_25() {
        let g = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 0.0]).unwrap();
        let design = FormationDesign::new(FormationGains::default(), &g).unwrap();
        let z = Vector6::new(0.3, -0.1, 0.05, 0.02, 0.0, 0.01);
        let y = Vector3::new(0.001, 0.0, -0.002);
        let nb = [NeighbourReport {
            z: z * 1.5,
            output_error: y * 0.5,
        }];
        let tau = paper_interval_s(&design, &z, &y, 1.0, &nb, 2.0, 1e-6);
        let tau1_root = |theta: f64| -> f64 {
            // Numerical root of Θ (e^t − 1) − s1 ‖z‖ = 0 by bisection.
            let s1 = 0.2 / 1.2;
            let (mut lo, mut hi) = (0.0f64, 10.0f64);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if theta * (mid.exp() - 1.0) - s1 * z.norm() > 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            lo
        };
        let bbtp = 2.0 * design.norm_bbt_p;
        let zj = z * 1.5;
        let theta = z.norm()
            + bbtp * (zj - z).norm()
            + design.norm_h * (y * 0.5 - y).norm()
            + (bbtp * z.norm() + design.norm_h * y.norm());
        let expected = tau1_root(theta).min(design.tau2_s);
        assert!((tau - expected).abs() < 1e-9, "{tau} vs {expected}");
    }

    /// A UAV whose held command has just changed: its estimate (realised-input
    /// observer) moves through the inner loop. The first h1 crossing predicted
    /// through the transient against the crossing on the estimate stepped with the
    /// inner loop's own discrete model; the double integrator alone predicts it
    /// early.
    #[test]
    fn through_the_inner_loop_the_predicted_crossing_is_the_realised_one() {
        use skein_vehicle::actuation::{ActuationLag, RealisedAccelModel};
        use skein_vehicle::params::Preset;
        let dt = 1e-3;
        let lag = ActuationLag::of_vehicle(&Preset::M300.params());
        let prop = TransientPropagator::new(&lag, dt).unwrap();
        let mut model = RealisedAccelModel::new(&lag, dt).unwrap();
        model.reset_to(&Vector3::new(-0.3, 0.1, 0.0));
        let w = Vector3::new(0.4, -0.2, 0.05);
        let z0 = Vector6::new(0.02, -0.01, 0.0, 0.0, 0.01, 0.0);
        let (xi1, floor) = (0.2, 0.015);
        let e = model.transient(&w);
        let with = predictive_delay_s(&z0, &z0, &w, xi1, floor, dt, 0.0, 2.0, Some((&prop, &e)));
        let without = predictive_delay_s(&z0, &z0, &w, xi1, floor, dt, 0.0, 2.0, None);
        // The reference: the estimate stepped with what the model realises.
        let (mut p, mut v) = (
            z0.fixed_rows::<3>(0).into_owned(),
            z0.fixed_rows::<3>(3).into_owned(),
        );
        let mut crossing = None;
        for k in 1..=2000 {
            let a = model.step(&w);
            p += v * dt + a * (0.5 * dt * dt);
            v += a * dt;
            let z = Vector6::new(p.x, p.y, p.z, v.x, v.y, v.z);
            if h1_trips(&z0, &z, xi1, floor) {
                crossing = Some(k as f64 * dt);
                break;
            }
        }
        let crossing = crossing.expect("it crosses");
        assert!((with - crossing).abs() <= 1.5 * dt, "{with} vs {crossing}");
        // Measured: 0.246 s through the inner loop and on the model, 0.047 s without.
        assert!(
            crossing - without > 0.1,
            "the lag must matter: {without} vs {crossing}"
        );
    }

    /// The model rule's promise against the same model stepped independently:
    /// each neighbour and the own message extrapolated on their own with the
    /// matrix exponential of the double integrator, the own UAV under Eq 18's
    /// feedback on the live z, and the first step at which the broadcast error
    /// trips.
    #[test]
    fn the_model_promise_is_the_first_crossing_of_the_stepped_model() {
        use nalgebra::{Matrix2, Vector2};
        let dt = 1e-3;
        // Per axis: [p; v]' = Φ [p; v] + Γ u over one step.
        let phi = Matrix2::new(1.0, dt, 0.0, 1.0);
        let gamma = Vector2::new(0.5 * dt * dt, dt);
        let axis = |d: &Vector6<f64>, k: usize| Vector2::new(d[k], d[k + 3]);
        let own0 = Vector6::new(0.2, -0.1, 0.05, 0.0, 0.1, 0.0);
        let feedback = Vector3::new(-0.3, 0.2, 0.0);
        let neighbours = [
            (
                Vector6::new(0.1, 0.0, 0.0, -0.05, 0.0, 0.0),
                Vector3::new(0.1, 0.0, 0.0),
            ),
            (
                Vector6::new(-0.1, 0.2, 0.0, 0.0, 0.0, 0.02),
                Vector3::new(0.0, -0.1, 0.05),
            ),
        ];
        let (kp, kv, eta1, c) = (1.0, 1.7, 2.0, 1.0);
        let plan = ModelPlan {
            own: own0,
            feedback,
            neighbours: &neighbours,
            leader_gain: c,
            kp,
            kv,
            eta1,
            xi: 0.4,
            floor: 0.005,
        };
        let promise = model_delay_s(&plan, dt, 1.0);
        let mut own = [0, 1, 2].map(|k| axis(&own0, k));
        let mut sent = own;
        let mut nb = neighbours.map(|(d, _)| [0, 1, 2].map(|k| axis(&d, k)));
        let mut crossing = None;
        for step in 1..=1000 {
            let mut e = Vector6::zeros();
            let mut z = Vector6::zeros();
            for k in 0..3 {
                let mut zk = own[k] * (c + 2.0);
                for n in &nb {
                    zk -= n[k];
                }
                let u = -eta1 * (kp * zk[0] + kv * zk[1]);
                own[k] = phi * own[k] + gamma * u;
                sent[k] = phi * sent[k] + gamma * feedback[k];
                for (n, (_, w)) in nb.iter_mut().zip(&neighbours) {
                    n[k] = phi * n[k] + gamma * w[k];
                }
                let mut zk = own[k] * (c + 2.0);
                for n in &nb {
                    zk -= n[k];
                }
                (z[k], z[k + 3]) = (zk[0], zk[1]);
                (e[k], e[k + 3]) = (own[k][0] - sent[k][0], own[k][1] - sent[k][1]);
            }
            if e.norm() >= (0.4 * z.norm()).min(MODEL_RELATIVE_CAP) + 0.005 {
                crossing = Some(step as f64 * dt);
                break;
            }
        }
        let crossing = crossing.expect("the model crosses within 1 s");
        assert!(
            (promise - crossing).abs() < 0.5 * dt,
            "{promise} vs {crossing}"
        );
        assert!(promise > 5.0 * dt, "a promise of {promise} s says nothing");
        // Where nothing moves the extrapolation stays exact: the promise is the cap.
        let still = ModelPlan {
            own: Vector6::zeros(),
            feedback: Vector3::zeros(),
            neighbours: &[],
            ..plan
        };
        assert_eq!(model_delay_s(&still, dt, 1.0), 1.0);
    }

    proptest::proptest! {
        /// A re-plan that stops at `before_s` finds the same delay as the whole
        /// search whenever that delay is at most `before_s`, and says "later"
        /// (None) exactly when it is not; with and without the inner loop.
        #[test]
        fn the_search_stopped_at_a_deadline_agrees_with_the_whole_search(
            held in proptest::array::uniform6(-0.3f64..0.3),
            now in proptest::array::uniform6(-0.3f64..0.3),
            g in proptest::array::uniform3(-2.0f64..2.0),
            transient in proptest::array::uniform3(-1.0f64..1.0),
            elapsed_s in 0.0f64..0.9,
            before_s in -0.05f64..1.2,
            through_lag in proptest::bool::ANY,
        ) {
            use skein_vehicle::actuation::ActuationLag;
            use skein_vehicle::params::Preset;
            let dt = 1e-3;
            let prop = TransientPropagator::new(
                &ActuationLag::of_vehicle(&Preset::Iris.params()),
                dt,
            )
            .unwrap();
            let e = LagTransient {
                horizontal: [Vector3::from(transient), Vector3::from(transient) * -0.5],
                vertical: transient[2] * 0.1,
            };
            let lag = through_lag.then_some((&prop, &e));
            let (held, now, g) = (
                Vector6::from(held),
                Vector6::from(now),
                Vector3::from(g),
            );
            let whole = predictive_delay_s(&held, &now, &g, 0.2, 0.015, dt, elapsed_s, 1.0, lag);
            let stopped = predictive_delay_before_s(
                &held, &now, &g, 0.2, 0.015, dt, elapsed_s, 1.0, lag, before_s,
            );
            match stopped {
                Some(d) => proptest::prop_assert_eq!(d, whole),
                None => proptest::prop_assert!(whole > before_s, "{whole} <= {before_s}"),
            }
            if whole <= before_s {
                proptest::prop_assert_eq!(stopped, Some(whole));
            }
        }
    }
}
