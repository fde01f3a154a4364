//! [`Scenario::validated_parts`]: the semantic checks of a scenario, one function
//! per section in the order a file reads, each error naming the offending field.

use super::envelope::EnvelopeCheck;
use super::margins::{DesignMargins, MarginShortfall};
use super::{finite3, PlantKind, Scenario, ScenarioError};
use crate::scenario::keys;
use skein_avoid::ObstacleMap;
use skein_formation::design::{FormationDesign, MIN_DAMPING, OBSERVER_SEPARATION_MARGIN};
use skein_formation::Graph;

/// What validation builds on the way: the formation's graph and design (network
/// controllers only), and the obstacle map (with the random field drawn once).
pub type ValidatedParts = (Option<(Graph, FormationDesign)>, ObstacleMap);

/// The longest run a scenario may ask for (s): a day; longer studies are split.
const MAX_DURATION_S: f64 = 86_400.0;
/// The quadrotor plant's slowest rate (Hz): 2.5 RK4 steps per 12.5 ms motor time
/// constant (the Iris's, which the check was set for), for the motor dynamics to
/// stay accurate.
const QUADROTOR_MIN_PLANT_RATE_HZ: u32 = 200;
/// The largest position-measurement latency the delay model allows (ms).
const MAX_POSITION_LATENCY_MS: f64 = 1000.0;
/// The plausible range of the true mass over the nominal one.
const MASS_SCALE_RANGE: std::ops::RangeInclusive<f64> = 0.2..=5.0;
/// Observers must stay below this fraction of the control loop's Nyquist rate.
const OBSERVER_MAX_NYQUIST_FRACTION: f64 = 0.5;

impl Scenario {
    /// Validates and returns what it built on the way: the formation's graph and
    /// design, and the obstacle map (with the random field drawn once).
    pub fn validated_parts(&self) -> Result<ValidatedParts, ScenarioError> {
        self.validated_parts_and_envelope().map(|(parts, _)| parts)
    }

    /// [`Self::validated_parts`] and the envelope check it made (the engine's
    /// warnings read it instead of sampling the reference again).
    pub(crate) fn validated_parts_and_envelope(
        &self,
    ) -> Result<(ValidatedParts, Option<EnvelopeCheck>), ScenarioError> {
        self.check_run()?;
        self.check_law()?;
        self.check_disturbance()?;
        let envelope = self.check_envelope()?;
        self.check_uavs()?;
        self.check_network()?;
        self.check_leader_gains()?;
        self.check_avoidance()?;
        let map = self.obstacle_map()?;
        self.check_starts(&map)?;
        let formation = if self.controller.kind.uses_network() {
            Some(self.check_formation()?)
        } else {
            None
        };
        self.check_outer_controller()?;
        Ok(((formation, map), envelope))
    }

    /// The law is registered in this process, and its parameters read.
    fn check_law(&self) -> Result<(), ScenarioError> {
        let registry = crate::scenario::laws::registry();
        let kind = self.controller.kind;
        let law = registry
            .factory(kind)
            .ok_or_else(|| registry.unknown(kind.name()))?;
        law.check(self)
    }

