//! The fixed-step, multi-rate engine. One tick is one plant step; the outer loop,
//! the attitude loop and the logger run every `plant_rate / rate` ticks. Each UAV
//! is an [`Agent`]: its plant, its inner loops, its estimator and controller, and the
//! seeded disturbances that act on it.

use crate::metrics::{
    AttitudeStepTest, AvoidanceSummary, CollisionReport, FormationSummary, MetricSample, Summary,
    UavMetrics,
};
use crate::proximity::{neighbour_lists, Broadphase};
use crate::record::{EventRow, Recorder, TrajectoryRow};
use crate::scenario::{ControllerKind, ObserverInput, PlantKind, Scenario, ScenarioError};
use crate::sensor::DelayLine;
use crate::vehicle_link::{
    ExternalState, ModeChange, OffboardSetpoint, VehicleCommand, VehicleMode, VehicleTelemetry,
    OFFBOARD_TIMEOUT_S, SETPOINT_VELOCITY_GAIN_PER_S, SETPOINT_VELOCITY_INTEGRAL_PER_S2,
    VELOCITY_INTEGRAL_MAX_M,
};
use crate::SCHEMA_VERSION;
use nalgebra::Vector6;
use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;
use skein_avoid::avoid::AccelLimits;
use skein_avoid::{AvoidanceMethod, AvoidanceOutput, Avoider, Kinematics, ObstacleMap};
use skein_formation::agent::AgentConfig;
use skein_formation::design::{MIN_DAMPING, OBSERVER_SEPARATION_MARGIN};
use skein_formation::{FormationAgent, Graph, StateMessage};
use skein_math::rotation::{wrap_angle_rad, EulerZyx};
use skein_net::{LinkModel, SimNetwork};
use skein_traj::ReferenceSample;
use skein_vehicle::actuation::ActuationLag;
use skein_vehicle::atmosphere::{
    seeded_rng, DrydenTurbulence, GaussMarkovAccel, GaussianNoise, TurbulenceSeverity,
};
use skein_vehicle::energy::{EnergyMeter, EnergyParams};
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::inner::{
    attitude_step_response, AttitudeSetpoint, InnerLoop, ROLL_PITCH_STEP, YAW_STEP,
};
use skein_vehicle::plant::{GroundContact, PlantInput, QuadState, QuadrotorPlant};
use skein_vehicle::point_mass::{PointMassPlant, PointMassState};
use skein_vehicle::position::PositionPid;

/// Quadrotor formations at least this large step their UAVs' plants on all cores.
const PARALLEL_MIN_UAVS: usize = 256;

/// Above this many UAVs, the smallest separation is only measured between UAVs
/// the collision check's broad phase lists (pairs within two radii + 1 m).
const ALL_PAIRS_MAX_UAVS: usize = 64;

/// Range of the sampled (not exact) obstacle clearance when nothing is near (m).
const FAR_CLEARANCE_RANGE_M: f64 = 5.0;

/// Position or speed beyond which a run counts as diverged.
const DIVERGED_POSITION_M: f64 = 1.0e5;
const DIVERGED_SPEED_MPS: f64 = 500.0;

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    Completed,
    /// A state became non-finite or ran away.
    Diverged {
        uav: u32,
        t_s: f64,
        reason: String,
    },
    /// Roll or pitch left assumption (7)'s (−90°, 90°).
    AttitudeLimit {
        uav: u32,
        t_s: f64,
        roll_deg: f64,
        pitch_deg: f64,
    },
    /// True geometry touched something.
    Collision {
        uav: u32,
        t_s: f64,
        with: String,
        speed_mps: f64,
    },
    /// The caller stopped the run (for example on Ctrl-C).
    Interrupted {
        t_s: f64,
    },
}

impl RunStatus {
    pub fn name(&self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::Diverged { .. } => "diverged",
            RunStatus::AttitudeLimit { .. } => "attitude_limit",
            RunStatus::Collision { .. } => "collision",
            RunStatus::Interrupted { .. } => "interrupted",
        }
    }

    pub fn detail(&self) -> Option<String> {
        match self {
            RunStatus::Completed => None,
            RunStatus::Diverged { uav, t_s, reason } => Some(format!("UAV {uav} diverged at t = {t_s:.3} s: {reason}")),
            RunStatus::AttitudeLimit { uav, t_s, roll_deg, pitch_deg } => Some(format!(
                "UAV {uav} left the attitude limits of assumption (7) at t = {t_s:.3} s (roll {roll_deg:.1}°, pitch {pitch_deg:.1}°)"
            )),
            RunStatus::Collision { uav, t_s, with, speed_mps } => {
                Some(format!("UAV {uav} hit {with} at t = {t_s:.3} s at {speed_mps:.2} m/s"))
            }
            RunStatus::Interrupted { t_s } => Some(format!("interrupted at t = {t_s:.3} s")),
        }
    }
}

// One value per UAV, built once and never moved in the hot loop: the size difference
// between the variants costs nothing, boxing would cost a pointer chase per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Airframe {
    Quadrotor {
        plant: QuadrotorPlant,
        state: QuadState,
    },
    PointMass {
        plant: PointMassPlant,
        state: PointMassState,
    },
    /// A real vehicle flown through a link: its state is what it last reported.
    External { state: PointMassState },
}

impl Airframe {
    fn position(&self) -> Vector3<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.position_m,
            Airframe::PointMass { state, .. } | Airframe::External { state } => state.position_m,
        }
    }

    fn velocity(&self) -> Vector3<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.velocity_mps,
            Airframe::PointMass { state, .. } | Airframe::External { state } => state.velocity_mps,
        }
    }

    fn attitude(&self) -> UnitQuaternion<f64> {
        match self {
            Airframe::Quadrotor { state, .. } => state.world_from_body,
            Airframe::PointMass { state, .. } | Airframe::External { state } => {
                state.world_from_body
            }
        }
    }
}

/// The outer loop of one UAV.
// One per UAV and never moved in the hot loop (see `Airframe`).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum OuterLoop {
    Pid {
        pid: PositionPid,
        observer: ExtendedStateObserver,
    },
    Formation(FormationAgent),
    /// The conventional leader–follower scheme (the "traditional" baseline).
    LeaderFollower {
        pid: PositionPid,
        observer: ExtendedStateObserver,
        /// The UAV followed (None: the leader's pre-planned state).
        parent_id: Option<u32>,
        latest: Option<StateMessage>,
        seq: u64,
        /// Someone follows this UAV: it sends its state every control step.
        sends: bool,
    },
}

/// One UAV: plant, inner loops, estimator, controller and its disturbances.
#[derive(Debug, Clone)]
struct Agent {
    id: u32,
    logged: bool,
    offset_m: Vector3<f64>,
    airframe: Airframe,
    inner: InnerLoop,
    outer: OuterLoop,
    triggered_now: bool,
    denied: bool,
    /// Scripted departure window (lands, radio off) and where it lands.
    departure: Option<(f64, f64)>,
    landing_spot_m: Option<Vector3<f64>>,
    position_noise: GaussianNoise,
    /// The measurement's age when the controller gets it.
    position_delay: DelayLine,
    turbulence: Option<DrydenTurbulence>,
    accel_disturbance: Option<GaussMarkovAccel>,
    mean_wind_mps: Vector3<f64>,
    setpoint: AttitudeSetpoint,
    accel_cmd_mps2: Vector3<f64>,
    rotor_cmd_radps: [f64; 4],
    reference: ReferenceSample,
    measured_position_m: Vector3<f64>,
    metrics: UavMetrics,
    avoider: Option<Avoider>,
    track: AvoidTrack,
    energy: EnergyMeter,
    energy_params: EnergyParams,
    torque_coeff_nm_per_radps2: f64,
    thrust_coeff: f64,
    /// Who flies it (a vehicle link may take over from the scenario's controller).
    mode: VehicleMode,
    offboard: Option<(f64, OffboardSetpoint)>,
    hold_at_m: Vector3<f64>,
    hold_yaw_rad: f64,
    hold_pid: PositionPid,
    /// Integral of the offboard velocity error (the autopilot's velocity PI).
    velocity_integral_mps: Vector3<f64>,
    yaw_cmd_rad: f64,
}

/// What the engine records about avoidance for one UAV.
#[derive(Debug, Clone)]
struct AvoidTrack {
    min_clearance_m: f64,
    min_centre_distance_m: f64,
    engaged_s: f64,
    last_engaged_s: Option<f64>,
    /// Last sample with the formation error above the re-form bound, and whether
    /// the newest sample is.
    last_above_reform_s: Option<f64>,
    above_reform_now: bool,
    stall_times_s: Vec<f64>,
    infeasible_steps: u64,
    goal_time_s: Option<f64>,
    goal_error_m: f64,
}

impl AvoidTrack {
    fn new() -> Self {
        Self {
            min_clearance_m: f64::INFINITY,
            min_centre_distance_m: f64::INFINITY,
            engaged_s: 0.0,
            last_engaged_s: None,
            last_above_reform_s: None,
            above_reform_now: false,
            stall_times_s: Vec::new(),
            infeasible_steps: 0,
            goal_time_s: None,
            goal_error_m: f64::INFINITY,
        }
    }

    fn on_step(&mut self, t_s: f64, dt_s: f64, out: &AvoidanceOutput) {
        if out.engaged {
            self.engaged_s += dt_s;
            self.last_engaged_s = Some(t_s);
        }
        if out.stall_detected {
            self.stall_times_s.push(t_s);
        }
        if out.infeasible {
            self.infeasible_steps += 1;
        }
    }
}

