//! The typed scenario the engine runs. Files are parsed into it at the edge
//! (`skein-io`); here it is plain data with a semantic [`Scenario::validate`].

pub mod envelope;
pub mod keys;
pub mod laws;
mod margins;
mod validate;

pub use margins::{DesignMargins, MarginShortfall};
pub use validate::ValidatedParts;

use nalgebra::Vector3;
use skein_formation::design::{choose_gains, FormationDesign, GainChoice, LoopModel};
use skein_formation::{FormationGains, Graph, TriggerConfig};
use skein_math::STANDARD_GRAVITY_MPS2;
use skein_traj::Trajectory;
use skein_vehicle::actuation::ActuationLag;
use skein_vehicle::atmosphere::TurbulenceSeverity;
use skein_vehicle::inner::inner_loop_bandwidth_radps;
use skein_vehicle::position::PositionPidGains;
use skein_vehicle::{Preset, VehicleParams};

/// Which airframe model the engine integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantKind {
    /// The 6-DOF Newton–Euler quadrotor with motors (Eqs 5–8), RK4.
    Quadrotor,
    /// The paper's analysis model: a double integrator per axis, exact ZOH.
    DoubleIntegrator,
}

impl PlantKind {
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Quadrotor => "quadrotor",
            PlantKind::DoubleIntegrator => "double-integrator",
        }
    }
}

/// Engine rates and metric windows.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub plant: PlantKind,
    pub plant_rate_hz: u32,
    /// Outer loop: estimator and position/formation controller.
    pub control_rate_hz: u32,
    /// Attitude loop and mixer.
    pub inner_rate_hz: u32,
    pub log_rate_hz: u32,
    /// Steady-state metrics use t ≥ settle_s.
    pub settle_s: f64,
    pub gravity_mps2: f64,
    /// Log only these UAVs to trajectory.csv (None: all). Metrics cover every UAV.
    pub log_uavs: Option<Vec<u32>>,
    /// A simulated UAV further than this from its slot ends the run diverged
    /// (None: [`crate::status::DivergenceBound::FromStart`]).
    pub divergence_error_m: Option<f64>,
    /// Fly a file that asks more of the vehicle than its envelope's margin
    /// ([`envelope::ENVELOPE_MARGIN`]), with a warning, instead of refusing it.
    pub allow_beyond_envelope: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            plant: PlantKind::Quadrotor,
            plant_rate_hz: 1000,
            control_rate_hz: 100,
            inner_rate_hz: 500,
            log_rate_hz: 50,
            settle_s: 0.0,
            gravity_mps2: STANDARD_GRAVITY_MPS2,
            log_uavs: None,
            divergence_error_m: None,
            allow_beyond_envelope: false,
        }
    }
}

/// One UAV of the formation.
#[derive(Debug, Clone, PartialEq)]
pub struct UavSpec {
    pub id: u32,
    pub start_m: Vector3<f64>,
    /// Desired position relative to the leader (q_i's position part; velocity offsets are zero).
    pub offset_m: Vector3<f64>,
    pub start_yaw_rad: f64,
    /// c_i: > 0 if this UAV receives the virtual leader (formation controller).
    pub leader_gain: f64,
}

/// Disturbances and model errors, all seeded from the scenario seed.
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceSpec {
    pub wind_mps: Vector3<f64>,
    pub turbulence: TurbulenceSeverity,
    /// Frozen-turbulence speed V of the Dryden filters; None: max(‖wind‖, leader cruise speed, 1 m/s).
    pub turbulence_airspeed_mps: Option<f64>,
    /// Altitude for the Dryden scales; None: the leader's start altitude.
    pub turbulence_altitude_m: Option<f64>,
    /// Standard deviation of the Gauss–Markov acceleration disturbance per axis.
    pub accel_noise_mps2: f64,
    pub accel_noise_correlation_s: f64,
    /// Standard deviation of the position measurement noise per axis.
    pub position_noise_m: f64,
    /// Age of the position measurement when the controller gets it (sensor and
    /// fusion latency), rounded to whole control steps.
    pub position_latency_ms: f64,
    /// True mass / nominal mass (the controller only knows the nominal).
    pub mass_scale: f64,
    /// True inertia / nominal inertia.
    pub inertia_scale: f64,
}

