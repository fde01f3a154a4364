//! The chooser: the gains a scenario leaves out, filled in from the vehicle and
//! the graph ([`choose_gains`]), re-exported by [`crate::design`].

use super::{
    settling_time_s, DesignError, FormationDesign, FormationGains, LoopModel, LoopObserver,
    MIN_DAMPING,
};
use crate::graph::Graph;

/// The largest `q_weight` the chooser considers (the paper's Q = 16 CᵀC).
pub const MAX_CHOSEN_Q: f64 = 16.0;
/// The smallest one: below it the consensus loop is too slow to be useful.
pub const MIN_CHOSEN_Q: f64 = 0.05;

/// Which of the gains the scenario left to the design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GainChoice {
    pub q_weight: bool,
    pub eta1: bool,
    /// The predictive self-trigger's lead ([`FormationGains::hold_lead`]); only
    /// where that rule flies (the others have no planned interval to lead by).
    pub hold_lead: bool,
    /// The model-based rule's relative threshold ([`FormationGains::xi1`]); only
    /// where that rule flies (the others keep the paper's default).
    pub model_xi1: bool,
}

impl GainChoice {
    /// Whether q_weight or η1 is chosen (the lead is not a gain of the loop).
    pub fn any(self) -> bool {
        self.q_weight || self.eta1
    }

    /// The scenario fields left to the design, by name (the lead is not named:
    /// it is not a gain of the loop).
    pub fn names(self) -> Vec<&'static str> {
        [
            ("q_weight", self.q_weight),
            ("eta1", self.eta1),
            ("xi1", self.model_xi1),
        ]
        .into_iter()
        .filter_map(|(name, chosen)| chosen.then_some(name))
        .collect()
    }
}

/// The damping the chooser aims at, above the floor [`MIN_DAMPING`] that
/// validation holds every design to. At the floor the loop is near its limit and
/// costs messages before it costs error; measured (docs/robustness.md, the M300 pair
/// on the realised input, one seed): q at ζ 0.10 / 0.15 / 0.22 holds the hover
/// within 0.020 / 0.019 / 0.023 m at 12.0 / 7.6 / 5.8 messages per UAV per
/// second, and the 80 % DoS file within 0.054 / 0.038 / 0.033 m.
pub const CHOSEN_DAMPING: f64 = 0.15;

/// The predictive self-trigger's lead the chooser gives a design whose whole
/// loop on the vehicle is damped less than [`CHOSEN_DAMPING`] (none above it).
/// Measured (docs/control.md, "The held feedback's lead", 8 seeds a file, leads
/// 0, 1/16, 1/8, 3/16): on the lightly damped designs (the M300's and the
/// Crazyflie's rings of ten, the M300 pair at and below the damping floor) an
/// eighth of the planned interval holds 2.7–12× less error or sends 31–53 %
/// fewer messages at the same error; on the well-damped iris files it saves
/// 2–9 % of the messages at ±10 % of the error, but costs the commanded-input
/// rings under DoS 20–50 % of their accuracy, so it is kept to where the loop
/// lacks phase.
pub const CHOSEN_HOLD_LEAD: f64 = 0.125;

/// The model-based rule's relative threshold ξ1 the chooser gives a design whose
/// whole loop on the vehicle keeps [`CHOSEN_DAMPING`] (or has no loop to check):
/// its neighbours' data of a UAV may be 40 % of its consensus error wrong
/// (docs/control.md: 4.3–4.6 messages per UAV per second on the pairs at the
/// periodic law's error).
pub const CHOSEN_MODEL_XI1: f64 = 0.4;

/// The same below [`CHOSEN_DAMPING`]: a loop near its damping floor settles
/// late with data that wrong. Measured (docs/control.md, the ring of ten on the
/// M300, ζ 0.100, 4 runs): ξ1 0.4 / 0.2 / 0.1 held 0.059 / 0.034 / 0.034 m mean
/// (periodic 0.038) at 4.2 / 6.8 / 8.1 messages per UAV per second.
pub const CHOSEN_MODEL_XI1_LIGHT: f64 = 0.2;