impl Agent {
    /// One plant step (with the attitude loop when it is due) and its validity check.
    fn step_plant(&mut self, dt: f64, inner_tick: bool, t_next: f64) -> Option<RunStatus> {
        let wind = self.wind();
        let dist = self.accel_disturbance();
        match &mut self.airframe {
            Airframe::Quadrotor { plant, state } => {
                if inner_tick {
                    self.rotor_cmd_radps = self
                        .inner
                        .rotor_commands(
                            &self.setpoint,
                            &state.world_from_body,
                            &state.body_rates_radps,
                            &state.rotor_speeds_radps,
                        )
                        .rotor_speed_cmd_radps;
                }
                let input = PlantInput {
                    rotor_speed_cmd_radps: self.rotor_cmd_radps,
                    wind_world_mps: wind,
                    accel_disturbance_mps2: dist,
                };
                let (next, contact) = plant.step(state, &input, dt);
                *state = next;
                self.energy.add_flight(
                    &self.energy_params,
                    self.torque_coeff_nm_per_radps2,
                    &state.rotor_speeds_radps,
                    dt,
                );
                check_quadrotor(self.id, t_next, state, contact)
            }
            Airframe::PointMass { plant, state } => {
                let accel = plant.acceleration(state, &self.setpoint.thrust_world_n, &wind, &dist);
                *state = plant.step(state, &accel, dt);
                // No rotors: the speeds that would give the commanded thrust.
                let w = (self.setpoint.thrust_world_n.norm() / (4.0 * self.thrust_coeff)).sqrt();
                self.energy.add_flight(
                    &self.energy_params,
                    self.torque_coeff_nm_per_radps2,
                    &[w; 4],
                    dt,
                );
                state.world_from_body = self.setpoint.world_from_body;
                check_finite(self.id, t_next, &state.position_m, &state.velocity_mps)
            }
            // The vehicle flies itself; its reports only need to make sense.
            Airframe::External { state } => {
                check_finite(self.id, t_next, &state.position_m, &state.velocity_mps)
            }
        }
    }

    /// What the vehicle's own sensors tell its inner loop about its mass: the thrust
    /// its rotors deliver (ESC speeds through the nominal Eq 7) and the
    /// accelerometer's body-z specific force, and the body z axis in the world
    /// frame. None on the ground (the accelerometer
    /// reads the ground's reaction there), on the point-mass analysis model and for
    /// vehicles flown through a link.
    fn thrust_and_specific_force(&self) -> Option<(f64, f64, Vector3<f64>)> {
        let input = PlantInput {
            rotor_speed_cmd_radps: self.rotor_cmd_radps,
            wind_world_mps: self.wind(),
            accel_disturbance_mps2: self.accel_disturbance(),
        };
        let g = Vector3::new(0.0, 0.0, self.inner.gravity_mps2());
        match &self.airframe {
            Airframe::Quadrotor { plant, state } if state.position_m.z > 0.0 => {
                let accel = plant.derivative(state, &input).accel_mps2;
                let body_z = state.world_from_body * Vector3::z();
                Some((
                    self.inner.delivered_thrust_n(&state.rotor_speeds_radps),
                    (accel + g).dot(&body_z),
                    body_z,
                ))
            }
            // The analysis model is the paper's theory: its controller keeps the
            // nominal mass.
            _ => None,
        }
    }

    fn wind(&self) -> Vector3<f64> {
        self.mean_wind_mps
            + self
                .turbulence
                .as_ref()
                .map_or(Vector3::zeros(), |t| t.gust_world_mps())
    }

    fn accel_disturbance(&self) -> Vector3<f64> {
        self.accel_disturbance
            .as_ref()
            .map_or(Vector3::zeros(), |d| d.value_mps2())
    }
}

/// A running simulation of one scenario.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Scenario,
    agents: Vec<Agent>,
    tick: u64,
    total_ticks: u64,
    dt_s: f64,
    control_div: u64,
    inner_div: u64,
    log_div: u64,
    status: Option<RunStatus>,
    formation: Option<FormationRuntime>,
    /// How early the leader's acceleration is fed forward (inner-loop lag).
    feedforward_lead_s: f64,
    parallel_min_uavs: usize,
    /// UAVs the leader could not reach at some time (radio outages), in order seen.
    unreachable: Vec<u32>,
    warnings: Vec<String>,
    pending_events: Vec<EventRow>,
    map: ObstacleMap,
    body_radius_m: f64,
    broadphase: Broadphase,
    /// More than one UAV or any obstacle: check true geometry every plant step.
    checks_geometry: bool,
    goal_m: Vector3<f64>,
    control_dt_s: f64,
    /// Member mode (one UAV of a distributed formation): the UAV's node index in
    /// the graph. `agents` then holds that UAV alone.
    local: Option<usize>,
    /// Member mode: messages the UAV broadcast, for the caller to put on the wire.
    outbox: Vec<StateMessage>,
    /// Flight-mode changes not yet taken by the caller.
    mode_changes: Vec<ModeChange>,
}

/// What the engine keeps for the formation controller: the graph, the simulated
/// network and what the h1 check needs.
#[derive(Debug, Clone)]
struct FormationRuntime {
    graph: Graph,
    network: SimNetwork<StateMessage>,
    xi1: f64,
    floor: f64,
    trigger: &'static str,
    eta1_min: Option<f64>,
    q_weight: f64,
    eta1: f64,
    chosen_gains: Vec<&'static str>,
    observer_input: &'static str,
    inner_bandwidth_radps: Option<f64>,
    separation_ratio: Option<f64>,
    min_damping: Option<f64>,
}