impl Default for DisturbanceSpec {
    fn default() -> Self {
        Self {
            wind_mps: Vector3::zeros(),
            turbulence: TurbulenceSeverity::None,
            turbulence_airspeed_mps: None,
            turbulence_altitude_m: None,
            accel_noise_mps2: 0.0,
            accel_noise_correlation_s: 1.0,
            position_noise_m: 0.0,
            position_latency_ms: 0.0,
            mass_scale: 1.0,
            inertia_scale: 1.0,
        }
    }
}

/// Which law flies each UAV: a name in the process's law registry
/// ([`crate::scenario::laws`]), the built-in ones and any a user registered. Compared and
/// matched like an enum (`ControllerKind::FORMATION`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ControllerKind(&'static str);

impl ControllerKind {
    /// Cascaded PID tracking the leader's reference plus the UAV's offset.
    pub const PID: ControllerKind = ControllerKind("pid");
    /// The paper's distributed formation controller (§2.2).
    pub const FORMATION: ControllerKind = ControllerKind("formation");
    /// The conventional leader–follower scheme: each UAV's PID follows its parent
    /// (the leader if it hears it, else its first in-neighbour) at its offset, with
    /// the parent's state sent every control step over the network.
    pub const LEADER_FOLLOWER: ControllerKind = ControllerKind("leader-follower");

    /// The registered law named `name` ([`crate::scenario::laws::registry`]).
    pub fn named(name: &str) -> Option<Self> {
        crate::scenario::laws::registry().kind(name)
    }

    /// A kind of the name a registry keeps (`&'static`: names are registered
    /// once per process).
    pub(crate) const fn from_static(name: &'static str) -> Self {
        ControllerKind(name)
    }

    pub fn name(self) -> &'static str {
        self.0
    }

    /// Whether the UAVs talk over the scenario's network.
    pub fn uses_network(self) -> bool {
        crate::scenario::laws::registry()
            .factory(self)
            .is_some_and(|f| f.uses_network())
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

/// Settings of the distributed formation controller.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationSpec {
    pub gains: FormationGains,
    pub trigger: TriggerConfig,
    pub leader_feedforward: bool,
    pub disturbance_compensation: bool,
    /// Accept η1 below the sufficient condition 1/(2 min Re λ(M)) (with a warning).
    pub allow_low_gain: bool,
    /// What the observer is propagated with (docs/robustness.md).
    pub observer_input: ObserverInput,
    /// Accept a design faster than the vehicle's inner loop allows
    /// ([`skein_formation::design::MIN_DAMPING`], [`skein_formation::design::OBSERVER_SEPARATION_MARGIN`]), with a warning.
    pub allow_fast_design: bool,
    /// The gains the scenario left to the design: chosen from the vehicle and the
    /// graph ([`skein_formation::design::choose_gains`]) when the design is built.
    pub choose: GainChoice,
    /// The scenario set `trigger.floor` itself: kept whatever rule is flown
    /// ([`Self::fly_trigger`]); else each rule's own default floor.
    pub trigger_floor_given: bool,
    /// The scenario set `trigger.min_dwell_s` itself: kept whatever rule is
    /// flown; else each rule's own default dwell.
    pub trigger_dwell_given: bool,
    /// The scenario set `xi1` itself: kept whatever rule is flown; else the
    /// model rule's is chosen from the design (`choose.model_xi1`).
    pub xi1_given: bool,
    /// The scenario set `hold_lead` itself: kept whatever rule is flown; else
    /// the predictive rule's is chosen from the design (`choose.hold_lead`).
    pub hold_lead_given: bool,
}

