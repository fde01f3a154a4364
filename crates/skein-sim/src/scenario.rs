//! The typed scenario the engine runs. Files are parsed into it at the edge
//! (`skein-io`); here it is plain data with a semantic [`Scenario::validate`].

use nalgebra::Vector3;
use skein_formation::design::{
    choose_gains, FormationDesign, GainChoice, MIN_DAMPING, OBSERVER_SEPARATION_MARGIN,
};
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

/// Which outer-loop controller each UAV runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// Cascaded PID tracking the leader's reference plus the UAV's offset.
    PositionPid,
    /// The paper's distributed formation controller (§2.2).
    Formation,
    /// The conventional leader–follower scheme: each UAV's PID follows its parent
    /// (the leader if it hears it, else its first in-neighbour) at its offset, with
    /// the parent's state sent every control step over the network.
    LeaderFollower,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::PositionPid => "pid",
            ControllerKind::Formation => "formation",
            ControllerKind::LeaderFollower => "leader-follower",
        }
    }

    /// Whether the UAVs talk over the scenario's network.
    pub fn uses_network(self) -> bool {
        matches!(
            self,
            ControllerKind::Formation | ControllerKind::LeaderFollower
        )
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
            observer_input: ObserverInput::Commanded,
            allow_fast_design: false,
            choose: GainChoice::default(),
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
    pub formation: FormationSpec,
    pub pid: PositionPidGains,
    /// Bandwidth of the extended-state observer that estimates velocity.
    pub observer_bandwidth_radps: f64,
}