impl Simulation {
    /// Builds the engine; fails with the scenario field that makes it impossible.
    pub fn new(scenario: Scenario) -> Result<Self, ScenarioError> {
        let (formation_parts, map) = scenario.validated_parts()?;
        let s = &scenario.sim;
        let g = s.gravity_mps2;
        let dt_s = 1.0 / s.plant_rate_hz as f64;
        let control_dt = 1.0 / s.control_rate_hz as f64;
        let true_vehicle = scenario.true_vehicle();
        let d = &scenario.disturbance;
        let step_test = match s.plant {
            PlantKind::Quadrotor => {
                let run = |target| {
                    attitude_step_response(
                        &scenario.vehicle,
                        &true_vehicle,
                        g,
                        target,
                        s.plant_rate_hz,
                        s.inner_rate_hz,
                    )
                    .map(|r| r.settle_s)
                    .map_err(|e| ScenarioError::new("vehicle", e.to_string()))
                };
                Some(AttitudeStepTest {
                    roll_pitch_settle_s: run(ROLL_PITCH_STEP)?,
                    yaw_settle_s: run(YAW_STEP)?,
                })
            }
            PlantKind::DoubleIntegrator => None,
        };
        let mut warnings = Vec::new();
        if let Some((graph, design)) = &formation_parts {
            if !design.gain_condition_holds() {
                warnings.push(format!(
                    "η1 = {} is below the sufficient condition {:.3} (allow_low_gain = true)",
                    design.gains.eta1,
                    design.eta1_min.unwrap_or(f64::NAN)
                ));
            }
            let f = &scenario.controller.formation;
            if let (Some(lag), ControllerKind::Formation) =
                (scenario.actuation_lag(), scenario.controller.kind)
            {
                let bw = scenario.inner_bandwidth_radps().unwrap_or(f64::NAN);
                match f.observer_input {
                    ObserverInput::Realised => {
                        if let Some(z) = design
                            .min_damping_with_lag(&lag)
                            .filter(|z| *z < MIN_DAMPING)
                        {
                            warnings.push(format!(
                                "the formation loop through the {bw:.2} rad/s inner loop has damping {z:.3}, below the margin {MIN_DAMPING} (allow_fast_design = true)"
                            ));
                        }
                    }
                    ObserverInput::Commanded => {
                        let ratio = bw / design.gains.observer_omega_radps;
                        if ratio < OBSERVER_SEPARATION_MARGIN {
                            warnings.push(format!(
                                "observer_omega_rad_s {} against the {bw:.2} rad/s inner loop: ratio {ratio:.2} below the margin {OBSERVER_SEPARATION_MARGIN} (allow_fast_design = true)",
                                design.gains.observer_omega_radps
                            ));
                        }
                    }
                }
            }
            if design.eta1_min.is_none() {
                warnings.push(format!(
                    "eigenvalues of M not computed for {} UAVs: the gain condition was not checked",
                    graph.len()
                ));
            }
        }
        let attack_schedule =
            skein_net::AttackSchedule::new(&scenario.attack.model, scenario.duration_s)
                .map_err(|e| ScenarioError::new("attack", e.to_string()))?;
        let mut agents = Vec::with_capacity(scenario.uavs.len());
        for (index, u) in scenario.uavs.iter().enumerate() {
            let inner = InnerLoop::new(&scenario.vehicle, g)
                .map_err(|e| ScenarioError::new("vehicle", e.to_string()))?;
            let airborne = u.start_m.z > 0.0;
            let airframe = match s.plant {
                PlantKind::Quadrotor => {
                    let plant = QuadrotorPlant::new(true_vehicle.clone(), g)
                        .map_err(|e| ScenarioError::new("vehicle", e.to_string()))?;
                    // A UAV that starts above the ground starts in hover there.
                    let w0 = if airborne {
                        true_vehicle.hover_rotor_speed_radps(g)
                    } else {
                        true_vehicle.rotor_speed_min_radps
                    };
                    Airframe::Quadrotor {
                        plant,
                        state: QuadState::at_rest(u.start_m, u.start_yaw_rad, w0),
                    }
                }
                PlantKind::DoubleIntegrator => Airframe::PointMass {
                    plant: PointMassPlant {
                        mass_kg: true_vehicle.mass_kg,
                        drag_n_s_per_m: Vector3::from(true_vehicle.drag_diag_n_s_per_m()),
                        gravity_mps2: g,
                    },
                    state: PointMassState {
                        position_m: u.start_m,
                        velocity_mps: Vector3::zeros(),
                        world_from_body: UnitQuaternion::from_euler_angles(
                            0.0,
                            0.0,
                            u.start_yaw_rad,
                        ),
                    },
                },
            };
            let stream = index as u64 * 16;
            let turbulence = match d.turbulence {
                TurbulenceSeverity::None => None,
                sev => Some(
                    DrydenTurbulence::new(
                        sev,
                        scenario.turbulence_altitude_m(),
                        scenario.turbulence_airspeed_mps(),
                        d.wind_mps,
                        control_dt,
                        seeded_rng(scenario.seed, stream + 1),
                    )
                    .map_err(|e| ScenarioError::new("disturbance.turbulence", e.to_string()))?,
                ),
            };
            // The controllers know their sensor's latency (as PX4's EKF2 is told it).
            let measurement_delay_steps =
                DelayLine::new(1e-3 * d.position_latency_ms, control_dt).steps();
            let accel_disturbance = (d.accel_noise_mps2 > 0.0).then(|| {
                GaussMarkovAccel::new(
                    d.accel_noise_mps2,
                    d.accel_noise_correlation_s,
                    control_dt,
                    seeded_rng(scenario.seed, stream + 2),
                )
            });
            // The conventional position controller with its observer (the PID and
            // the leader-follower baseline).
            let pid_stack = || -> Result<(PositionPid, ExtendedStateObserver), ScenarioError> {
                let observer = ExtendedStateObserver::new(
                    control_dt,
                    scenario.controller.observer_bandwidth_radps,
                    u.start_m,
                )
                .map_err(|e| {
                    ScenarioError::new("controller.observer_bandwidth_radps", e.to_string())
                })?
                .with_measurement_delay(measurement_delay_steps);
                let pid = PositionPid::new(
                    scenario.controller.pid,
                    inner.max_horizontal_accel_mps2(),
                    0.8 * g,
                );
                Ok((pid, observer))
            };
            let outer = match scenario.controller.kind {
                ControllerKind::PositionPid => {
                    let (pid, observer) = pid_stack()?;
                    OuterLoop::Pid { pid, observer }
                }
                ControllerKind::LeaderFollower => {
                    let (graph, _) = formation_parts.as_ref().expect("built above");
                    let (pid, observer) = pid_stack()?;
                    // The leader if it hears it, else its first in-neighbour.
                    let parent_id = (u.leader_gain == 0.0)
                        .then(|| graph.neighbours(index).first().map(|&j| graph.ids()[j]))
                        .flatten();
                    OuterLoop::LeaderFollower {
                        pid,
                        observer,
                        parent_id,
                        latest: None,
                        seq: 0,
                        // Only to UAVs that follow it.
                        sends: graph.receivers(index).iter().any(|&r| {
                            scenario.uavs[r].leader_gain == 0.0
                                && graph.neighbours(r).first() == Some(&index)
                        }),
                    }
                }
                ControllerKind::Formation => {
                    let (graph, design) = formation_parts.as_ref().expect("built above");
                    let f = &scenario.controller.formation;
                    let cfg = AgentConfig {
                        id: u.id,
                        offset_m: u.offset_m,
                        leader_gain: u.leader_gain,
                        neighbour_ids: graph
                            .neighbours(index)
                            .iter()
                            .map(|&j| graph.ids()[j])
                            .collect(),
                        trigger: f.trigger,
                        control_dt_s: control_dt,
                        leader_feedforward: f.leader_feedforward,
                        disturbance_compensation: f.disturbance_compensation,
                        max_horizontal_accel_mps2: inner.max_horizontal_accel_mps2(),
                        max_vertical_accel_mps2: 0.8 * g,
                        actuation: match (s.plant, f.observer_input) {
                            (PlantKind::Quadrotor, ObserverInput::Realised) => {
                                Some(ActuationLag::of_vehicle(&scenario.vehicle))
                            }
                            _ => None,
                        },
                        measurement_delay_steps,
                        estimator: scenario.attack.estimator,
                        detection_margin_s: scenario.attack.detection_margin_s,
                        neighbour_timeout_s: scenario.attack.neighbour_timeout_s,
                    };
                    let agent =
                        FormationAgent::new(cfg, design.clone(), u.start_m).map_err(|e| {
                            ScenarioError::new("controller.observer_omega_rad_s", e.to_string())
                        })?;
                    OuterLoop::Formation(agent)
                }
            };
            let mut metrics = UavMetrics::new(u.id, s.settle_s, control_dt, step_test);
            if scenario.controller.kind.uses_network() {
                metrics = metrics.with_communication();
                metrics = metrics.with_faults(
                    attack_schedule.last_end_s(),
                    scenario.attack.recovery_bound_m,
                );
            }
            let avoider = (scenario.avoidance.config.method != AvoidanceMethod::None).then(|| {
                Avoider::new(
                    scenario.avoidance.config,
                    u.id,
                    scenario.vehicle.body_radius_m,
                    AccelLimits {
                        horizontal_mps2: inner.max_horizontal_accel_mps2(),
                        vertical_mps2: 0.8 * g,
                        response_lag_s: match s.plant {
                            PlantKind::Quadrotor => inner_loop_lag_s(&scenario.vehicle),
                            PlantKind::DoubleIntegrator => 0.0,
                        },
                    },
                )
            });
            let hold_pid = PositionPid::new(
                scenario.controller.pid,
                inner.max_horizontal_accel_mps2(),
                0.8 * g,
            );
            let hover_sp = inner.setpoint(&Vector3::zeros(), u.start_yaw_rad, &Vector3::zeros());
            let rotor0 = match &airframe {
                Airframe::Quadrotor { state, .. } => state.rotor_speeds_radps,
                Airframe::PointMass { .. } | Airframe::External { .. } => [f64::NAN; 4],
            };
            agents.push(Agent {
                id: u.id,
                logged: s.log_uavs.as_ref().is_none_or(|l| l.contains(&u.id)),
                offset_m: u.offset_m,
                airframe,
                inner,
                outer,
                triggered_now: false,
                denied: false,
                departure: scenario
                    .attack
                    .departures
                    .iter()
                    .find(|d| d.0 == u.id)
                    .map(|&(_, s0, s1)| (s0, s1)),
                landing_spot_m: None,
                position_noise: GaussianNoise::new(
                    d.position_noise_m,
                    seeded_rng(scenario.seed, stream),
                ),
                position_delay: DelayLine::new(1e-3 * d.position_latency_ms, control_dt),
                turbulence,
                accel_disturbance,
                mean_wind_mps: d.wind_mps,
                setpoint: hover_sp,
                accel_cmd_mps2: Vector3::zeros(),
                rotor_cmd_radps: rotor0,
                reference: ReferenceSample::default(),
                measured_position_m: u.start_m,
                metrics,
                avoider,
                track: AvoidTrack::new(),
                energy: EnergyMeter::default(),
                energy_params: EnergyParams::for_preset(scenario.vehicle_preset),
                torque_coeff_nm_per_radps2: true_vehicle.torque_coeff_nm_per_radps2,
                thrust_coeff: true_vehicle.thrust_coeff_n_per_radps2,
                mode: VehicleMode::Auto,
                offboard: None,
                hold_at_m: u.start_m,
                hold_yaw_rad: u.start_yaw_rad,
                hold_pid,
                velocity_integral_mps: Vector3::zeros(),
                yaw_cmd_rad: u.start_yaw_rad,
            });
        }
        let total_ticks = (scenario.duration_s * s.plant_rate_hz as f64).round() as u64;
        let feedforward_lead_s = match s.plant {
            PlantKind::Quadrotor => inner_loop_lag_s(&scenario.vehicle),
            PlantKind::DoubleIntegrator => 0.0,
        };
        // The point-mass step is too cheap to be worth a thread hand-off.
        let parallel_min_uavs = match s.plant {
            PlantKind::Quadrotor => PARALLEL_MIN_UAVS,
            PlantKind::DoubleIntegrator => usize::MAX,
        };
        let formation = formation_parts.map(|(graph, design)| {
            let model = LinkModel {
                latency_s: scenario.network.latency_s,
                loss: scenario.network.loss,
                ..scenario.network.impairments
            };
            let mut links = Vec::with_capacity(graph.link_count());
            let ids = graph.ids();
            for j in 0..graph.len() {
                for &i in graph.receivers(j) {
                    let own = scenario
                        .network
                        .overrides
                        .iter()
                        .find(|(l, _)| *l == [ids[j], ids[i]])
                        .map(|(_, m)| *m);
                    links.push((j, i, own.unwrap_or(model)));
                }
            }
            let index: std::collections::HashMap<u32, usize> = graph
                .ids()
                .iter()
                .enumerate()
                .map(|(i, &id)| (id, i))
                .collect();
            let jammed = scenario
                .attack
                .links
                .as_ref()
                .map(|l| l.iter().map(|[a, b]| (index[a], index[b])).collect());
            FormationRuntime {
                network: SimNetwork::new(
                    graph.len(),
                    &links,
                    scenario.seed ^ 0x6e65_7477_6f72_6b00,
                )
                .with_attack(attack_schedule.clone(), jammed)
                .with_silences(
                    &scenario
                        .attack
                        .silences
                        .iter()
                        .map(|&(id, a, b)| (index[&id], a, b))
                        .collect::<Vec<_>>(),
                ),
                xi1: design.gains.xi1,
                floor: scenario.controller.formation.trigger.floor,
                trigger: match scenario.controller.kind {
                    ControllerKind::LeaderFollower => "leader-follower",
                    _ => scenario.controller.formation.trigger.mode.name(),
                },
                eta1_min: design.eta1_min,
                q_weight: design.gains.q_weight,
                eta1: design.gains.eta1,
                chosen_gains: scenario.controller.formation.choose.names(),
                observer_input: scenario.controller.formation.observer_input.name(),
                inner_bandwidth_radps: scenario.inner_bandwidth_radps(),
                separation_ratio: scenario
                    .inner_bandwidth_radps()
                    .and_then(|bw| design.separation_ratio(bw)),
                min_damping: scenario
                    .actuation_lag()
                    .and_then(|lag| design.min_damping_with_lag(&lag)),
                graph,
            }
        });
        Ok(Self {
            checks_geometry: scenario.uavs.len() > 1 || !map.is_empty(),
            map,
            body_radius_m: true_vehicle.body_radius_m,
            broadphase: Broadphase::default(),
            goal_m: scenario.goal_m(),
            control_dt_s: control_dt,
            control_div: (s.plant_rate_hz / s.control_rate_hz) as u64,
            inner_div: (s.plant_rate_hz / s.inner_rate_hz) as u64,
            log_div: (s.plant_rate_hz / s.log_rate_hz) as u64,
            scenario,
            agents,
            tick: 0,
            total_ticks,
            dt_s,
            status: None,
            feedforward_lead_s,
            parallel_min_uavs,
            unreachable: Vec::new(),
            formation,
            warnings,
            pending_events: Vec::new(),
            local: None,
            outbox: Vec::new(),
            mode_changes: Vec::new(),
        })
    }

