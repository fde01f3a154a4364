//! The formation design against the vehicle's inner loop (docs/robustness.md),
//! evaluated once. The refusal of a design that cannot fly
//! (`Scenario::validate`), the warnings when a scenario allows it anyway
//! (`allow_fast_design`), the summary's `separation_ratio` and `min_damping`, and
//! `skein design` all read these numbers.

use super::{ControllerKind, ObserverInput, PlantKind, Scenario};
use skein_formation::design::{FormationDesign, MIN_DAMPING, OBSERVER_SEPARATION_MARGIN};
use skein_vehicle::inner::inner_loop_bandwidth_radps;

/// The margins of one formation design on one scenario's vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignMargins {
    /// The bandwidth of the vehicle's inner loop (that of the preset, also when the
    /// scenario flies the analysis model, which has none).
    pub vehicle_inner_bandwidth_radps: f64,
    /// Whether the plant has that inner loop (the quadrotor; the analysis model
    /// realises a command at once).
    pub plant_has_inner_loop: bool,
    /// The consensus loop's fastest mode (None when the eigenvalues of M were not
    /// computed).
    pub consensus_fastest_mode_radps: Option<f64>,
    /// The vehicle's inner-loop bandwidth over the fastest consensus mode.
    pub separation_ratio: Option<f64>,
    /// The least damping of the formation loop through the inner loop's lag (on
    /// the quadrotor plant only).
    pub min_damping: Option<f64>,
    /// The least damping of the whole loop (the vehicle behind its inner lag, the
    /// observer with the scenario's input, the disturbance cancellation and the
    /// consensus feedback; [`FormationDesign::min_damping_full_loop`]), on the
    /// quadrotor plant only.
    pub min_damping_full_loop: Option<f64>,
    /// The slowest decay rate of that whole loop (1/s;
    /// [`FormationDesign::slowest_decay_full_loop_per_s`]): a start error falls
    /// to 2 % in about 4/σ.
    pub slowest_decay_full_loop_per_s: Option<f64>,
    /// The vehicle's inner-loop bandwidth over `observer_omega_rad_s`.
    pub inner_to_observer_ratio: f64,
    /// What the observer is propagated with: it decides which margin applies.
    pub observer_input: ObserverInput,
    /// The margins bind only the formation law on a plant with an inner loop.
    pub applies: bool,
}

/// The margin a design falls short of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MarginShortfall {
    /// The whole loop's damping (the inner lag, the observer with its input, the
    /// consensus) is below [`MIN_DAMPING`]. `realised_would_fly`: with the
    /// commanded input, whether the realised one would keep the margin.
    Damping {
        damping: f64,
        realised_would_fly: bool,
    },
    /// Commanded-input observer: the inner loop is less than
    /// [`OBSERVER_SEPARATION_MARGIN`] times faster than the observer.
    ObserverSeparation { ratio: f64 },
}

impl DesignMargins {
    pub fn of(scenario: &Scenario, design: &FormationDesign) -> Self {
        let bw = inner_loop_bandwidth_radps(&scenario.vehicle);
        let whole_loop = scenario
            .loop_model()
            .and_then(|m| m.damping_and_decay(design));
        let plant_has_inner_loop = scenario.sim.plant == PlantKind::Quadrotor;
        Self {
            vehicle_inner_bandwidth_radps: bw,
            plant_has_inner_loop,
            consensus_fastest_mode_radps: design.fastest_mode_radps,
            separation_ratio: design.separation_ratio(bw),
            min_damping: scenario
                .actuation_lag()
                .and_then(|lag| design.min_damping_with_lag(&lag)),
            min_damping_full_loop: whole_loop.map(|(damping, _)| damping),
            slowest_decay_full_loop_per_s: whole_loop.map(|(_, decay)| decay),
            inner_to_observer_ratio: bw / design.gains.observer_omega_radps,
            observer_input: scenario.controller.formation.observer_input,
            applies: plant_has_inner_loop && scenario.controller.kind == ControllerKind::FORMATION,
        }
    }

    /// The margin this design falls short of, if any (the one its observer input
    /// makes binding).
    pub fn shortfall(&self) -> Option<MarginShortfall> {
        if !self.applies {
            return None;
        }
        if self.observer_input == ObserverInput::Commanded
            && self.inner_to_observer_ratio < OBSERVER_SEPARATION_MARGIN
        {
            return Some(MarginShortfall::ObserverSeparation {
                ratio: self.inner_to_observer_ratio,
            });
        }
        self.min_damping_full_loop
            .filter(|z| *z < MIN_DAMPING)
            .map(|damping| MarginShortfall::Damping {
                damping,
                realised_would_fly: self.observer_input == ObserverInput::Commanded
                    && self.min_damping.is_some_and(|z| z >= MIN_DAMPING),
            })
    }