impl FormationSpec {
    /// Flies `mode`: where the scenario left the floor or the dwell to the rule,
    /// they become `mode`'s defaults
    /// ([`default_floor`](skein_formation::TriggerMode::default_floor),
    /// [`default_min_dwell_s`](skein_formation::TriggerMode::default_min_dwell_s)),
    /// where it left ξ1 out, the
    /// model rule's is chosen with the design
    /// ([`skein_formation::design::CHOSEN_MODEL_XI1`]), and where it left the
    /// lead out, the predictive rule's
    /// ([`skein_formation::design::CHOSEN_HOLD_LEAD`]), as the file parser
    /// resolves them.
    pub fn fly_trigger(&mut self, mode: skein_formation::TriggerMode) {
        self.trigger.mode = mode;
        if !self.trigger_floor_given {
            self.trigger.floor = mode.default_floor();
        }
        if !self.trigger_dwell_given {
            self.trigger.min_dwell_s = mode.default_min_dwell_s();
        }
        self.choose.model_xi1 = mode.is_model() && !self.xi1_given;
        self.choose.hold_lead = mode.is_predictive() && !self.hold_lead_given;
    }

    /// The triggering the agents fly with `design`: where the scenario left the
    /// model rule's dwell to it, the dwell spans at most
    /// [`skein_formation::trigger::MODEL_DWELL_PHASE_RAD`] of the design's
    /// fastest consensus mode ([`skein_formation::trigger::model_min_dwell_s`]),
    /// and no more than the dwell it resolved to (which a runtime heartbeat may
    /// have shortened).
    pub fn flown_trigger(&self, design: &FormationDesign) -> TriggerConfig {
        let mut t = self.trigger;
        if !self.trigger_dwell_given && t.mode.is_model() {
            t.min_dwell_s = t
                .min_dwell_s
                .min(skein_formation::trigger::model_min_dwell_s(
                    design.fastest_mode_radps,
                ));
        }
        t
    }
}

/// What the formation observer is propagated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObserverInput {
    /// The acceleration the inner loop realises, from its designed closed loop
    /// ([`skein_vehicle::actuation`]): the observer sees only real disturbances,
    /// and the design must keep its separation from the inner loop.
    Realised,
    /// The commanded acceleration (the paper's Eq 12): the disturbance state also
    /// absorbs the inner loop's lag, and cancelling it compensates the lag up to
    /// about the observer's bandwidth (what lets lightly damped directed rings run
    /// consensus modes faster than the inner loop; docs/robustness.md).
    Commanded,
}

impl ObserverInput {
    /// The same, for the loop analysis of [`skein_formation::design`].
    pub fn loop_observer(self) -> skein_formation::design::LoopObserver {
        match self {
            ObserverInput::Realised => skein_formation::design::LoopObserver::Realised,
            ObserverInput::Commanded => skein_formation::design::LoopObserver::Commanded,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ObserverInput::Realised => "realised",
            ObserverInput::Commanded => "commanded",
        }
    }
}

impl Default for FormationSpec {
    fn default() -> Self {
        Self {
            gains: FormationGains::default(),
            trigger: TriggerConfig::default(),
            leader_feedforward: true,
            disturbance_compensation: true,
            allow_low_gain: false,
            observer_input: ObserverInput::Realised,
            allow_fast_design: false,
            choose: GainChoice::default(),
            trigger_floor_given: false,
            trigger_dwell_given: false,
            xi1_given: false,
            hold_lead_given: false,
        }
    }
}

/// A seeded random field of columns (scenario `[field]`); keep-clear discs around
/// every UAV's start and goal slot are added when the field is drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldSpec {
    pub count: usize,
    pub region_min_m: nalgebra::Vector2<f64>,
    pub region_max_m: nalgebra::Vector2<f64>,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub height_m: Option<f64>,
    pub min_gap_m: f64,
    /// Free radius around each start and goal slot, beyond the UAV's body (m).
    pub clear_radius_m: f64,
}