    /// One UAV of the scenario's formation, for a process of the distributed runtime:
    /// the same plant, inner loops, controller and triggering rule as
    /// [`new`](Self::new), but only for `uav_id`. Its broadcasts go to an outbox
    /// ([`take_outbox`](Self::take_outbox)) instead of the simulated network, and the
    /// messages of its in-neighbours come in through [`deliver`](Self::deliver),
    /// which passes them through the scenario's attack and link models on the
    /// receiving side. What needs the other UAVs' true state (inter-UAV collision
    /// checks and the avoider's sensing of other UAVs, the h1 oracle, the leader's
    /// reachability) is not available here.
    pub fn member(scenario: Scenario, uav_id: u32) -> Result<Self, ScenarioError> {
        let Some(index) = scenario.uavs.iter().position(|u| u.id == uav_id) else {
            let ids: Vec<String> = scenario.uavs.iter().map(|u| u.id.to_string()).collect();
            return Err(ScenarioError::new(
                "uav",
                format!("no UAV {uav_id} in the scenario (UAVs: {})", ids.join(", ")),
            ));
        };
        let mut sim = Self::new(scenario)?;
        let own = sim.agents.swap_remove(index);
        sim.agents = vec![own];
        sim.local = Some(index);
        sim.checks_geometry = !sim.map.is_empty();
        Ok(sim)
    }

    /// Member mode: the UAV this simulation flies.
    pub fn member_uav(&self) -> Option<u32> {
        self.local.map(|_| self.agents[0].id)
    }

    /// Member mode: the UAVs whose messages this UAV listens to (its in-neighbours
    /// in the communication graph; for the leader-follower scheme the one it
    /// follows is among them). Empty outside member mode.
    pub fn member_sources(&self) -> Vec<u32> {
        self.member_links(Graph::neighbours)
    }

    /// Member mode: the UAVs that listen to this one.
    pub fn member_receivers(&self) -> Vec<u32> {
        self.member_links(Graph::receivers)
    }

    fn member_links(&self, side: fn(&Graph, usize) -> &[usize]) -> Vec<u32> {
        let (Some(k), Some(f)) = (self.local, self.formation.as_ref()) else {
            return Vec::new();
        };
        side(&f.graph, k)
            .iter()
            .map(|&j| f.graph.ids()[j])
            .collect()
    }

    /// Member mode: hands a message from the real network to this UAV, at the
    /// current simulated time. It goes through the scenario's attack, outage and
    /// link models for the link sender → this UAV (receiving-side injection) and
    /// reaches the controller at the first control step after its arrival. `None`
    /// when there is no such link (not member mode, or the sender is not an
    /// in-neighbour).
    pub fn deliver(&mut self, msg: &StateMessage) -> Option<skein_net::LinkOutcome> {
        let k = self.local?;
        let t = self.time_s();
        let f = self.formation.as_mut()?;
        let from = f.graph.ids().iter().position(|&id| id == msg.sender)?;
        f.network.relay(t, from, k, msg)
    }

    /// Member mode: the messages broadcast since the last call, oldest first.
    pub fn take_outbox(&mut self) -> Vec<StateMessage> {
        std::mem::take(&mut self.outbox)
    }

    /// Member mode for a real vehicle: as [`member`](Self::member), but the UAV is
    /// not simulated — its state is what the vehicle last reported
    /// ([`set_external_state`](Self::set_external_state)), and the controller's
    /// output ([`vehicle_command`](Self::vehicle_command)) is for the caller to send
    /// to its autopilot. No measurement noise is added to the reports.
    pub fn member_external(scenario: Scenario, uav_id: u32) -> Result<Self, ScenarioError> {
        let mut sim = Self::member(scenario, uav_id)?;
        let a = &mut sim.agents[0];
        a.airframe = Airframe::External {
            state: PointMassState {
                position_m: a.airframe.position(),
                velocity_mps: a.airframe.velocity(),
                world_from_body: a.airframe.attitude(),
            },
        };
        a.position_noise = GaussianNoise::new(0.0, seeded_rng(0, 0));
        Ok(sim)
    }

    /// The real vehicle's latest report (member mode for a real vehicle). Returns
    /// whether this is such a simulation.
    pub fn set_external_state(&mut self, s: &ExternalState) -> bool {
        if self.local.is_none() {
            return false;
        }
        match self.agents.first_mut().map(|a| &mut a.airframe) {
            Some(Airframe::External { state }) => {
                state.position_m = s.position_m;
                state.velocity_mps = s.velocity_mps;
                state.world_from_body = s.world_from_body;
                true
            }
            _ => false,
        }
    }

    /// Member mode: the controller's latest output for its vehicle.
    pub fn vehicle_command(&self) -> Option<VehicleCommand> {
        self.local?;
        let a = &self.agents[0];
        Some(VehicleCommand {
            t_s: self.time_s(),
            accel_mps2: a.accel_cmd_mps2,
            yaw_rad: a.yaw_cmd_rad,
            velocity_estimate_mps: match &a.outer {
                OuterLoop::Formation(agent) => agent.velocity_estimate(),
                _ => a.airframe.velocity(),
            },
        })
    }

    /// Member mode: whether the formation controller has lost its way to the
    /// leader (its in-neighbours overdue beyond its estimator's horizon): a vehicle
    /// link's cue to stop commanding.
    pub fn member_lost_leader(&self) -> bool {
        self.local.is_some()
            && matches!(&self.agents[0].outer, OuterLoop::Formation(agent) if agent.has_lost_leader())
    }

    /// The UAVs of this simulation, in scenario order.
    pub fn uav_ids(&self) -> Vec<u32> {
        self.agents.iter().map(|a| a.id).collect()
    }

    /// Hands UAV `uav` to a vehicle link (`Hold`, `Offboard`, `Land`) or back to
    /// the scenario's controller (`Auto`). `false` if there is no such UAV.
    pub fn set_mode(&mut self, uav: u32, mode: VehicleMode, reason: &str) -> bool {
        let t = self.time_s();
        let Some(a) = self.agents.iter_mut().find(|a| a.id == uav) else {
            return false;
        };
        change_mode(a, t, mode, reason.into(), &mut self.mode_changes);
        true
    }

    /// Every UAV in `mode` from the start, e.g. a fleet of simulated vehicles
    /// holding where they are until their links take over (`Hold`).
    pub fn with_mode(mut self, mode: VehicleMode) -> Self {
        for a in &mut self.agents {
            a.mode = mode;
        }
        self
    }

    /// An offboard setpoint for UAV `uav`, received now. `false` if no such UAV.
    pub fn set_offboard_setpoint(&mut self, uav: u32, sp: OffboardSetpoint) -> bool {
        let t = self.time_s();
        match self.agents.iter_mut().find(|a| a.id == uav) {
            Some(a) => {
                a.offboard = Some((t, sp));
                true
            }
            None => false,
        }
    }

    /// The mode changes since the last call.
    pub fn take_mode_changes(&mut self) -> Vec<ModeChange> {
        std::mem::take(&mut self.mode_changes)
    }