    /// The whole loop's 2 % settling time, 4/σ (s), on the quadrotor plant.
    pub fn settling_time_s(&self) -> Option<f64> {
        self.slowest_decay_full_loop_per_s
            .filter(|_| self.applies)
            .and_then(skein_formation::design::settling_time_s)
    }

    /// The settling time, when it is later than a steady-state window that opens
    /// at `settle_s` (> 0; a window from t = 0 measures the transient on purpose).
    pub fn settles_after(&self, settle_s: f64) -> Option<f64> {
        self.settling_time_s()
            .filter(|t| settle_s > 0.0 && *t > settle_s)
    }

    /// What [`Self::settles_after`] means, for the refusal and the warning.
    pub fn settling_message(&self, scenario: &Scenario, design: &FormationDesign) -> String {
        let f = &scenario.controller.formation;
        let hint = if f.observer_input == ObserverInput::Commanded {
            ", use observer_input = \"realised\""
        } else {
            ""
        };
        format!(
            "the design (q_weight = {}, η1 = {:.3}, observer input {}) settles in {:.1} s on the {} (4/σ, the whole loop's slowest decay σ = {:.3} 1/s), after the steady-state window opens at sim.settle_s = {} s (docs/robustness.md); lengthen settle_s{hint}, or set allow_fast_design = true",
            design.gains.q_weight,
            design.gains.eta1,
            f.observer_input.name(),
            self.settling_time_s().unwrap_or(f64::NAN),
            scenario.vehicle_preset.name(),
            self.slowest_decay_full_loop_per_s.unwrap_or(f64::NAN),
            scenario.sim.settle_s,
        )
    }

    /// The model rule flown beyond what its defaults were measured to hold, with
    /// the field named: a dwell the file sets that spans more than
    /// [`skein_formation::trigger::MODEL_DWELL_PHASE_RAD`] of the consensus
    /// loop's fastest mode, or a ξ1 the file sets above
    /// [`skein_formation::design::CHOSEN_MODEL_XI1_LIGHT`] on a whole loop damped
    /// less than the chooser's aim (docs/control.md, "The dwell from the design").
    pub fn model_trigger_warnings(
        &self,
        scenario: &Scenario,
        design: &FormationDesign,
    ) -> Vec<String> {
        use skein_formation::design::{CHOSEN_DAMPING, CHOSEN_MODEL_XI1_LIGHT};
        use skein_formation::trigger::{model_min_dwell_s, MODEL_DWELL_PHASE_RAD};
        let f = &scenario.controller.formation;
        let mut warnings = Vec::new();
        if !f.trigger.mode.is_model() {
            return warnings;
        }
        let dwell = f.trigger.min_dwell_s;
        if let Some(w) = self.consensus_fastest_mode_radps {
            if f.trigger_dwell_given && dwell * w > MODEL_DWELL_PHASE_RAD {
                warnings.push(format!(
                    "{} = {dwell} spans {:.2} rad of the consensus loop's fastest mode ({w:.2} rad/s), beyond the model rule's {MODEL_DWELL_PHASE_RAD} (a ring of five lost its formation at 2.3 rad); left out it would be {:.3} s (docs/control.md)",
                    super::keys::CONTROLLER_MIN_DWELL_S,
                    dwell * w,
                    model_min_dwell_s(Some(w)),
                ));
            }
        }
        let damping = self.min_damping_full_loop.filter(|_| self.applies);
        if let Some(z) = damping.filter(|z| *z < CHOSEN_DAMPING) {
            if f.xi1_given && design.gains.xi1 > CHOSEN_MODEL_XI1_LIGHT {
                warnings.push(format!(
                    "{} = {} with the model rule on a whole loop damped {z:.3}, below the chooser's aim {CHOSEN_DAMPING}: data that wrong settles such a loop late (the M300's ring of ten: 0.059 m at 0.4, 0.034 m at {CHOSEN_MODEL_XI1_LIGHT}); left out it would be {CHOSEN_MODEL_XI1_LIGHT} (docs/control.md)",
                    super::keys::CONTROLLER_XI1,
                    design.gains.xi1,
                ));
            }
        }
        warnings
    }

    /// The separation ratio as the summary reports it: only where the plant has
    /// the inner loop.
    pub fn plant_separation_ratio(&self) -> Option<f64> {
        self.separation_ratio.filter(|_| self.plant_has_inner_loop)
    }

    /// The inner-loop bandwidth of the plant flown (None on the analysis model).
    pub fn plant_inner_bandwidth_radps(&self) -> Option<f64> {
        self.plant_has_inner_loop
            .then_some(self.vehicle_inner_bandwidth_radps)
    }
}