    /// Name, duration, the rates and the nominal vehicle.
    fn check_run(&self) -> Result<(), ScenarioError> {
        if self.name.trim().is_empty() {
            return Err(ScenarioError::new("name", "must not be empty"));
        }
        if !(self.duration_s > 0.0 && self.duration_s.is_finite()) {
            return Err(ScenarioError::new(
                "duration_s",
                format!("must be a positive number, got {}", self.duration_s),
            ));
        }
        if self.duration_s > MAX_DURATION_S {
            return Err(ScenarioError::new(
                "duration_s",
                "longer than a day; split the study",
            ));
        }
        let s = &self.sim;
        for (field, rate) in [
            (keys::SIM_PLANT_RATE_HZ, s.plant_rate_hz),
            (keys::SIM_CONTROL_RATE_HZ, s.control_rate_hz),
            (keys::SIM_INNER_RATE_HZ, s.inner_rate_hz),
            (keys::SIM_LOG_RATE_HZ, s.log_rate_hz),
        ] {
            if rate == 0 {
                return Err(ScenarioError::new(field, "must be positive"));
            }
            if rate > s.plant_rate_hz {
                return Err(ScenarioError::new(
                    field,
                    format!(
                        "{rate} Hz exceeds sim.plant_rate_hz = {} Hz",
                        s.plant_rate_hz
                    ),
                ));
            }
            if !s.plant_rate_hz.is_multiple_of(rate) {
                return Err(ScenarioError::new(
                    field,
                    format!(
                        "{rate} Hz must divide sim.plant_rate_hz = {} Hz",
                        s.plant_rate_hz
                    ),
                ));
            }
        }
        if s.plant == PlantKind::Quadrotor && s.plant_rate_hz < QUADROTOR_MIN_PLANT_RATE_HZ {
            return Err(ScenarioError::new(
                keys::SIM_PLANT_RATE_HZ,
                "the quadrotor plant needs at least 200 Hz (motor lag of 12.5 ms)",
            ));
        }
        if s.inner_rate_hz < s.control_rate_hz {
            return Err(ScenarioError::new(
                keys::SIM_INNER_RATE_HZ,
                format!(
                    "must be at least sim.control_rate_hz = {}",
                    s.control_rate_hz
                ),
            ));
        }
        if !(s.settle_s >= 0.0 && s.settle_s < self.duration_s) {
            return Err(ScenarioError::new(
                keys::SIM_SETTLE_S,
                format!(
                    "must lie in [0, duration_s = {}), got {}",
                    self.duration_s, s.settle_s
                ),
            ));
        }
        if let Some(bound) = s.divergence_error_m {
            if !(bound > 0.0 && bound.is_finite()) {
                return Err(ScenarioError::new(
                    keys::SIM_DIVERGENCE_ERROR_M,
                    format!("must be a positive number of metres, got {bound}"),
                ));
            }
        }
        if !(s.gravity_mps2 > 0.0 && s.gravity_mps2.is_finite()) {
            return Err(ScenarioError::new(
                keys::SIM_GRAVITY_MPS2,
                "must be positive",
            ));
        }
        self.vehicle
            .validate(s.gravity_mps2)
            .map_err(|e| ScenarioError::new(vehicle_field(&e), e.to_string()))?;
        Ok(())
    }