    /// What an autopilot would report about UAV `uav` now.
    pub fn telemetry(&self, uav: u32) -> Option<VehicleTelemetry> {
        let a = self.agents.iter().find(|a| a.id == uav)?;
        let (rates, airborne) = match &a.airframe {
            Airframe::Quadrotor { state, .. } => {
                (state.body_rates_radps, state.position_m.z > 0.02)
            }
            Airframe::PointMass { state, .. } | Airframe::External { state } => {
                (Vector3::zeros(), state.position_m.z > 0.02)
            }
        };
        Some(VehicleTelemetry {
            uav,
            t_s: self.time_s(),
            position_m: a.airframe.position(),
            velocity_mps: a.airframe.velocity(),
            world_from_body: a.airframe.attitude(),
            body_rates_radps: rates,
            mode: a.mode,
            battery_remaining: a.energy.state_of_charge(&a.energy_params),
            energy_j: a.energy.total_j(),
            airborne,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Formations of at least `n` UAVs step their plants in parallel (default 256);
    /// `usize::MAX` keeps every run sequential. Results do not depend on it.
    pub fn with_parallel_threshold(mut self, n: usize) -> Self {
        self.parallel_min_uavs = n.max(1);
        self
    }

    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt_s
    }

    pub fn total_ticks(&self) -> u64 {
        self.total_ticks
    }

    pub fn status(&self) -> Option<&RunStatus> {
        self.status.as_ref()
    }

    pub fn is_finished(&self) -> bool {
        self.status.is_some()
    }

    /// Outer loop of every UAV at the current time.
    fn control(&mut self) {
        let t = self.time_s();
        let leader = self.scenario.leader.sample(t);
        let dt = 1.0 / self.scenario.sim.control_rate_hz as f64;
        let leader_ahead = self.scenario.leader.sample(t + self.feedforward_lead_s);
        if let Some(f) = self.formation.as_mut() {
            for (to, msg) in f.network.arrivals(t) {
                let a = match self.local {
                    None => &mut self.agents[to],
                    Some(k) if k == to => &mut self.agents[0],
                    Some(_) => continue,
                };
                a.energy.add_messages(&a.energy_params, 0, 1);
                match &mut a.outer {
                    OuterLoop::Formation(agent) => {
                        agent.receive(&msg);
                    }
                    OuterLoop::LeaderFollower {
                        parent_id, latest, ..
                    } => {
                        if *parent_id == Some(msg.sender) && latest.is_none_or(|l| msg.seq > l.seq)
                        {
                            *latest = Some(msg);
                        }
                    }
                    OuterLoop::Pid { .. } => {}
                }
            }
        }
        for a in &mut self.agents {
            let taken = a.airframe.position() + a.position_noise.sample3();
            a.measured_position_m = a.position_delay.push(taken);
        }
        // What each avoider senses of the others: measured positions and velocities
        // of the UAVs within its range (on-board relative sensing, not the network).
        let avoid = self.scenario.avoidance.config;
        let (kin, sensed) = if avoid.method != AvoidanceMethod::None && self.agents.len() > 1 {
            let kin: Vec<Kinematics> = self
                .agents
                .iter()
                .map(|a| Kinematics {
                    position_m: a.measured_position_m,
                    velocity_mps: a.airframe.velocity(),
                })
                .collect();
            let vmax = kin
                .iter()
                .map(|k| k.velocity_mps.norm())
                .fold(0.0, f64::max);
            // As far as any avoider looks for another UAV.
            let range = self.agents[0]
                .avoider
                .as_ref()
                .map_or(0.0, |av| av.reach_m(2.0 * vmax, 2.0));
            let positions: Vec<Vector3<f64>> = kin.iter().map(|k| k.position_m).collect();
            let lists = neighbour_lists(&positions, 2.0 * self.body_radius_m + range);
            (kin, lists)
        } else {
            (Vec::new(), vec![Vec::new(); self.agents.len()])
        };
        let member = self.local.is_some();
        let vertical_limit_mps2 = 0.8 * self.scenario.sim.gravity_mps2;
        for (position, sensed_here) in sensed.iter().enumerate() {
            // The UAV's node in the graph and on the network.
            let index = self.local.unwrap_or(position);
            let a = &mut self.agents[position];
            a.reference = ReferenceSample {
                position_m: leader.position_m + a.offset_m,
                ..leader
            };
            a.triggered_now = false;
            let others: Vec<Kinematics> = sensed_here.iter().map(|&j| kin[j]).collect();
            // The avoider flies on the vehicle's navigation solution (the measured
            // position; the velocity an autopilot's estimator provides, here the
            // true one), not on the formation observer, whose model lags the
            // realised acceleration in hard manoeuvres.
            let nav = Kinematics {
                position_m: a.measured_position_m,
                velocity_mps: a.airframe.velocity(),
            };
            let map = &self.map;
            a.yaw_cmd_rad = a.reference.yaw_rad;
            let velocity_est = if a.mode != VehicleMode::Auto {
                // A vehicle link flies it: offboard setpoints, hold or land, on the
                // autopilot's navigation solution.
                let (accel, yaw) =
                    linked_command(a, t, dt, vertical_limit_mps2, &mut self.mode_changes);
                a.accel_cmd_mps2 = accel;
                a.yaw_cmd_rad = yaw;
                nav.velocity_mps
            } else {
                match &mut a.outer {
                    OuterLoop::Pid { pid, observer } => {
                        let est = observer.correct(&a.measured_position_m);
                        a.accel_cmd_mps2 =
                            pid.update(dt, &est.position_m, &est.velocity_mps, &a.reference);
                        a.accel_cmd_mps2 = shape_by_avoider(
                            &mut a.avoider,
                            &mut a.track,
                            (t, dt),
                            &nav,
                            &a.reference.position_m,
                            a.accel_cmd_mps2,
                            &others,
                            map,
                        );
                        observer.predict(&a.accel_cmd_mps2);
                        est.velocity_mps
                    }
                    OuterLoop::Formation(agent)
                        if a.departure.is_some_and(|(s0, s1)| t >= s0 && t < s1) =>
                    {
                        // Departed: land where it left, then wait on the ground.
                        let p = a.airframe.position();
                        let spot = *a.landing_spot_m.get_or_insert(Vector3::new(p.x, p.y, 0.0));
                        let accel = landing_command(
                            &a.measured_position_m,
                            &agent.velocity_estimate(),
                            &spot,
                        );
                        let est = agent.track_only(&a.measured_position_m, &accel);
                        a.accel_cmd_mps2 = accel;
                        a.metrics.on_absent(dt);
                        est.velocity_mps
                    }
                    OuterLoop::Formation(agent) => {
                        a.landing_spot_m = None;
                        // The pre-planned leader acceleration is fed forward early by the
                        // inner loop's lag, so the realised acceleration is on time.
                        let leader_ff = ReferenceSample {
                            accel_mps2: leader_ahead.accel_mps2,
                            ..leader
                        };
                        let out = match a.avoider.as_mut() {
                            Some(av) => {
                                let slot = a.reference.position_m;
                                let own = nav;
                                let mut result = None;
                                let out = agent.step_shaped(
                                    t,
                                    &a.measured_position_m,
                                    &leader_ff,
                                    &mut |nominal, _est| {
                                        let r = av.command(t, &own, &slot, nominal, &others, map);
                                        result = Some(r);
                                        r.accel_mps2
                                    },
                                );
                                if let Some(r) = result {
                                    a.track.on_step(t, dt, &r);
                                }
                                out
                            }
                            None => agent.step(t, &a.measured_position_m, &leader_ff),
                        };
                        a.accel_cmd_mps2 = out.accel_cmd_mps2;
                        a.triggered_now = out.triggered;
                        if agent.is_denied() && !a.denied {
                            // Judged against the truth the UAV never sees.
                            let start = self
                                .formation
                                .as_ref()
                                .and_then(|f| attack_under_way(f.network.attack(), t));
                            a.metrics.on_detection(t, start);
                        }
                        a.denied = agent.is_denied();
                        if agent.has_lost_leader() {
                            let own_radio_dead = self
                                .formation
                                .as_ref()
                                .is_some_and(|f| f.network.is_silent(index, t));
                            a.metrics.on_lost_leader(t, dt, own_radio_dead);
                        }
                        if out.triggered {
                            a.metrics.on_trigger(t);
                        }
                        if let (Some(msg), Some(f)) = (out.broadcast, self.formation.as_mut()) {
                            a.metrics.on_transmission();
                            a.energy.add_messages(&a.energy_params, 1, 0);
                            let outbox = member.then_some(&mut self.outbox);
                            send(f, &mut self.pending_events, outbox, t, index, &msg);
                        }
                        agent.velocity_estimate()
                    }
                    OuterLoop::LeaderFollower {
                        pid,
                        observer,
                        parent_id,
                        latest,
                        seq,
                        sends,
                    } => {
                        let est = observer.correct(&a.measured_position_m);
                        // The own slot, moved by the parent's deviation from its slot
                        // (extrapolated over the message's age).
                        let reference = match (parent_id.is_some(), latest.as_ref()) {
                            (true, Some(m)) => {
                                let age = (t - m.stamp_s).max(0.0);
                                let dp =
                                    Vector3::new(m.delta_hat[0], m.delta_hat[1], m.delta_hat[2]);
                                let dv =
                                    Vector3::new(m.delta_hat[3], m.delta_hat[4], m.delta_hat[5]);
                                ReferenceSample {
                                    position_m: a.reference.position_m + dp + dv * age,
                                    velocity_mps: a.reference.velocity_mps + dv,
                                    ..a.reference
                                }
                            }
                            _ => a.reference,
                        };
                        a.accel_cmd_mps2 =
                            pid.update(dt, &est.position_m, &est.velocity_mps, &reference);
                        a.accel_cmd_mps2 = shape_by_avoider(
                            &mut a.avoider,
                            &mut a.track,
                            (t, dt),
                            &nav,
                            &reference.position_m,
                            a.accel_cmd_mps2,
                            &others,
                            map,
                        );
                        observer.predict(&a.accel_cmd_mps2);
                        if let (true, Some(f)) = (*sends, self.formation.as_mut()) {
                            *seq += 1;
                            let dp = est.position_m - a.reference.position_m;
                            let dv = est.velocity_mps - leader.velocity_mps;
                            let msg = StateMessage {
                                sender: a.id,
                                seq: *seq,
                                stamp_s: t,
                                kind: skein_formation::message::MessageKind::Trigger,
                                delta_hat: [dp.x, dp.y, dp.z, dv.x, dv.y, dv.z],
                                z: [0.0; 6],
                                feedback_mps2: [0.0; 3],
                                output_error_m: [0.0; 3],
                                next_due_s: t + dt,
                            };
                            a.metrics.on_trigger(t);
                            a.metrics.on_transmission();
                            a.energy.add_messages(&a.energy_params, 1, 0);
                            let outbox = member.then_some(&mut self.outbox);
                            send(f, &mut self.pending_events, outbox, t, index, &msg);
                        }
                        est.velocity_mps
                    }
                }
            };
            if let Some((thrust_n, specific_z, body_z)) = a.thrust_and_specific_force() {
                a.inner
                    .update_mass_estimate(dt, thrust_n, specific_z, &body_z, &velocity_est);
            }
            a.setpoint = a
                .inner
                .setpoint(&a.accel_cmd_mps2, a.yaw_cmd_rad, &velocity_est);
            if let Some(turb) = a.turbulence.as_mut() {
                turb.step();
            }
            if let Some(dist) = a.accel_disturbance.as_mut() {
                dist.step();
            }
        }
        self.check_h1();
        self.check_reachability(t);
    }

    /// The truth the UAVs do not see: which UAVs the leader cannot reach while radios
    /// are dead (recorded for the summary).
    fn check_reachability(&mut self, t: f64) {
        let Some(f) = self.formation.as_ref() else {
            return;
        };
        if self.local.is_some() {
            return;
        }
        if self.scenario.attack.silences.is_empty() {
            return;
        }
        let removed: Vec<bool> = (0..f.graph.len())
            .map(|i| f.network.is_silent(i, t))
            .collect();
        for id in f.graph.unreachable_without(&removed) {
            if !self.unreachable.contains(&id) {
                self.unreachable.push(id);
            }
        }
    }

    /// Counts, for every UAV that did not trigger now, whether the event condition
    /// h1 holds on the true current information of its neighbours (an oracle only
    /// the simulator has). Cost: one pass over the links.
    fn check_h1(&mut self) {
        let t = self.time_s();
        let Some(f) = self.formation.as_ref() else {
            return;
        };
        if self.local.is_some() {
            return;
        }
        let deltas: Vec<Vector6<f64>> = self
            .agents
            .iter()
            .map(|a| match &a.outer {
                OuterLoop::Formation(agent) => agent.delta_hat(),
                OuterLoop::Pid { .. } | OuterLoop::LeaderFollower { .. } => Vector6::zeros(),
            })
            .collect();
        for (i, a) in self.agents.iter_mut().enumerate() {
            let OuterLoop::Formation(agent) = &a.outer else {
                continue;
            };
            if a.triggered_now {
                continue;
            }
            let mut z = deltas[i] * f.graph.leader_gain(i);
            for &j in f.graph.neighbours(i) {
                z += deltas[i] - deltas[j];
            }
            if skein_formation::trigger::h1_trips(&agent.held_z(), &z, f.xi1, f.floor + 1e-9) {
                a.metrics.on_h1_violation(t);
            }
        }
    }

    fn metrics_and_log<R: Recorder>(
        &mut self,
        recorder: &mut R,
        log: bool,
    ) -> Result<(), R::Error> {
        let t = self.time_s();
        let leader = self.scenario.leader.sample(t);
        let attacked = self
            .formation
            .as_ref()
            .is_some_and(|f| f.network.attack().is_attacked(t));
        let av = &self.scenario.avoidance;
        let track_goal = av.reported();
        for a in &mut self.agents {
            let p = a.airframe.position();
            let error = (p - leader.position_m - a.offset_m).norm();
            if track_goal {
                let tr = &mut a.track;
                tr.above_reform_now = error > av.reform_error_m;
                if tr.above_reform_now {
                    tr.last_above_reform_s = Some(t);
                }
                tr.goal_error_m = (p - self.goal_m - a.offset_m).norm();
                if tr.goal_error_m < av.goal_tolerance_m && tr.goal_time_s.is_none() {
                    tr.goal_time_s = Some(t);
                }
            }
            let q = a.airframe.attitude();
            let e = EulerZyx::from_quaternion(&q);
            let cmd = EulerZyx::from_quaternion(&a.setpoint.world_from_body);
            let body_z = q * Vector3::z();
            let sample = MetricSample {
                t_s: t,
                formation_error_m: error,
                roll_pitch_error_rad: match a.airframe {
                    Airframe::Quadrotor { .. } => Some(
                        wrap_angle_rad(e.roll_rad - cmd.roll_rad)
                            .abs()
                            .max(wrap_angle_rad(e.pitch_rad - cmd.pitch_rad).abs()),
                    ),
                    Airframe::PointMass { .. } | Airframe::External { .. } => None,
                },
                yaw_error_rad: wrap_angle_rad(e.yaw_rad - a.reference.yaw_rad),
                tilt_rad: body_z.z.clamp(-1.0, 1.0).acos(),
            };
            a.metrics.observe(&sample);
            a.metrics.observe_attack(t, error, attacked);
            if log && a.logged {
                let (rates, rotors) = match &a.airframe {
                    Airframe::Quadrotor { state, .. } => {
                        (state.body_rates_radps, state.rotor_speeds_radps)
                    }
                    Airframe::PointMass { .. } | Airframe::External { .. } => {
                        (Vector3::repeat(f64::NAN), [f64::NAN; 4])
                    }
                };
                recorder.record(&TrajectoryRow {
                    t_s: t,
                    uav: a.id,
                    position_m: p,
                    velocity_mps: a.airframe.velocity(),
                    roll_rad: e.roll_rad,
                    pitch_rad: e.pitch_rad,
                    yaw_rad: e.yaw_rad,
                    body_rates_radps: rates,
                    rotor_speeds_radps: rotors,
                    accel_cmd_mps2: a.accel_cmd_mps2,
                    roll_cmd_rad: cmd.roll_rad,
                    pitch_cmd_rad: cmd.pitch_rad,
                    yaw_cmd_rad: cmd.yaw_rad,
                    thrust_cmd_n: a.setpoint.thrust_world_n.norm(),
                    ref_position_m: a.reference.position_m,
                    ref_velocity_mps: a.reference.velocity_mps,
                    measured_position_m: a.measured_position_m,
                    formation_error_m: error,
                    wind_mps: a.wind(),
                    energy_j: a.energy.total_j(),
                })?;
            }
        }
        Ok(())
    }

    /// Advances every plant by one step and checks the validity of the result.
    fn plant_step(&mut self) {
        let dt = self.dt_s;
        let inner_tick = self.tick.is_multiple_of(self.inner_div);
        let t_next = (self.tick + 1) as f64 * dt;
        // Each UAV's step touches only its own state, so the parallel and the
        // sequential paths give identical results; failures are taken in UAV order.
        let first_failure = if self.agents.len() >= self.parallel_min_uavs {
            self.agents
                .par_iter_mut()
                .map(|a| a.step_plant(dt, inner_tick, t_next))
                .collect::<Vec<_>>()
                .into_iter()
                .flatten()
                .next()
        } else {
            let mut first = None;
            for a in &mut self.agents {
                if let Some(f) = a.step_plant(dt, inner_tick, t_next) {
                    first.get_or_insert(f);
                }
            }
            first
        };
        if let Some(status) = first_failure {
            self.status.get_or_insert(status);
        }
        if self.checks_geometry && self.status.is_none() {
            if let Some(status) = self.geometry_check(t_next) {
                self.status = Some(status);
            }
        }
        self.tick += 1;
    }

    /// True geometry after a plant step: bodies against obstacles and each other.
    fn geometry_check(&mut self, t_s: f64) -> Option<RunStatus> {
        let r = self.body_radius_m;
        if self.broadphase.stale(t_s) {
            let positions: Vec<Vector3<f64>> =
                self.agents.iter().map(|a| a.airframe.position()).collect();
            let vmax = self
                .agents
                .iter()
                .map(|a| a.airframe.velocity().norm())
                .fold(0.0, f64::max);
            self.broadphase.rebuild(t_s, &positions, vmax, &self.map, r);
            // Sampled values for what is not near enough to be checked exactly.
            if !self.map.is_empty() {
                for (i, a) in self.agents.iter_mut().enumerate() {
                    if self.broadphase.obstacles[i].is_empty() {
                        if let Some(q) = self.map.nearest(&positions[i], r, FAR_CLEARANCE_RANGE_M) {
                            a.track.min_clearance_m = a.track.min_clearance_m.min(q.clearance_m);
                        }
                    }
                }
            }
            if self.agents.len() <= ALL_PAIRS_MAX_UAVS {
                for i in 0..positions.len() {
                    for j in i + 1..positions.len() {
                        let d = (positions[i] - positions[j]).norm();
                        let ti = &mut self.agents[i].track;
                        ti.min_centre_distance_m = ti.min_centre_distance_m.min(d);
                        let tj = &mut self.agents[j].track;
                        tj.min_centre_distance_m = tj.min_centre_distance_m.min(d);
                    }
                }
            }
        }
        let mut failure = None;
        let obstacles = self.map.obstacles();
        for (i, list) in self.broadphase.obstacles.iter().enumerate() {
            let a = &mut self.agents[i];
            let p = a.airframe.position();
            for &k in list {
                let clearance = obstacles[k].signed_distance(&p).0 - r;
                a.track.min_clearance_m = a.track.min_clearance_m.min(clearance);
                if clearance < 0.0 && failure.is_none() {
                    failure = Some(RunStatus::Collision {
                        uav: a.id,
                        t_s,
                        with: describe_obstacle(k, &obstacles[k]),
                        speed_mps: a.airframe.velocity().norm(),
                    });
                }
            }
        }
        for &(i, j) in &self.broadphase.pairs {
            let (pi, vi) = (
                self.agents[i].airframe.position(),
                self.agents[i].airframe.velocity(),
            );
            let (pj, vj) = (
                self.agents[j].airframe.position(),
                self.agents[j].airframe.velocity(),
            );
            let d = (pi - pj).norm();
            for k in [i, j] {
                let tr = &mut self.agents[k].track;
                tr.min_centre_distance_m = tr.min_centre_distance_m.min(d);
            }
            if d < 2.0 * r && failure.is_none() {
                failure = Some(RunStatus::Collision {
                    uav: self.agents[i].id,
                    t_s,
                    with: format!("UAV {}", self.agents[j].id),
                    speed_mps: (vi - vj).norm(),
                });
            }
        }
        failure
    }

    fn flush_events<R: Recorder>(&mut self, recorder: &mut R) -> Result<(), R::Error> {
        for e in self.pending_events.drain(..) {
            recorder.event(&e)?;
        }
        Ok(())
    }

    /// Stops the run here; the summary then says `interrupted`.
    pub fn interrupt(&mut self) {
        let t_s = self.time_s();
        self.status.get_or_insert(RunStatus::Interrupted { t_s });
    }

    /// Runs one plant tick (with whatever loops are due) and returns whether the run
    /// goes on.
    pub fn step<R: Recorder>(&mut self, recorder: &mut R) -> Result<bool, R::Error> {
        if self.is_finished() {
            return Ok(false);
        }
        if self.tick >= self.total_ticks {
            // Final sample at t = duration.
            self.control();
            self.flush_events(recorder)?;
            self.metrics_and_log(recorder, true)?;
            self.status = Some(RunStatus::Completed);
            return Ok(false);
        }
        if self.tick.is_multiple_of(self.control_div) {
            self.control();
            self.flush_events(recorder)?;
            self.metrics_and_log(recorder, self.tick.is_multiple_of(self.log_div))?;
        }
        self.plant_step();
        if self.is_finished() {
            // Log the state that ended the run.
            self.metrics_and_log(recorder, true)?;
            return Ok(false);
        }
        Ok(true)
    }

    /// Runs to the end. `progress` is called with the simulated time now and then;
    /// returning `false` from it interrupts the run (status `interrupted`).
    pub fn run<R: Recorder>(
        &mut self,
        recorder: &mut R,
        mut progress: impl FnMut(f64) -> bool,
    ) -> Result<Summary, R::Error> {
        let report_every = (self.scenario.sim.plant_rate_hz as u64 / 20).max(1);
        while self.step(recorder)? {
            if self.tick.is_multiple_of(report_every) && !progress(self.time_s()) {
                self.interrupt();
                break;
            }
        }
        progress(self.time_s());
        Ok(self.summary())
    }

    /// The summary as of now (complete once the run is finished).
    pub fn summary(&self) -> Summary {
        let status = self.status.clone().unwrap_or(RunStatus::Completed);
        let sc = &self.scenario;
        let avoidance = self.avoidance_summary(&status);
        Summary {
            schema: SCHEMA_VERSION,
            scenario: sc.name.clone(),
            seed: sc.seed,
            status: status.name(),
            status_detail: status.detail(),
            duration_s: sc.duration_s,
            simulated_s: self.time_s(),
            plant: sc.sim.plant.name(),
            vehicle: sc.vehicle_preset.name(),
            controller: sc.controller.kind.name(),
            settle_s: sc.sim.settle_s,
            turbulence: sc.disturbance.turbulence.name(),
            turbulence_airspeed_mps: sc.turbulence_airspeed_mps(),
            plant_steps: self.tick,
            attack_time_s: self.formation.as_ref().and_then(|f| {
                f.network
                    .attack()
                    .last_end_s()
                    .map(|_| f.network.attack().attacked_time_s(self.time_s()))
            }),
            attack_estimator: self.formation.as_ref().and_then(|f| {
                f.network
                    .attack()
                    .last_end_s()
                    .map(|_| sc.attack.estimator.name())
            }),
            warnings: self.warnings.clone(),
            converged: matches!(self.status, Some(RunStatus::Completed))
                && self.agents.iter().all(|a| a.metrics.converged()),
            unreachable_uavs: self.unreachable.clone(),
            formation: self.formation.as_ref().map(|f| {
                let (mut sum, mut count, mut max) = (0.0, 0u64, None::<f64>);
                let mut total = 0;
                for a in &self.agents {
                    let (s2, n, m) = a.metrics.steady_state_sums();
                    sum += s2;
                    count += n;
                    if n > 0 {
                        max = Some(max.map_or(m, |x: f64| x.max(m)));
                    }
                    total += a.metrics.transmissions();
                }
                let elapsed = self.time_s().max(1e-9);
                FormationSummary {
                    trigger: f.trigger,
                    formation_error_ss_max_m: max,
                    formation_error_ss_rms_m: (count > 0).then(|| (sum / count as f64).sqrt()),
                    transmissions_total: total,
                    transmissions_per_uav_per_s: total as f64
                        / (self.agents.len() as f64 * elapsed),
                    links: f.graph.link_count(),
                    eta1_min: f.eta1_min,
                    reform_time_s: avoidance.as_ref().and_then(|a| a.reform_time_s),
                    q_weight: f.q_weight,
                    eta1: f.eta1,
                    chosen_gains: f.chosen_gains.clone(),
                    observer_input: f.observer_input,
                    inner_bandwidth_radps: f.inner_bandwidth_radps,
                    separation_ratio: f.separation_ratio,
                    min_damping: f.min_damping,
                }
            }),
            collision: match &status {
                RunStatus::Collision {
                    uav,
                    t_s,
                    with,
                    speed_mps,
                } => Some(CollisionReport {
                    uav: *uav,
                    with: with.clone(),
                    t_s: *t_s,
                    speed_mps: *speed_mps,
                }),
                _ => None,
            },
            avoidance,
            uavs: self.agents.iter().map(|a| self.uav_summary(a)).collect(),
        }
    }
}

impl Simulation {
    fn uav_summary(&self, a: &Agent) -> crate::UavSummary {
        let mut s = a.metrics.summary();
        let e = &a.energy;
        s.energy_j = e.total_j();
        s.energy_rotor_shaft_j = e.rotor_shaft_j;
        s.energy_drive_loss_j = e.drive_loss_j;
        s.energy_avionics_j = e.avionics_j;
        s.energy_radio_tx_j = e.radio_tx_j;
        s.energy_radio_rx_j = e.radio_rx_j;
        s.mean_power_w = e.total_j() / self.time_s().max(1e-9);
        s.battery_remaining = e.state_of_charge(&a.energy_params);
        let tr = &a.track;
        let finite = |x: f64| x.is_finite().then_some(x);
        if !self.map.is_empty() {
            s.min_obstacle_clearance_m = finite(tr.min_clearance_m);
        }
        if self.agents.len() > 1 {
            s.min_separation_m = finite(tr.min_centre_distance_m);
            s.min_separation_gap_m =
                finite(tr.min_centre_distance_m).map(|d| d - 2.0 * self.body_radius_m);
        }
        if self.scenario.avoidance.reported() {
            s.stall_events = Some(tr.stall_times_s.len() as u32);
            s.stall_times_s = Some(tr.stall_times_s.clone());
            s.reached_goal = Some(tr.goal_error_m < self.scenario.avoidance.goal_tolerance_m);
            s.goal_time_s = tr.goal_time_s;
            s.avoidance_engaged_s = Some(tr.engaged_s);
            s.cbf_infeasible_steps = Some(tr.infeasible_steps);
        }
        s
    }

    fn avoidance_summary(&self, status: &RunStatus) -> Option<AvoidanceSummary> {
        let av = &self.scenario.avoidance;
        if !av.reported() {
            return None;
        }
        let tracks: Vec<&AvoidTrack> = self.agents.iter().map(|a| &a.track).collect();
        let field_exit_s = tracks
            .iter()
            .filter_map(|t| t.last_engaged_s)
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))));
        let reformed = tracks.iter().all(|t| !t.above_reform_now);
        let reformed_at = tracks
            .iter()
            .filter_map(|t| t.last_above_reform_s)
            .map(|t| t + self.control_dt_s)
            .fold(0.0, f64::max);
        let reform_time_s = match (reformed, field_exit_s) {
            (false, _) => None,
            (true, Some(exit)) => Some((reformed_at - exit).max(0.0)),
            (true, None) => Some(0.0),
        };
        let min = |f: &dyn Fn(&AvoidTrack) -> f64| {
            let m = tracks.iter().map(|t| f(t)).fold(f64::INFINITY, f64::min);
            m.is_finite().then_some(m)
        };
        let reached_goal = tracks.iter().all(|t| t.goal_error_m < av.goal_tolerance_m);
        let collided = matches!(status, RunStatus::Collision { .. });
        Some(AvoidanceSummary {
            method: av.config.method.name(),
            obstacles: self.map.len(),
            reform_time_s,
            field_exit_s,
            reform_error_m: av.reform_error_m,
            collisions: u32::from(collided),
            stall_events: tracks.iter().map(|t| t.stall_times_s.len() as u32).sum(),
            min_obstacle_clearance_m: if self.map.is_empty() {
                None
            } else {
                min(&|t| t.min_clearance_m)
            },
            min_separation_m: if self.agents.len() > 1 {
                min(&|t| t.min_centre_distance_m)
            } else {
                None
            },
            min_separation_gap_m: if self.agents.len() > 1 {
                min(&|t| t.min_centre_distance_m).map(|d| d - 2.0 * self.body_radius_m)
            } else {
                None
            },
            reached_goal,
            success: matches!(status, RunStatus::Completed) && reached_goal && reformed,
        })
    }
}