/// Obstacles and the avoidance that keeps the UAVs clear of them and of each other.
#[derive(Debug, Clone, PartialEq)]
pub struct AvoidanceSpec {
    pub config: skein_avoid::AvoidanceConfig,
    pub obstacles: Vec<skein_avoid::Obstacle>,
    pub field: Option<FieldSpec>,
    /// The formation counts as re-formed once every UAV's formation error stays
    /// below this (m).
    pub reform_error_m: f64,
    /// A UAV reached its goal if it ends within this of its final slot (m).
    pub goal_tolerance_m: f64,
    /// Whether the scenario has an `[avoidance]` section (avoidance metrics are
    /// reported then, and whenever there are obstacles).
    pub declared: bool,
}

impl Default for AvoidanceSpec {
    fn default() -> Self {
        Self {
            config: skein_avoid::AvoidanceConfig {
                method: skein_avoid::AvoidanceMethod::None,
                ..Default::default()
            },
            obstacles: Vec::new(),
            field: None,
            reform_error_m: 0.1,
            goal_tolerance_m: 0.2,
            declared: false,
        }
    }
}

impl AvoidanceSpec {
    /// Whether the avoidance metrics belong in the summary.
    pub fn reported(&self) -> bool {
        self.declared || !self.obstacles.is_empty() || self.field.is_some()
    }
}

/// A denial-of-service attack on the network and how the UAVs cope with it.
#[derive(Debug, Clone, PartialEq)]
pub struct AttackSpec {
    pub model: skein_net::AttackModel,
    /// Jammed links `[from, to]`; None: the whole network.
    pub links: Option<Vec<[u32; 2]>>,
    pub estimator: skein_formation::agent::DenialEstimator,
    /// How long past a neighbour's promised message a UAV waits before it switches.
    pub detection_margin_s: f64,
    /// How many promised messages in a row may be missing before a UAV switches
    /// (1: the first; more ride out a lossy link at `max_interval_s` each).
    pub detection_misses: u32,
    /// Formation error under which a UAV counts as recovered after the last attack.
    pub recovery_bound_m: f64,
    /// A neighbour silent this long past its promise is dropped from the consensus.
    pub neighbour_timeout_s: f64,
    /// Scripted radio outages: (UAV id, start, end).
    pub silences: Vec<(u32, f64, f64)>,
    /// Scripted departures: (UAV id, start, end) — the UAV lands where it is, radio
    /// off, and takes off and rejoins at the end.
    pub departures: Vec<(u32, f64, f64)>,
}

impl Default for AttackSpec {
    fn default() -> Self {
        Self {
            model: skein_net::AttackModel::None,
            links: None,
            estimator: skein_formation::agent::DenialEstimator::Predictive,
            detection_margin_s: 0.02,
            detection_misses: 1,
            recovery_bound_m: 0.05,
            neighbour_timeout_s: 1.0,
            silences: Vec::new(),
            departures: Vec::new(),
        }
    }
}

/// The communication network between the UAVs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NetworkSpec {
    /// `[from, to]`: `to` receives what `from` sends.
    pub links: Vec<[u32; 2]>,
    pub latency_s: f64,
    pub loss: f64,
    /// Every link's impairments beyond latency and loss (jitter, bursts, duplicates,
    /// reordering); `latency_s` and `loss` above are authoritative.
    pub impairments: skein_net::LinkModel,
    /// Links with a model of their own (fully resolved, latency and loss included).
    pub overrides: Vec<([u32; 2], skein_net::LinkModel)>,
}

/// Controller choice and tuning.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSpec {
    pub kind: ControllerKind,
    /// The law's own parameters (`[controller.params]`), read by its registration
    /// into its parameter type; empty for the built-in laws, whose settings are the
    /// sections below.
    pub params: toml::Table,
    pub formation: FormationSpec,
    pub pid: PositionPidGains,
    /// Bandwidth of the extended-state observer that estimates velocity.
    pub observer_bandwidth_radps: f64,
}