    /// Wind, noise, latency and the model errors (and the true vehicle they make).
    fn check_disturbance(&self) -> Result<(), ScenarioError> {
        let s = &self.sim;
        let d = &self.disturbance;
        finite3(keys::DISTURBANCE_WIND_MPS, &d.wind_mps)?;
        for (field, value, positive) in [
            (keys::DISTURBANCE_MASS_SCALE, d.mass_scale, true),
            (keys::DISTURBANCE_INERTIA_SCALE, d.inertia_scale, true),
            (
                keys::DISTURBANCE_POSITION_NOISE_M,
                d.position_noise_m,
                false,
            ),
            (
                keys::DISTURBANCE_POSITION_LATENCY_MS,
                d.position_latency_ms,
                false,
            ),
            (
                keys::DISTURBANCE_ACCEL_NOISE_MPS2,
                d.accel_noise_mps2,
                false,
            ),
            (
                keys::DISTURBANCE_ACCEL_NOISE_CORRELATION_S,
                d.accel_noise_correlation_s,
                true,
            ),
        ] {
            let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
            if !ok {
                let what = if positive { "positive" } else { "non-negative" };
                return Err(ScenarioError::new(
                    field,
                    format!("must be a {what} number, got {value}"),
                ));
            }
        }
        if d.position_latency_ms > MAX_POSITION_LATENCY_MS {
            return Err(ScenarioError::new(
                keys::DISTURBANCE_POSITION_LATENCY_MS,
                format!(
                    "{} ms is above the {MAX_POSITION_LATENCY_MS} ms this model allows",
                    d.position_latency_ms
                ),
            ));
        }
        if !MASS_SCALE_RANGE.contains(&d.mass_scale) {
            return Err(ScenarioError::new(
                keys::DISTURBANCE_MASS_SCALE,
                format!("{} is outside the plausible range [0.2, 5]", d.mass_scale),
            ));
        }
        if let Some(v) = d.turbulence_airspeed_mps {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ScenarioError::new(
                    keys::DISTURBANCE_TURBULENCE_AIRSPEED_MPS,
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if let Some(h) = d.turbulence_altitude_m {
            if !h.is_finite() {
                return Err(ScenarioError::new(
                    keys::DISTURBANCE_TURBULENCE_ALTITUDE_M,
                    "must be finite",
                ));
            }
        }
        self.true_vehicle().validate(s.gravity_mps2).map_err(|e| {
            ScenarioError::new(
                keys::DISTURBANCE_MASS_SCALE,
                format!("the true vehicle is invalid with these model errors: {e}"),
            )
        })?;
        Ok(())
    }

    /// What the file asks of the vehicle (the reference, the wind, the gusts)
    /// within the margin of what it can give (`envelope`), unless allowed.
    fn check_envelope(&self) -> Result<Option<EnvelopeCheck>, ScenarioError> {
        let Some(check) = self.envelope_check() else {
            return Ok(None);
        };
        match check.beyond_margin() {
            Some(demand) if !self.sim.allow_beyond_envelope => Err(ScenarioError::new(
                demand.source.field(),
                format!(
                    "beyond the vehicle's envelope: {}; ask less, choose a stronger vehicle, or set sim.allow_beyond_envelope = true",
                    demand.describe(self.vehicle_preset.name())
                ),
            )),
            _ => Ok(Some(check)),
        }
    }

    /// At least one UAV; ids unique; starts finite and above the ground.
    fn check_uavs(&self) -> Result<(), ScenarioError> {
        if self.uavs.is_empty() {
            return Err(ScenarioError::new(
                "uav",
                "at least one [[uav]] is required",
            ));
        }
        let mut ids: Vec<u32> = Vec::with_capacity(self.uavs.len());
        for (i, u) in self.uavs.iter().enumerate() {
            if ids.contains(&u.id) {
                return Err(ScenarioError::new(
                    format!("uav[{i}].id"),
                    format!("id {} is used twice", u.id),
                ));
            }
            ids.push(u.id);
            finite3(&format!("uav[{i}].start_m"), &u.start_m)?;
            finite3(&format!("uav[{i}].offset_m"), &u.offset_m)?;
            if u.start_m.z < 0.0 {
                return Err(ScenarioError::new(
                    format!("uav[{i}].start_m"),
                    format!("starts below the ground (z = {})", u.start_m.z),
                ));
            }
            if !u.start_yaw_rad.is_finite() {
                return Err(ScenarioError::new(
                    format!("uav[{i}].start_yaw_deg"),
                    "must be finite",
                ));
            }
        }
        Ok(())
    }

    /// The network's latency, loss and impairments, and each link's own.
    fn check_network(&self) -> Result<(), ScenarioError> {
        for (field, value) in [
            (keys::NETWORK_LATENCY_MS, self.network.latency_s),
            (keys::NETWORK_LOSS, self.network.loss),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a non-negative number, got {value}"),
                ));
            }
        }
        if self.network.loss > 1.0 {
            return Err(ScenarioError::new(
                keys::NETWORK_LOSS,
                "is a probability: at most 1",
            ));
        }
        check_link_model("network", &self.network.impairments)?;
        for (k, (link, model)) in self.network.overrides.iter().enumerate() {
            let at = format!("network.link[{k}]");
            if !self.network.links.contains(link) {
                return Err(ScenarioError::new(
                    at,
                    format!("[{}, {}] is not a network link", link[0], link[1]),
                ));
            }
            check_link_model(&at, model)?;
            for (field, value) in [("latency_ms", model.latency_s), ("loss", model.loss)] {
                if !(value.is_finite() && value >= 0.0) || (field == "loss" && value > 1.0) {
                    return Err(ScenarioError::new(
                        format!("{at}.{field}"),
                        format!("invalid value {value}"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn check_leader_gains(&self) -> Result<(), ScenarioError> {
        for (i, u) in self.uavs.iter().enumerate() {
            if !(u.leader_gain.is_finite() && u.leader_gain >= 0.0) {
                return Err(ScenarioError::new(
                    format!("uav[{i}].leader_gain"),
                    format!("must be a non-negative number, got {}", u.leader_gain),
                ));
            }
        }
        Ok(())
    }

    /// The avoidance method's settings, the re-form and goal bounds, the field.
    fn check_avoidance(&self) -> Result<(), ScenarioError> {
        let av = &self.avoidance;
        av.config
            .check()
            .map_err(|(field, msg)| ScenarioError::new(format!("avoidance.{field}"), msg))?;
        for (field, value) in [
            (keys::AVOIDANCE_REFORM_ERROR_M, av.reform_error_m),
            (keys::AVOIDANCE_GOAL_TOLERANCE_M, av.goal_tolerance_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a positive number, got {value}"),
                ));
            }
        }
        if let Some(f) = &av.field {
            if !(f.clear_radius_m.is_finite() && f.clear_radius_m >= 0.0) {
                return Err(ScenarioError::new(
                    keys::FIELD_CLEAR_RADIUS_M,
                    format!("must be a non-negative number, got {}", f.clear_radius_m),
                ));
            }
        }
        match self.field_too_dense() {
            Some(gap) if !self.sim.allow_beyond_envelope => Err(ScenarioError::new(
                keys::FIELD_MIN_GAP_M,
                format!(
                    "columns may stand {gap} m apart, narrower than the {} can pass ({:.3} m: 2 × (body radius {} m + avoidance.min_clearance_m {} m)); draw the field with min_gap_m ≥ {:.3} (fewer columns, field.count, if the region fills up), or set sim.allow_beyond_envelope = true",
                    self.vehicle_preset.name(),
                    self.passage_width_m(),
                    self.vehicle.body_radius_m,
                    av.config.min_clearance_m,
                    self.passage_width_m()
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Nobody may start inside an obstacle or another UAV.
    fn check_starts(&self, map: &ObstacleMap) -> Result<(), ScenarioError> {
        let r = self.vehicle.body_radius_m;
        // The pair reported is the one the scan below meets first: the smallest
        // later index, then the smallest earlier one (found on a grid, not by
        // checking every pair: a formation of 10 000 has 50 million).
        let starts: Vec<_> = self.uavs.iter().map(|u| u.start_m).collect();
        let first_close = crate::proximity::pairs_within(&starts, 2.0 * r)
            .into_iter()
            .min_by_key(|&(j, i)| (i, j));
        for (i, u) in self.uavs.iter().enumerate() {
            if let Some(q) = map.nearest(&u.start_m, r, 0.0) {
                return Err(ScenarioError::new(
                    format!("uav[{i}].start_m"),
                    format!(
                        "UAV {} starts inside obstacle[{}] (clearance {:.3} m)",
                        u.id, q.index, q.clearance_m
                    ),
                ));
            }
            if let Some((j, _)) = first_close.filter(|&(_, k)| k == i) {
                let w = &self.uavs[j];
                let d = (u.start_m - w.start_m).norm();
                return Err(ScenarioError::new(
                    format!("uav[{i}].start_m"),
                    format!(
                        "UAV {} starts {d:.3} m from UAV {} (uav[{j}]): closer than two body radii ({:.3} m)",
                        u.id,
                        w.id,
                        2.0 * r
                    ),
                ));
            }
        }
        Ok(())
    }

    /// A network controller: its triggering settings, its graph and design (held
    /// to the design margins for the vehicle), and the attack.
    fn check_formation(&self) -> Result<(Graph, FormationDesign), ScenarioError> {
        self.check_trigger()?;
        let graph = self.graph()?;
        let design = self.design_for(&graph)?;
        self.check_design_margins(&design)?;
        self.check_attack()?;
        Ok((graph, design))
    }

    fn check_trigger(&self) -> Result<(), ScenarioError> {
        let f = &self.controller.formation;
        let t = &f.trigger;
        if let skein_formation::TriggerMode::Periodic { rate_hz } = t.mode {
            if !(rate_hz > 0.0 && rate_hz.is_finite()) {
                return Err(ScenarioError::new(
                    keys::CONTROLLER_PERIODIC_RATE_HZ,
                    format!("must be positive, got {rate_hz}"),
                ));
            }
        }
        for (field, value) in [
            (keys::CONTROLLER_TRIGGER_FLOOR, t.floor),
            (keys::CONTROLLER_MIN_DWELL_S, t.min_dwell_s),
            (keys::CONTROLLER_MAX_INTERVAL_S, t.max_interval_s),
            (keys::CONTROLLER_CLIP_RATIO, t.clip_ratio),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a non-negative number, got {value}"),
                ));
            }
        }
        if t.max_interval_s < t.min_dwell_s {
            return Err(ScenarioError::new(
                keys::CONTROLLER_MAX_INTERVAL_S,
                "must be at least controller.min_dwell_s",
            ));
        }
        Ok(())
    }

    /// The design against the vehicle: the damping through the inner loop's lag
    /// (realised-input observer), the observer's separation from the inner loop
    /// (commanded input), the gain condition and the observer's rate.
    fn check_design_margins(&self, design: &FormationDesign) -> Result<(), ScenarioError> {
        let s = &self.sim;
        let f = &self.controller.formation;
        let margins = DesignMargins::of(self, design);
        let bw = margins.vehicle_inner_bandwidth_radps;
        match margins.shortfall().filter(|_| !f.allow_fast_design) {
            Some(MarginShortfall::Damping {
                damping,
                realised_would_fly,
            }) => {
                if realised_would_fly {
                    // The commanded observer's disturbance loop through the lag is
                    // what fails: the consensus alone would keep the margin.
                    return Err(ScenarioError::new(
                        keys::CONTROLLER_OBSERVER_INPUT,
                        format!(
                            "\"commanded\" with observer_omega_rad_s = {} is too fast for the {} vehicle: the observer's disturbance loop through its {:.2} rad/s inner loop leaves the formation loop with damping {:.3}, below the margin {MIN_DAMPING} (with the realised input: {:.3}; docs/robustness.md); use observer_input = \"realised\", lower observer_omega_rad_s, or set allow_fast_design = true",
                            design.gains.observer_omega_radps,
                            self.vehicle_preset.name(),
                            bw,
                            damping,
                            margins.min_damping.unwrap_or(f64::NAN),
                        ),
                    ));
                }
                let field = if f.choose.q_weight {
                    keys::CONTROLLER_ETA1
                } else {
                    keys::CONTROLLER_Q_WEIGHT
                };
                return Err(ScenarioError::new(
                    field,
                    format!(
                        "q_weight = {} with η1 = {} is too fast for the {} vehicle: the formation loop through its {:.2} rad/s inner loop (observer input {}) has damping {:.3}, below the margin {MIN_DAMPING} (fastest consensus mode {:.2} rad/s, separation {:.2}; docs/robustness.md); lower it, leave q_weight out to have it chosen, or set allow_fast_design = true",
                        design.gains.q_weight,
                        design.gains.eta1,
                        self.vehicle_preset.name(),
                        bw,
                        f.observer_input.name(),
                        damping,
                        margins.consensus_fastest_mode_radps.unwrap_or(f64::NAN),
                        margins.separation_ratio.unwrap_or(f64::NAN),
                    ),
                ));
            }
            Some(MarginShortfall::ObserverSeparation { ratio }) => {
                return Err(ScenarioError::new(
                    keys::CONTROLLER_OBSERVER_OMEGA_RAD_S,
                    format!(
                        "{} rad/s against the {:.2} rad/s inner loop of the {} vehicle: ratio {:.2}, below the margin {OBSERVER_SEPARATION_MARGIN} for observer_input = \"commanded\" (docs/robustness.md); lower it, use observer_input = \"realised\", or set allow_fast_design = true",
                        design.gains.observer_omega_radps,
                        bw,
                        self.vehicle_preset.name(),
                        ratio
                    ),
                ));
            }
            None => {}
        }
        if margins.settles_after(s.settle_s).is_some() && f.choose.q_weight && !f.allow_fast_design
        {
            let message = margins.settling_message(self, design);
            return Err(ScenarioError::new(keys::SIM_SETTLE_S, message));
        }
        if !design.gain_condition_holds() && !f.allow_low_gain {
            return Err(ScenarioError::new(
                keys::CONTROLLER_ETA1,
                format!(
                    "η1 = {} is below the sufficient condition 1/(2 min Re λ(M)) = {:.3}; raise it or set allow_low_gain = true",
                    f.gains.eta1,
                    design.eta1_min.unwrap_or(f64::NAN)
                ),
            ));
        }
        let nyquist = std::f64::consts::PI * s.control_rate_hz as f64;
        if f.gains.observer_omega_radps > OBSERVER_MAX_NYQUIST_FRACTION * nyquist {
            return Err(ScenarioError::new(
                keys::CONTROLLER_OBSERVER_OMEGA_RAD_S,
                "too fast for sim.control_rate_hz",
            ));
        }
        Ok(())
    }

    /// The attack schedule, the detection settings, outages and jammed links.
    fn check_attack(&self) -> Result<(), ScenarioError> {
        let a = &self.attack;
        skein_net::AttackSchedule::new(&a.model, self.duration_s)
            .map_err(|e| ScenarioError::new("attack", e.to_string()))?;
        for (field, value) in [
            (keys::ATTACK_DETECTION_MARGIN_S, a.detection_margin_s),
            (keys::ATTACK_RECOVERY_BOUND_M, a.recovery_bound_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a non-negative number, got {value}"),
                ));
            }
        }
        for (i, &(id, start, end)) in a.silences.iter().chain(a.departures.iter()).enumerate() {
            if !self.uavs.iter().any(|u| u.id == id) {
                return Err(ScenarioError::new(
                    format!("outage[{i}].uav"),
                    format!("UAV {id} is not defined"),
                ));
            }
            if !(start.is_finite() && end.is_finite() && start >= 0.0 && end > start) {
                return Err(ScenarioError::new(
                    format!("outage[{i}]"),
                    format!("needs 0 ≤ start_s < end_s, got [{start}, {end}]"),
                ));
            }
        }
        if a.detection_misses == 0 {
            return Err(ScenarioError::new(
                keys::ATTACK_DETECTION_MISSES,
                "must be at least 1 (the first missing message)",
            ));
        }
        if !(a.neighbour_timeout_s.is_finite() && a.neighbour_timeout_s >= 0.0) {
            return Err(ScenarioError::new(
                keys::ATTACK_NEIGHBOUR_TIMEOUT_S,
                "must be a non-negative number",
            ));
        }
        if let Some(links) = &a.links {
            for l in links {
                if !self.network.links.contains(l) {
                    return Err(ScenarioError::new(
                        keys::ATTACK_LINKS,
                        format!("[{}, {}] is not a network link", l[0], l[1]),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The position controller's observer and gains (every controller has them).
    fn check_outer_controller(&self) -> Result<(), ScenarioError> {
        let s = &self.sim;
        let c = &self.controller;
        if !(c.observer_bandwidth_radps > 0.0 && c.observer_bandwidth_radps.is_finite()) {
            return Err(ScenarioError::new(
                keys::CONTROLLER_OBSERVER_BANDWIDTH_RADPS,
                "must be positive",
            ));
        }
        let nyquist = std::f64::consts::PI * s.control_rate_hz as f64;
        if c.observer_bandwidth_radps > OBSERVER_MAX_NYQUIST_FRACTION * nyquist {
            return Err(ScenarioError::new(
                keys::CONTROLLER_OBSERVER_BANDWIDTH_RADPS,
                format!(
                    "{} rad/s is too fast for sim.control_rate_hz = {}",
                    c.observer_bandwidth_radps, s.control_rate_hz
                ),
            ));
        }
        let g = &c.pid;
        for (field, value) in [
            (keys::CONTROLLER_POS_P_XY_PER_S, g.pos_p_xy_per_s),
            (keys::CONTROLLER_POS_P_Z_PER_S, g.pos_p_z_per_s),
            (keys::CONTROLLER_VEL_P_XY_PER_S, g.vel_p_xy_per_s),
            (keys::CONTROLLER_VEL_P_Z_PER_S, g.vel_p_z_per_s),
            (keys::CONTROLLER_VEL_I_XY_PER_S2, g.vel_i_xy_per_s2),
            (keys::CONTROLLER_VEL_I_Z_PER_S2, g.vel_i_z_per_s2),
            (
                keys::CONTROLLER_MAX_CORRECTION_XY_MPS,
                g.max_correction_xy_mps,
            ),
            (
                keys::CONTROLLER_MAX_CORRECTION_Z_MPS,
                g.max_correction_z_mps,
            ),
            (keys::CONTROLLER_MAX_INTEGRAL_MPS2, g.max_integral_mps2),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a non-negative number, got {value}"),
                ));
            }
        }
        Ok(())
    }
}

/// Probabilities in [0, 1], delays non-negative, bursts that end.
fn check_link_model(at: &str, imp: &skein_net::LinkModel) -> Result<(), ScenarioError> {
    let mut probabilities = vec![("duplicate", imp.duplicate), ("reorder", imp.reorder)];
    if let Some(ge) = imp.burst {
        probabilities.extend([
            ("burst_enter_prob", ge.p_good_to_bad),
            ("burst_exit_prob", ge.p_bad_to_good),
            ("burst_loss", ge.loss_bad),
        ]);
        if ge.p_bad_to_good <= 0.0 {
            return Err(ScenarioError::new(
                format!("{at}.burst_exit_prob"),
                "must be positive (bursts must end)",
            ));
        }
    }
    for (field, value) in probabilities {
        if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
            return Err(ScenarioError::new(
                format!("{at}.{field}"),
                format!("is a probability in [0, 1], got {value}"),
            ));
        }
    }
    for (field, value) in [
        ("jitter_ms", imp.jitter_s),
        ("reorder_delay_ms", imp.reorder_delay_s),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ScenarioError::new(
                format!("{at}.{field}"),
                format!("must be a non-negative number, got {value}"),
            ));
        }
    }
    Ok(())
}

fn vehicle_field(e: &skein_vehicle::VehicleError) -> String {
    match e {
        skein_vehicle::VehicleError::InvalidParameter { field, .. } => format!("vehicle.{field}"),
        _ => "vehicle".to_string(),
    }
}