fn describe_obstacle(index: usize, o: &skein_avoid::Obstacle) -> String {
    match o {
        skein_avoid::Obstacle::Column { center_m, .. } => format!(
            "obstacle[{index}] (column at ({:.2}, {:.2}))",
            center_m.x, center_m.y
        ),
        skein_avoid::Obstacle::Sphere { center_m, .. } => format!(
            "obstacle[{index}] (sphere at ({:.2}, {:.2}, {:.2}))",
            center_m.x, center_m.y, center_m.z
        ),
        skein_avoid::Obstacle::Box { min_m, max_m } => format!(
            "obstacle[{index}] (box from ({:.2}, {:.2}, {:.2}) to ({:.2}, {:.2}, {:.2}))",
            min_m.x, min_m.y, min_m.z, max_m.x, max_m.y, max_m.z
        ),
    }
}

/// Broadcasts `msg` from UAV `index` on the simulated network (or, in member mode,
/// into the outbox for the real one) and records the event.
fn send(
    f: &mut FormationRuntime,
    pending: &mut Vec<EventRow>,
    outbox: Option<&mut Vec<StateMessage>>,
    t_s: f64,
    index: usize,
    msg: &StateMessage,
) {
    let ids = f.graph.ids();
    if let Some(outbox) = outbox {
        // The real network decides who hears it; a dead radio sends nothing.
        let receivers: Vec<u32> = f.graph.receivers(index).iter().map(|&i| ids[i]).collect();
        let silent = f.network.is_silent(index, t_s);
        if !silent {
            outbox.push(*msg);
        }
        pending.push(EventRow {
            t_s,
            sender: msg.sender,
            kind: msg.kind.name(),
            receivers: if silent {
                Vec::new()
            } else {
                receivers.clone()
            },
            lost: if silent { receivers } else { Vec::new() },
        });
        return;
    }
    let report = f.network.broadcast(t_s, index, msg);
    pending.push(EventRow {
        t_s,
        sender: msg.sender,
        kind: msg.kind.name(),
        receivers: report.delivered.iter().map(|&i| ids[i]).collect(),
        lost: report
            .lost
            .iter()
            .chain(report.jammed.iter())
            .map(|&i| ids[i])
            .collect(),
    });
}