impl ControllerSpec {
    pub fn default_for(vehicle: &VehicleParams) -> Self {
        Self {
            kind: ControllerKind::PID,
            params: toml::Table::new(),
            formation: FormationSpec::default(),
            pid: PositionPidGains::for_inner_bandwidth(
                skein_vehicle::inner::inner_loop_bandwidth_radps(vehicle),
            ),
            observer_bandwidth_radps: 8.0,
        }
    }
}

/// A complete, typed scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub duration_s: f64,
    pub seed: u64,
    pub sim: SimConfig,
    pub vehicle_preset: Preset,
    /// The nominal vehicle: what the controllers know. The true vehicle applies the
    /// disturbance section's mass and inertia scales to it.
    pub vehicle: VehicleParams,
    pub leader: Trajectory,
    pub uavs: Vec<UavSpec>,
    pub disturbance: DisturbanceSpec,
    pub controller: ControllerSpec,
    pub network: NetworkSpec,
    pub attack: AttackSpec,
    pub avoidance: AvoidanceSpec,
}

/// A semantic error in a scenario, naming the offending field. Displayed as
/// ``field `{field}`: {message}``, the one form every entry point shows (after
/// the file's name, where there is one: `skein_io::IoError::Invalid`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field `{field}`: {message}")]
pub struct ScenarioError {
    pub field: String,
    pub message: String,
}

impl ScenarioError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

fn finite3(field: &str, v: &Vector3<f64>) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            field,
            format!("must be finite, got [{}, {}, {}]", v.x, v.y, v.z),
        ))
    }
}

impl Scenario {
    /// The vehicle as it really is (nominal constants with the model errors applied).
    pub fn true_vehicle(&self) -> VehicleParams {
        let mut v = self.vehicle.clone();
        v.mass_kg *= self.disturbance.mass_scale;
        v.ixx_kg_m2 *= self.disturbance.inertia_scale;
        v.iyy_kg_m2 *= self.disturbance.inertia_scale;
        v.izz_kg_m2 *= self.disturbance.inertia_scale;
        v
    }

    /// Where the formation ends up: the leader's position at the end of the run.
    pub fn goal_m(&self) -> Vector3<f64> {
        self.leader.sample(self.duration_s).position_m
    }

    /// The obstacles of the run: the listed ones, then the random field drawn with
    /// the scenario's seed (clear of every start and goal slot).
    pub fn obstacle_map(&self) -> Result<skein_avoid::ObstacleMap, ScenarioError> {
        let mut obstacles = self.avoidance.obstacles.clone();
        if let Some(f) = &self.avoidance.field {
            let goal = self.goal_m();
            let clear = self.vehicle.body_radius_m + f.clear_radius_m;
            let keep_clear = self
                .uavs
                .iter()
                .flat_map(|u| [u.start_m.xy(), (goal + u.offset_m).xy()])
                .map(|c| (c, clear))
                .collect();
            let field = skein_avoid::RandomField {
                count: f.count,
                region_min_m: f.region_min_m,
                region_max_m: f.region_max_m,
                radius_min_m: f.radius_min_m,
                radius_max_m: f.radius_max_m,
                height_m: f.height_m,
                min_gap_m: f.min_gap_m,
                keep_clear,
            };
            let drawn = field.generate(self.seed).map_err(|e| {
                let at = match &e {
                    skein_avoid::RandomFieldError::Invalid { field, .. } => {
                        format!("field.{field}")
                    }
                    skein_avoid::RandomFieldError::TooDense { .. } => keys::FIELD_COUNT.into(),
                };
                ScenarioError::new(at, e.to_string())
            })?;
            obstacles.extend(drawn);
        }
        skein_avoid::ObstacleMap::new(obstacles)
            .map_err(|(i, e)| ScenarioError::new(format!("obstacle[{i}]"), e.to_string()))
    }