/// Fills in the gains marked in `choose` from the vehicle and the graph: η1 the
/// larger of `base.eta1` and the gain condition's 1/(2 min Re λ(M)); `q_weight` the
/// largest in [[`MIN_CHOSEN_Q`], [`MAX_CHOSEN_Q`]] whose whole loop on the vehicle
/// ([`LoopModel::min_damping`]: the inner lag, the observer with its input, the
/// consensus) keeps [`CHOSEN_DAMPING`] (bisection in log q: the damping falls as q
/// grows), unless that design settles ([`SETTLING_DECAYS`](super::SETTLING_DECAYS) / σ, σ the slowest
/// decay) later than `settle_by_s`: then the smallest q towards the one that
/// keeps the floor [`MIN_DAMPING`] that settles in time (or that one). Errors when
/// even the smallest q is below the floor, unless `allow_fast` (then the smallest
/// q); `meet_gain_condition = false` (the scenario's `allow_low_gain`) keeps
/// `base.eta1`. Without λ(M) (beyond [`MAX_EIGEN_UAVS`](super::MAX_EIGEN_UAVS): no loop to check) q is
/// [`MAX_CHOSEN_Q`], the default; without an inner loop (`vehicle = None`: the
/// analysis model realises a command at once) it stays as given. `hold_lead`
/// [`CHOSEN_HOLD_LEAD`] when the resulting design's whole loop on the vehicle is
/// damped less than [`CHOSEN_DAMPING`], else 0 (also without an inner loop);
/// `model_xi1` [`CHOSEN_MODEL_XI1_LIGHT`] there, else [`CHOSEN_MODEL_XI1`].
pub fn choose_gains(
    base: FormationGains,
    graph: &Graph,
    vehicle: Option<&LoopModel>,
    choose: GainChoice,
    meet_gain_condition: bool,
    allow_fast: bool,
    settle_by_s: Option<f64>,
) -> Result<FormationGains, DesignError> {
    let mut gains = choose_loop_gains(
        base,
        graph,
        vehicle,
        choose,
        meet_gain_condition,
        allow_fast,
        settle_by_s,
    )?;
    if choose.hold_lead || choose.model_xi1 {
        // The lead where the design, chosen or set, lacks phase on this vehicle;
        // the model rule's threshold tighter there.
        let damping = match vehicle {
            Some(v) => v.min_damping(&FormationDesign::new(gains, graph)?),
            None => None,
        };
        let light = damping.is_some_and(|z| z < CHOSEN_DAMPING);
        if choose.hold_lead {
            gains.hold_lead = if light { CHOSEN_HOLD_LEAD } else { 0.0 };
        }
        if choose.model_xi1 {
            gains.xi1 = if light {
                CHOSEN_MODEL_XI1_LIGHT
            } else {
                CHOSEN_MODEL_XI1
            };
        }
    }
    Ok(gains)
}