impl ControllerSpec {
    pub fn default_for(vehicle: &VehicleParams) -> Self {
        Self {
            kind: ControllerKind::PositionPid,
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

/// A semantic error in a scenario, naming the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}`: {message}")]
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
                    skein_avoid::RandomFieldError::TooDense { .. } => "field.count".into(),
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
                | skein_formation::GraphError::NoLeaderLink => "uav.leader_gain",
                _ => "network.links",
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
                | skein_formation::design::DesignError::TooFast { field, .. } => {
                    format!("controller.{field}")
                }
                _ => "controller.q_weight".to_string(),
            };
            ScenarioError::new(field, e.to_string())
        };
        let gains = match self.controller.kind {
            ControllerKind::Formation => choose_gains(
                f.gains,
                graph,
                self.actuation_lag().as_ref(),
                f.choose,
                !f.allow_low_gain,
                f.allow_fast_design,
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

    /// Validates and returns what it built on the way: the formation's graph and
    /// design, and the obstacle map (with the random field drawn once).
    pub fn validated_parts(
        &self,
    ) -> Result<(Option<(Graph, FormationDesign)>, skein_avoid::ObstacleMap), ScenarioError> {
        if self.name.trim().is_empty() {
            return Err(ScenarioError::new("name", "must not be empty"));
        }
        if !(self.duration_s > 0.0 && self.duration_s.is_finite()) {
            return Err(ScenarioError::new(
                "duration_s",
                format!("must be a positive number, got {}", self.duration_s),
            ));
        }
        if self.duration_s > 86_400.0 {
            return Err(ScenarioError::new(
                "duration_s",
                "longer than a day; split the study",
            ));
        }
        let s = &self.sim;
        for (field, rate) in [
            ("sim.plant_rate_hz", s.plant_rate_hz),
            ("sim.control_rate_hz", s.control_rate_hz),
            ("sim.inner_rate_hz", s.inner_rate_hz),
            ("sim.log_rate_hz", s.log_rate_hz),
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
        if s.plant == PlantKind::Quadrotor && s.plant_rate_hz < 200 {
            return Err(ScenarioError::new(
                "sim.plant_rate_hz",
                "the quadrotor plant needs at least 200 Hz (motor lag of 12.5 ms)",
            ));
        }
        if s.inner_rate_hz < s.control_rate_hz {
            return Err(ScenarioError::new(
                "sim.inner_rate_hz",
                format!(
                    "must be at least sim.control_rate_hz = {}",
                    s.control_rate_hz
                ),
            ));
        }
        if !(s.settle_s >= 0.0 && s.settle_s < self.duration_s) {
            return Err(ScenarioError::new(
                "sim.settle_s",
                format!(
                    "must lie in [0, duration_s = {}), got {}",
                    self.duration_s, s.settle_s
                ),
            ));
        }
        if !(s.gravity_mps2 > 0.0 && s.gravity_mps2.is_finite()) {
            return Err(ScenarioError::new("sim.gravity_mps2", "must be positive"));
        }
        self.vehicle
            .validate(s.gravity_mps2)
            .map_err(|e| ScenarioError::new(vehicle_field(&e), e.to_string()))?;
        let d = &self.disturbance;
        finite3("disturbance.wind_mps", &d.wind_mps)?;
        for (field, value, positive) in [
            ("disturbance.mass_scale", d.mass_scale, true),
            ("disturbance.inertia_scale", d.inertia_scale, true),
            ("disturbance.position_noise_m", d.position_noise_m, false),
            (
                "disturbance.position_latency_ms",
                d.position_latency_ms,
                false,
            ),
            ("disturbance.accel_noise_mps2", d.accel_noise_mps2, false),
            (
                "disturbance.accel_noise_correlation_s",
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
        if d.position_latency_ms > 1000.0 {
            return Err(ScenarioError::new(
                "disturbance.position_latency_ms",
                format!(
                    "{} ms is above the 1000 ms this model allows",
                    d.position_latency_ms
                ),
            ));
        }
        if !(0.2..=5.0).contains(&d.mass_scale) {
            return Err(ScenarioError::new(
                "disturbance.mass_scale",
                format!("{} is outside the plausible range [0.2, 5]", d.mass_scale),
            ));
        }
        if let Some(v) = d.turbulence_airspeed_mps {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ScenarioError::new(
                    "disturbance.turbulence_airspeed_mps",
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if let Some(h) = d.turbulence_altitude_m {
            if !h.is_finite() {
                return Err(ScenarioError::new(
                    "disturbance.turbulence_altitude_m",
                    "must be finite",
                ));
            }
        }
        self.true_vehicle().validate(s.gravity_mps2).map_err(|e| {
            ScenarioError::new(
                "disturbance.mass_scale",
                format!("the true vehicle is invalid with these model errors: {e}"),
            )
        })?;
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
        for (field, value) in [
            ("network.latency_ms", self.network.latency_s),
            ("network.loss", self.network.loss),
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
                "network.loss",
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
        for (i, u) in self.uavs.iter().enumerate() {
            if !(u.leader_gain.is_finite() && u.leader_gain >= 0.0) {
                return Err(ScenarioError::new(
                    format!("uav[{i}].leader_gain"),
                    format!("must be a non-negative number, got {}", u.leader_gain),
                ));
            }
        }
        let av = &self.avoidance;
        av.config
            .check()
            .map_err(|(field, msg)| ScenarioError::new(format!("avoidance.{field}"), msg))?;
        for (field, value) in [
            ("avoidance.reform_error_m", av.reform_error_m),
            ("avoidance.goal_tolerance_m", av.goal_tolerance_m),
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
                    "field.clear_radius_m",
                    format!("must be a non-negative number, got {}", f.clear_radius_m),
                ));
            }
        }
        let map = self.obstacle_map()?;
        // Nobody may start inside an obstacle or another UAV.
        let r = self.vehicle.body_radius_m;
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
            for (j, w) in self.uavs.iter().enumerate().take(i) {
                let d = (u.start_m - w.start_m).norm();
                if d < 2.0 * r {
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
        }
        let mut formation = None;
        if self.controller.kind.uses_network() {
            let f = &self.controller.formation;
            let t = &f.trigger;
            if let skein_formation::TriggerMode::Periodic { rate_hz } = t.mode {
                if !(rate_hz > 0.0 && rate_hz.is_finite()) {
                    return Err(ScenarioError::new(
                        "controller.periodic_rate_hz",
                        format!("must be positive, got {rate_hz}"),
                    ));
                }
            }
            for (field, value) in [
                ("controller.trigger_floor", t.floor),
                ("controller.min_dwell_s", t.min_dwell_s),
                ("controller.max_interval_s", t.max_interval_s),
                ("controller.clip_ratio", t.clip_ratio),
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
                    "controller.max_interval_s",
                    "must be at least controller.min_dwell_s",
                ));
            }
            let graph = self.graph()?;
            let design = self.design_for(&graph)?;
            if let (Some(lag), ObserverInput::Realised, false, true) = (
                self.actuation_lag(),
                f.observer_input,
                f.allow_fast_design,
                self.controller.kind == ControllerKind::Formation,
            ) {
                let zeta = design.min_damping_with_lag(&lag);
                if let Some(zeta) = zeta.filter(|z| *z < MIN_DAMPING) {
                    let field = if f.choose.q_weight {
                        "controller.eta1"
                    } else {
                        "controller.q_weight"
                    };
                    let bw = inner_loop_bandwidth_radps(&self.vehicle);
                    return Err(ScenarioError::new(
                        field,
                        format!(
                            "q_weight = {} with η1 = {} is too fast for the {} vehicle: the formation loop through its {:.2} rad/s inner loop has damping {:.3}, below the margin {MIN_DAMPING} (fastest consensus mode {:.2} rad/s, separation {:.2}; docs/robustness.md); lower it, leave q_weight out to have it chosen, or set allow_fast_design = true",
                            design.gains.q_weight,
                            design.gains.eta1,
                            self.vehicle_preset.name(),
                            bw,
                            zeta,
                            design.fastest_mode_radps.unwrap_or(f64::NAN),
                            design.separation_ratio(bw).unwrap_or(f64::NAN),
                        ),
                    ));
                }
            }
            if let (Some(bw), ObserverInput::Commanded, false, true) = (
                self.inner_bandwidth_radps(),
                f.observer_input,
                f.allow_fast_design,
                self.controller.kind == ControllerKind::Formation,
            ) {
                let ratio = bw / design.gains.observer_omega_radps;
                if ratio < OBSERVER_SEPARATION_MARGIN {
                    return Err(ScenarioError::new(
                        "controller.observer_omega_rad_s",
                        format!(
                            "{} rad/s against the {:.2} rad/s inner loop of the {} vehicle: ratio {:.2}, below the margin {OBSERVER_SEPARATION_MARGIN} for observer_input = \"commanded\" (docs/robustness.md); lower it, use observer_input = \"realised\", or set allow_fast_design = true",
                            design.gains.observer_omega_radps,
                            bw,
                            self.vehicle_preset.name(),
                            ratio
                        ),
                    ));
                }
            }
            if !design.gain_condition_holds() && !f.allow_low_gain {
                return Err(ScenarioError::new(
                    "controller.eta1",
                    format!(
                        "η1 = {} is below the sufficient condition 1/(2 min Re λ(M)) = {:.3}; raise it or set allow_low_gain = true",
                        f.gains.eta1,
                        design.eta1_min.unwrap_or(f64::NAN)
                    ),
                ));
            }
            let nyquist = std::f64::consts::PI * s.control_rate_hz as f64;
            if f.gains.observer_omega_radps > 0.5 * nyquist {
                return Err(ScenarioError::new(
                    "controller.observer_omega_rad_s",
                    "too fast for sim.control_rate_hz",
                ));
            }
            let a = &self.attack;
            skein_net::AttackSchedule::new(&a.model, self.duration_s)
                .map_err(|e| ScenarioError::new("attack", e.to_string()))?;
            for (field, value) in [
                ("attack.detection_margin_s", a.detection_margin_s),
                ("attack.recovery_bound_m", a.recovery_bound_m),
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
            if !(a.neighbour_timeout_s.is_finite() && a.neighbour_timeout_s >= 0.0) {
                return Err(ScenarioError::new(
                    "attack.neighbour_timeout_s",
                    "must be a non-negative number",
                ));
            }
            if let Some(links) = &a.links {
                for l in links {
                    if !self.network.links.contains(l) {
                        return Err(ScenarioError::new(
                            "attack.links",
                            format!("[{}, {}] is not a network link", l[0], l[1]),
                        ));
                    }
                }
            }
            formation = Some((graph, design));
        }
        let c = &self.controller;
        if !(c.observer_bandwidth_radps > 0.0 && c.observer_bandwidth_radps.is_finite()) {
            return Err(ScenarioError::new(
                "controller.observer_bandwidth_radps",
                "must be positive",
            ));
        }
        let nyquist = std::f64::consts::PI * s.control_rate_hz as f64;
        if c.observer_bandwidth_radps > 0.5 * nyquist {
            return Err(ScenarioError::new(
                "controller.observer_bandwidth_radps",
                format!(
                    "{} rad/s is too fast for sim.control_rate_hz = {}",
                    c.observer_bandwidth_radps, s.control_rate_hz
                ),
            ));
        }
        let g = &c.pid;
        for (field, value) in [
            ("controller.pos_p_xy_per_s", g.pos_p_xy_per_s),
            ("controller.pos_p_z_per_s", g.pos_p_z_per_s),
            ("controller.vel_p_xy_per_s", g.vel_p_xy_per_s),
            ("controller.vel_p_z_per_s", g.vel_p_z_per_s),
            ("controller.vel_i_xy_per_s2", g.vel_i_xy_per_s2),
            ("controller.vel_i_z_per_s2", g.vel_i_z_per_s2),
            ("controller.max_correction_xy_mps", g.max_correction_xy_mps),
            ("controller.max_correction_z_mps", g.max_correction_z_mps),
            ("controller.max_integral_mps2", g.max_integral_mps2),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(ScenarioError::new(
                    field,
                    format!("must be a non-negative number, got {value}"),
                ));
            }
        }
        Ok((formation, map))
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