/// Start of the attack a detection at `t_s` belongs to: the window under way, or one
/// that ended less than a second before (detection lags the start).
fn attack_under_way(schedule: &skein_net::AttackSchedule, t_s: f64) -> Option<f64> {
    schedule
        .windows()
        .iter()
        .rev()
        .find(|w| w.0 <= t_s && t_s < w.1 + 1.0)
        .map(|w| w.0)
}

/// A position controller's command through the UAV's avoider, if it has one, with
/// what the avoider did recorded (the PID and leader–follower outer loops; the
/// formation agent shapes inside its own step).
#[allow(clippy::too_many_arguments)]
fn shape_by_avoider(
    avoider: &mut Option<Avoider>,
    track: &mut AvoidTrack,
    (t_s, dt_s): (f64, f64),
    nav: &Kinematics,
    target_m: &Vector3<f64>,
    nominal_mps2: Vector3<f64>,
    others: &[Kinematics],
    map: &ObstacleMap,
) -> Vector3<f64> {
    let Some(av) = avoider.as_mut() else {
        return nominal_mps2;
    };
    let r = av.command(t_s, nav, target_m, &nominal_mps2, others, map);
    track.on_step(t_s, dt_s, &r);
    r.accel_mps2
}

/// The acceleration and heading of a UAV a vehicle link flies (mode not `Auto`).
fn linked_command(
    a: &mut Agent,
    t_s: f64,
    dt_s: f64,
    vertical_limit_mps2: f64,
    changes: &mut Vec<ModeChange>,
) -> (Vector3<f64>, f64) {
    let p = a.measured_position_m;
    let v = a.airframe.velocity();
    if a.mode == VehicleMode::Offboard {
        match a.offboard {
            Some((at, sp)) if t_s - at <= OFFBOARD_TIMEOUT_S => {
                let mut accel = sp.accel_mps2.unwrap_or_else(Vector3::zeros);
                if let Some(vs) = sp.velocity_mps {
                    let e = vs - v;
                    let i = (a.velocity_integral_mps + e * dt_s)
                        .map(|x| x.clamp(-VELOCITY_INTEGRAL_MAX_M, VELOCITY_INTEGRAL_MAX_M));
                    a.velocity_integral_mps = i;
                    accel +=
                        e * SETPOINT_VELOCITY_GAIN_PER_S + i * SETPOINT_VELOCITY_INTEGRAL_PER_S2;
                }
                if let Some(yaw) = sp.yaw_rad {
                    a.hold_yaw_rad = yaw;
                }
                let accel = skein_vehicle::position::saturate_accel(
                    accel,
                    a.inner.max_horizontal_accel_mps2(),
                    vertical_limit_mps2,
                );
                return (accel, a.hold_yaw_rad);
            }
            _ => {
                let reason = match a.offboard {
                    None => "offboard without a setpoint".to_string(),
                    Some((at, _)) => {
                        format!(
                            "offboard setpoints stopped ({:.2} s since the last)",
                            t_s - at
                        )
                    }
                };
                change_mode(a, t_s, VehicleMode::Hold, reason, changes);
            }
        }
    }
    let accel = match a.mode {
        VehicleMode::Land => {
            landing_command(&p, &v, &Vector3::new(a.hold_at_m.x, a.hold_at_m.y, 0.0))
        }
        _ => {
            let hold = ReferenceSample {
                position_m: a.hold_at_m,
                yaw_rad: a.hold_yaw_rad,
                ..ReferenceSample::default()
            };
            a.hold_pid.update(dt_s, &p, &v, &hold)
        }
    };
    (accel, a.hold_yaw_rad)
}