/// [`choose_gains`] for q_weight and η1.
fn choose_loop_gains(
    base: FormationGains,
    graph: &Graph,
    vehicle: Option<&LoopModel>,
    choose: GainChoice,
    meet_gain_condition: bool,
    allow_fast: bool,
    settle_by_s: Option<f64>,
) -> Result<FormationGains, DesignError> {
    let mut gains = base;
    if !choose.any() {
        return Ok(gains);
    }
    if choose.eta1 && meet_gain_condition {
        let d = FormationDesign::new(gains, graph)?;
        if let Some(min) = d.eta1_min {
            gains.eta1 = gains.eta1.max(min);
        }
    }
    let (true, Some(vehicle)) = (choose.q_weight, vehicle) else {
        return Ok(gains);
    };
    // (least damping, slowest decay rate) of the design at q.
    let spectrum = |q: f64| -> Result<Option<(f64, f64)>, DesignError> {
        Ok(vehicle.damping_and_decay(&FormationDesign::new(
            FormationGains {
                q_weight: q,
                ..gains
            },
            graph,
        )?))
    };
    // The least damping at q (none: no loop to check, it keeps every margin).
    let damping =
        |q: f64| -> Result<f64, DesignError> { Ok(spectrum(q)?.map_or(f64::INFINITY, |(z, _)| z)) };
    let damping_at_least =
        |q: f64, floor: f64| -> Result<bool, DesignError> { Ok(damping(q)? >= floor) };
    let (at_max, at_min) = (damping(MAX_CHOSEN_Q)?, damping(MIN_CHOSEN_Q)?);
    if at_max >= CHOSEN_DAMPING {
        gains.q_weight = MAX_CHOSEN_Q;
        return Ok(gains);
    }
    if at_min < MIN_DAMPING {
        if allow_fast {
            gains.q_weight = MIN_CHOSEN_Q;
            return Ok(gains);
        }
        let slowest = at_min;
        // The commanded observer's disturbance loop is what a slower
        // consensus cannot fix.
        return Err(match vehicle.observer {
            LoopObserver::Commanded => DesignError::TooFast {
                field: "observer_omega_rad_s",
                min_damping: slowest,
                hint: ", or use observer_input = \"realised\"",
            },
            LoopObserver::Realised => DesignError::TooFast {
                field: "eta1",
                min_damping: slowest,
                hint: "",
            },
        });
    }
    // The largest q keeping the floor, then the largest keeping the aim.
    let at_floor = if at_max >= MIN_DAMPING {
        MAX_CHOSEN_Q
    } else {
        bisect_log_q(MIN_CHOSEN_Q, MAX_CHOSEN_Q, |q| {
            damping_at_least(q, MIN_DAMPING)
        })?
    };
    let aimed = if at_min >= CHOSEN_DAMPING {
        bisect_log_q(MIN_CHOSEN_Q, at_floor, |q| {
            damping_at_least(q, CHOSEN_DAMPING)
        })?
    } else {
        // The aim is out of reach. On the commanded input, when the realised one
        // would reach it, the input is what to change: the floor's design on a
        // slow vehicle is lightly damped and slow (docs/robustness.md).
        if vehicle.observer == LoopObserver::Commanded && !allow_fast {
            commanded_below_aim(vehicle, gains, graph, at_min)?;
        }
        at_floor
    };
    let settles_in_time = |q: f64| -> Result<bool, DesignError> {
        Ok(match (settle_by_s, spectrum(q)?) {
            (Some(by), Some((_, decay))) if by > 0.0 => {
                settling_time_s(decay).is_some_and(|t| t <= by)
            }
            _ => true,
        })
    };
    // Three significant figures, rounded towards the floor's q when the
    // settling time sets it (keeps it in time), else down (keeps the damping).
    let sig3 = |q: f64, up: bool| {
        let scale = 10f64.powi(2 - q.log10().floor() as i32);
        if up {
            (q * scale).ceil().min((at_floor * scale).floor()) / scale
        } else {
            (q * scale).floor() / scale
        }
    };
    gains.q_weight = if settles_in_time(aimed)? {
        sig3(aimed, false)
    } else if !settles_in_time(at_floor)? {
        // Not in time even at the floor: validation refuses it, naming settle_s.
        sig3(at_floor, false)
    } else {
        // The slowest q that still settles in time (settling quickens with q).
        sig3(bisect_log_q(at_floor, aimed, settles_in_time)?, true)
    };
    Ok(gains)
}

/// On a commanded-input loop that cannot reach [`CHOSEN_DAMPING`] even at
/// [`MIN_CHOSEN_Q`] (where its damping is `best`): the error naming the input
/// when the realised input would.
fn commanded_below_aim(
    vehicle: &LoopModel,
    gains: FormationGains,
    graph: &Graph,
    best: f64,
) -> Result<(), DesignError> {
    let design = FormationDesign::new(
        FormationGains {
            q_weight: MIN_CHOSEN_Q,
            ..gains
        },
        graph,
    )?;
    let realised = LoopModel {
        observer: LoopObserver::Realised,
        ..*vehicle
    }
    .min_damping(&design)
    .unwrap_or(f64::INFINITY);
    if realised >= CHOSEN_DAMPING {
        return Err(DesignError::CommandedBelowAim {
            field: "observer_input",
            best,
            realised,
        });
    }
    Ok(())
}

/// The q furthest from `from` towards `to` (on a log scale, either way) for
/// which `keeps` holds, given that it holds at `from` and is lost once past a
/// single boundary.
fn bisect_log_q(
    from: f64,
    to: f64,
    mut keeps: impl FnMut(f64) -> Result<bool, DesignError>,
) -> Result<f64, DesignError> {
    let (mut kept, mut lost) = (from.ln(), to.ln());
    for _ in 0..40 {
        let mid = 0.5 * (kept + lost);
        if keeps(mid.exp())? {
            kept = mid;
        } else {
            lost = mid;
        }
    }
    Ok(kept.exp())
}