    /// Frozen-turbulence speed used by the Dryden filters.
    pub fn turbulence_airspeed_mps(&self) -> f64 {
        self.disturbance.turbulence_airspeed_mps.unwrap_or_else(|| {
            self.disturbance
                .wind_mps
                .norm()
                .max(self.leader.cruise_speed_mps())
                .max(1.0)
        })
    }

    /// Altitude used for the Dryden scale lengths and intensities.
    pub fn turbulence_altitude_m(&self) -> f64 {
        self.disturbance
            .turbulence_altitude_m
            .unwrap_or_else(|| self.leader.start_m().z)
    }

    /// The communication graph (formation controller).
    pub fn graph(&self) -> Result<Graph, ScenarioError> {
        let ids: Vec<u32> = self.uavs.iter().map(|u| u.id).collect();
        let gains: Vec<f64> = self.uavs.iter().map(|u| u.leader_gain).collect();
        Graph::new(&ids, &self.network.links, &gains).map_err(|e| {
            let field = match e {
                skein_formation::GraphError::BadLeaderGain { .. }
                | skein_formation::GraphError::NoLeaderLink => keys::UAV_LEADER_GAIN,
                _ => keys::NETWORK_LINKS,
            };
            ScenarioError::new(field, e.to_string())
        })
    }

    /// The formation design for this scenario's graph and gains.
    pub fn formation_design(&self) -> Result<FormationDesign, ScenarioError> {
        self.design_for(&self.graph()?)
    }

    /// The inner loop's design as the formation sees it (None on the analysis
    /// model, which realises a command at once).
    /// The vehicle's side of the formation loop, as the design is checked on it
    /// (None on the analysis model).
    pub fn loop_model(&self) -> Option<LoopModel> {
        let f = &self.controller.formation;
        self.actuation_lag().map(|lag| LoopModel {
            lag,
            observer: f.observer_input.loop_observer(),
            disturbance_compensation: f.disturbance_compensation,
        })
    }

    pub fn actuation_lag(&self) -> Option<ActuationLag> {
        match self.sim.plant {
            PlantKind::Quadrotor => Some(ActuationLag::of_vehicle(&self.vehicle)),
            PlantKind::DoubleIntegrator => None,
        }
    }

    /// The bandwidth of the acceleration the vehicle realises (None on the
    /// analysis model, which realises a command at once).
    pub fn inner_bandwidth_radps(&self) -> Option<f64> {
        match self.sim.plant {
            PlantKind::Quadrotor => Some(inner_loop_bandwidth_radps(&self.vehicle)),
            PlantKind::DoubleIntegrator => None,
        }
    }

    fn design_for(&self, graph: &Graph) -> Result<FormationDesign, ScenarioError> {
        let f = &self.controller.formation;
        let to_error = |e: skein_formation::design::DesignError| {
            let field = match &e {
                skein_formation::design::DesignError::Invalid { field, .. }
                | skein_formation::design::DesignError::TooFast { field, .. }
                | skein_formation::design::DesignError::CommandedBelowAim { field, .. } => {
                    format!("controller.{field}")
                }
                _ => keys::CONTROLLER_Q_WEIGHT.to_string(),
            };
            ScenarioError::new(field, e.to_string())
        };
        let gains = match self.controller.kind {
            ControllerKind::FORMATION => choose_gains(
                f.gains,
                graph,
                self.loop_model().as_ref(),
                f.choose,
                !f.allow_low_gain,
                f.allow_fast_design,
                (self.sim.settle_s > 0.0).then_some(self.sim.settle_s),
            )
            .map_err(to_error)?,
            _ => f.gains,
        };
        FormationDesign::new(gains, graph).map_err(to_error)
    }

    /// Checks ranges, rates and consistency; errors name the scenario field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validated_formation().map(|_| ())
    }

    /// Validates and, for the formation controller, returns the graph and design it
    /// built on the way (so the engine does not build them twice).
    pub fn validated_formation(&self) -> Result<Option<(Graph, FormationDesign)>, ScenarioError> {
        self.validated_parts().map(|(formation, _)| formation)
    }
}