/// Switches `a` to `to`; entering hold or land fixes where.
fn change_mode(
    a: &mut Agent,
    t_s: f64,
    to: VehicleMode,
    reason: String,
    changes: &mut Vec<ModeChange>,
) {
    if a.mode == to {
        return;
    }
    // Bumpless transfer: the velocity loop's integral starts where the acceleration
    // command was (it carries what the previous controller had learned, e.g. the
    // weight of a heavier vehicle).
    a.velocity_integral_mps = (a.accel_cmd_mps2 / SETPOINT_VELOCITY_INTEGRAL_PER_S2)
        .map(|x| x.clamp(-VELOCITY_INTEGRAL_MAX_M, VELOCITY_INTEGRAL_MAX_M));
    if matches!(to, VehicleMode::Hold | VehicleMode::Land) {
        a.hold_at_m = a.airframe.position();
        a.hold_yaw_rad = EulerZyx::from_quaternion(&a.airframe.attitude()).yaw_rad;
    }
    changes.push(ModeChange {
        t_s,
        uav: a.id,
        from: a.mode,
        to,
        reason,
    });
    a.mode = to;
}

/// Descent to `spot_m` for a departing UAV: a position hold in x and y, a descent at
/// no more than 1 m/s.
fn landing_command(
    measured_m: &Vector3<f64>,
    velocity_mps: &Vector3<f64>,
    spot_m: &Vector3<f64>,
) -> Vector3<f64> {
    let (kp, kv) = (1.0, 2.0);
    let e = spot_m - measured_m;
    let v_target = Vector3::new(kp * e.x, kp * e.y, (kp * e.z).clamp(-1.0, 1.0));
    skein_vehicle::position::saturate_accel((v_target - velocity_mps) * kv, 3.0, 3.0)
}

/// Effective delay of the acceleration response: the attitude loop's 2ζ/ω_n plus
/// the motor spin-up lag.
pub fn inner_loop_lag_s(v: &skein_vehicle::VehicleParams) -> f64 {
    2.0 * v.attitude_damping_ratio / v.attitude_natural_freq_radps + v.motor_time_constant_up_s
}

fn check_finite(uav: u32, t_s: f64, p: &Vector3<f64>, v: &Vector3<f64>) -> Option<RunStatus> {
    if !(p.iter().all(|x| x.is_finite()) && v.iter().all(|x| x.is_finite())) {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: "non-finite state".into(),
        });
    }
    if p.norm() > DIVERGED_POSITION_M || v.norm() > DIVERGED_SPEED_MPS {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: format!(
                "state ran away (|p| = {:.0} m, |v| = {:.0} m/s)",
                p.norm(),
                v.norm()
            ),
        });
    }
    None
}

fn check_quadrotor(uav: u32, t_s: f64, s: &QuadState, contact: GroundContact) -> Option<RunStatus> {
    if !s.is_finite() {
        return Some(RunStatus::Diverged {
            uav,
            t_s,
            reason: "non-finite state".into(),
        });
    }
    if let Some(st) = check_finite(uav, t_s, &s.position_m, &s.velocity_mps) {
        return Some(st);
    }
    if let GroundContact::Impact { vertical_speed_mps } = contact {
        return Some(RunStatus::Collision {
            uav,
            t_s,
            with: "the ground".into(),
            speed_mps: -vertical_speed_mps,
        });
    }
    // Assumption (7): |φ| < π/2, |θ| < π/2. Body z pointing below the horizon means
    // |roll| or |pitch| reached 90°; pitch is read directly from the Euler angles.
    let e = s.euler();
    let body_z_up = (s.world_from_body * Vector3::z()).z;
    let limit = std::f64::consts::FRAC_PI_2 - 1e-6;
    if body_z_up <= 0.0 || e.roll_rad.abs() >= limit || e.pitch_rad.abs() >= limit {
        return Some(RunStatus::AttitudeLimit {
            uav,
            t_s,
            roll_deg: e.roll_rad.to_degrees(),
            pitch_deg: e.pitch_rad.to_degrees(),
        });
    }
    None
}
