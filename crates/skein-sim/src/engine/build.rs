//! Construction of a [`Simulation`] from a validated [`Scenario`], split by concern:
//! the attitude step test and the design warnings, then for each UAV its airframe,
//! disturbances and sensor, outer loop and avoider, then the network.

use super::link_state::LinkState;
use super::member::Fleet;
use super::uav::{
    Airframe, AvoidTrack, Command, Departure, DisturbanceProcesses, Disturbances, Energy,
    EnergyModel, OwnEstimate, Uav,
};
use super::{Clock, FormationRuntime, Simulation};
use crate::metrics::{AttitudeStepTest, UavMetrics};
use crate::named::{ChosenGain, FlownTrigger};
use crate::proximity::Broadphase;
use crate::scenario::envelope::EnvelopeCheck;
use crate::scenario::keys;
use crate::scenario::laws::{LawContext, LawSetup};
use crate::scenario::{
    DesignMargins, MarginShortfall, PlantKind, Scenario, ScenarioError, UavSpec,
};
use crate::sensor::DelayLine;
use crate::status::DivergenceBound;
use nalgebra::{UnitQuaternion, Vector3};
use skein_avoid::avoid::AccelLimits;
use skein_avoid::{AvoidanceMethod, Avoider, ObstacleMap, PlannerMode, Roadmap};
use skein_formation::design::{MIN_DAMPING, OBSERVER_SEPARATION_MARGIN};
use skein_formation::{FormationDesign, Graph};
use skein_law::FlownLaw;
use skein_net::{AttackSchedule, LinkModel, SimNetwork};
use skein_traj::ReferenceSample;
use skein_vehicle::actuation::{ActuationLag, RealisedAccelModel};
use skein_vehicle::atmosphere::{
    seeded_rng, DrydenTurbulence, GaussMarkovAccel, GaussianNoise, TurbulenceSeverity,
};
use skein_vehicle::batch::BatchPlant;
use skein_vehicle::energy::{EnergyMeter, EnergyParams};
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::inner::{attitude_step_response, InnerLoop, ROLL_PITCH_STEP, YAW_STEP};
use skein_vehicle::plant::{QuadState, QuadrotorPlant};
use skein_vehicle::point_mass::{PointMassPlant, PointMassState};
use skein_vehicle::position::PositionPid;
use skein_vehicle::VehicleParams;
use std::sync::Arc;

/// The outer loops command at most this many g up or down. ±0.8 g keeps the
/// collective thrust between 0.2 and 1.8 times hover: the rotors stay above idle
/// going down, and going up every preset (thrust-to-weight ≥ 2) keeps headroom for
/// the attitude torques.
pub const VERTICAL_ACCEL_LIMIT_G: f64 = 0.8;

/// Quadrotor formations at least this large step their UAVs' plants on all cores.
const PARALLEL_MIN_UAVS: usize = 256;

/// Seeded random streams per UAV: UAV k draws from streams 16k + offset.
const STREAMS_PER_UAV: u64 = 16;
const STREAM_POSITION_NOISE: u64 = 0;
const STREAM_TURBULENCE: u64 = 1;
const STREAM_ACCEL_DISTURBANCE: u64 = 2;
/// The simulated network's stream, mixed into the scenario's seed ("network\0").
const NETWORK_SEED_MIX: u64 = 0x6e65_7477_6f72_6b00;

/// Effective delay of the acceleration response: the attitude loop's 2ζ/ω_n plus
/// the motor spin-up lag.
pub fn inner_loop_lag_s(v: &skein_vehicle::VehicleParams) -> f64 {
    2.0 * v.attitude_damping_ratio / v.attitude_natural_freq_radps + v.motor_time_constant_up_s
}

/// What every UAV's construction reads.
struct BuildContext<'a> {
    scenario: &'a Scenario,
    /// The nominal vehicle with the scenario's model errors applied (built once).
    true_vehicle: &'a VehicleParams,
    formation: Option<&'a (Graph, FormationDesign)>,
    attack: &'a AttackSchedule,
    step_test: Option<AttitudeStepTest>,
    control_dt_s: f64,
    /// The free-space roadmap every avoider plans on, where the map needs it.
    roadmap: Option<Arc<Roadmap>>,
    /// The inner loop of the nominal vehicle, as built (every UAV's starts as it).
    inner: InnerLoop,
    /// What every UAV's energy meter needs of the true vehicle.
    energy: Arc<EnergyModel>,
    /// The true vehicle's plant, one for every quadrotor (built once: a large
    /// formation's control step reads it for every UAV, from one place).
    plant: Option<Arc<QuadrotorPlant>>,
}

impl Simulation {
    /// Builds the engine; fails with the scenario field that makes it impossible.
    pub fn new(scenario: Scenario) -> Result<Self, ScenarioError> {
        let ((formation_parts, map), envelope) = scenario.validated_parts_and_envelope()?;
        let s = &scenario.sim;
        let control_dt_s = 1.0 / s.control_rate_hz as f64;
        let attack = AttackSchedule::new(&scenario.attack.model, scenario.duration_s)
            .map_err(|e| ScenarioError::new("attack", e.to_string()))?;
        let true_vehicle = scenario.true_vehicle();
        let cx = BuildContext {
            scenario: &scenario,
            true_vehicle: &true_vehicle,
            formation: formation_parts.as_ref(),
            attack: &attack,
            step_test: attitude_step_test(&scenario, &true_vehicle)?,
            control_dt_s,
            roadmap: roadmap(&scenario, &map),
            inner: InnerLoop::new(&scenario.vehicle, s.gravity_mps2)
                .map_err(|e| ScenarioError::new("vehicle", e.to_string()))?,
            energy: Arc::new(EnergyModel {
                params: EnergyParams::for_preset(scenario.vehicle_preset),
                torque_coeff_nm_per_radps2: true_vehicle.torque_coeff_nm_per_radps2,
                thrust_coeff: true_vehicle.thrust_coeff_n_per_radps2,
            }),
            plant: match s.plant {
                PlantKind::Quadrotor => Some(Arc::new(
                    QuadrotorPlant::new(true_vehicle.clone(), s.gravity_mps2)
                        .map_err(|e| ScenarioError::new("vehicle", e.to_string()))?,
                )),
                PlantKind::DoubleIntegrator => None,
            },
        };
        let uavs = (scenario.uavs.iter().enumerate())
            .map(|(index, u)| build_uav(&cx, index, u))
            .collect::<Result<Vec<_>, _>>()?;
        let mut warnings = design_warnings(&scenario, formation_parts.as_ref());
        warnings.extend(envelope_warnings(&scenario, envelope.as_ref()));
        let clock = Clock {
            tick: 0,
            total_ticks: (scenario.duration_s * s.plant_rate_hz as f64).round() as u64,
            dt_s: 1.0 / s.plant_rate_hz as f64,
            control_dt_s,
            control_div: (s.plant_rate_hz / s.control_rate_hz) as u64,
            inner_div: (s.plant_rate_hz / s.inner_rate_hz) as u64,
            log_div: (s.plant_rate_hz / s.log_rate_hz) as u64,
        };
        let (feedforward_lead_s, parallel_min_uavs) = match s.plant {
            PlantKind::Quadrotor => (inner_loop_lag_s(&scenario.vehicle), PARALLEL_MIN_UAVS),
            // The point-mass step is too cheap to be worth a thread hand-off.
            PlantKind::DoubleIntegrator => (0.0, usize::MAX),
        };
        let formation = formation_parts
            .map(|(graph, design)| formation_runtime(&scenario, graph, &design, &attack));
        // Every quadrotor flies the true vehicle: one batched plant steps them all.
        let batch = uavs.iter().find_map(|a| match &a.airframe {
            Airframe::Quadrotor { plant, .. } => Some(BatchPlant::new((**plant).clone())),
            _ => None,
        });
        let divergence = match scenario.sim.divergence_error_m {
            Some(bound_m) => DivergenceBound::Set { bound_m },
            None => {
                // The largest distance from a slot the scenario itself asks for: a
                // UAV's start, and a departing UAV's landing below its slot.
                let leader = scenario.leader.sample(0.0).position_m;
                let start = scenario
                    .uavs
                    .iter()
                    .map(|u| (u.start_m - leader - u.offset_m).norm());
                let landings = scenario
                    .attack
                    .departures
                    .iter()
                    .filter_map(|&(id, t0, _)| {
                        let u = scenario.uavs.iter().find(|u| u.id == id)?;
                        Some((scenario.leader.sample(t0).position_m + u.offset_m).z.abs())
                    });
                let initial_error_m = start.chain(landings).fold(0.0, f64::max);
                DivergenceBound::FromStart { initial_error_m }
            }
        };
        Ok(Self {
            batch,
            single_plant: false,
            divergence,
            checks_geometry: scenario.uavs.len() > 1 || !map.is_empty(),
            map,
            body_radius_m: true_vehicle.body_radius_m,
            broadphase: Broadphase::default(),
            goal_m: scenario.goal_m(),
            fleet: Fleet::whole(uavs.len()),
            uavs,
            clock,
            scenario,
            status: None,
            feedforward_lead_s,
            parallel_min_uavs,
            unreachable: Vec::new(),
            formation,
            warnings,
            pending_events: Vec::new(),
            h1_states: Vec::new(),
            pending_sends: Vec::new(),
            mode_changes: Vec::new(),
        })
    }
}

/// The attitude loop's step response on the true vehicle (quadrotor plant only).
/// A pure function of the vehicles and the rates, the same for every seed of a
/// campaign: the last few results are kept per thread ([`STEP_TESTS`]).
fn attitude_step_test(
    scenario: &Scenario,
    true_vehicle: &VehicleParams,
) -> Result<Option<AttitudeStepTest>, ScenarioError> {
    let s = &scenario.sim;
    if s.plant != PlantKind::Quadrotor {
        return Ok(None);
    }
    // Every input of the test, each f64 in its shortest round-trip form (so
    // that only the same bits find the same entry).
    let key = format!(
        "{:?}|{:?}|{:?}|{}|{}",
        scenario.vehicle, true_vehicle, s.gravity_mps2, s.plant_rate_hz, s.inner_rate_hz
    );
    let known = STEP_TESTS.with(|m| {
        m.borrow()
            .iter()
            .find_map(|(k, test)| (*k == key).then_some(*test))
    });
    if let Some(test) = known {
        return settled(scenario, test).map(Some);
    }
    let run = |target| {
        attitude_step_response(
            &scenario.vehicle,
            true_vehicle,
            s.gravity_mps2,
            target,
            s.plant_rate_hz,
            s.inner_rate_hz,
        )
        .map(|r| r.settle_s)
        .map_err(|e| ScenarioError::new("vehicle", e.to_string()))
    };
    let test = AttitudeStepTest {
        roll_pitch_settle_s: run(ROLL_PITCH_STEP)?,
        yaw_settle_s: run(YAW_STEP)?,
    };
    STEP_TESTS.with(|m| {
        let mut m = m.borrow_mut();
        if m.len() == STEP_TESTS_KEPT {
            m.remove(0);
        }
        m.push((key, test));
    });
    settled(scenario, test).map(Some)
}

/// The step test, or the refusal of an attitude loop that does not settle its
/// step on the vehicle it flies: in flight its rate shaping would bound the
/// instability to a limit cycle that completes a run metres off its slot.
fn settled(scenario: &Scenario, test: AttitudeStepTest) -> Result<AttitudeStepTest, ScenarioError> {
    if test.roll_pitch_settle_s.is_some() {
        return Ok(test);
    }
    let v = &scenario.vehicle;
    Err(ScenarioError::new(
        "vehicle.attitude_natural_freq_radps",
        format!(
            "the attitude loop ({} rad/s, damping {}) does not settle the Fig 6 step (roll 20°, pitch −15°) within 6 s on this vehicle: too fast for its motors or too lightly damped",
            v.attitude_natural_freq_radps, v.attitude_damping_ratio
        ),
    ))
}

/// How many step-test results each thread keeps.
const STEP_TESTS_KEPT: usize = 8;

thread_local! {
    /// The last step tests this thread ran, by their inputs (a cache of a pure
    /// function: the results are those the test gives, whatever is kept).
    static STEP_TESTS: std::cell::RefCell<Vec<(String, AttitudeStepTest)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// What the user should know about the formation design that did not stop the
/// run (each allowed by a scenario flag).
fn design_warnings(scenario: &Scenario, parts: Option<&(Graph, FormationDesign)>) -> Vec<String> {
    let mut warnings = Vec::new();
    let Some((graph, design)) = parts else {
        return warnings;
    };
    if !design.gain_condition_holds() {
        warnings.push(format!(
            "η1 = {} is below the sufficient condition {:.3} (allow_low_gain = true)",
            design.gains.eta1,
            design.eta1_min.unwrap_or(f64::NAN)
        ));
    }
    let margins = DesignMargins::of(scenario, design);
    let bw = margins.vehicle_inner_bandwidth_radps;
    match margins.shortfall() {
        Some(MarginShortfall::Damping { damping, .. }) => warnings.push(format!(
            "the formation loop through the {bw:.2} rad/s inner loop (observer input {}) has damping {damping:.3}, below the margin {MIN_DAMPING} (allow_fast_design = true)",
            scenario.controller.formation.observer_input.name()
        )),
        Some(MarginShortfall::ObserverSeparation { ratio }) => warnings.push(format!(
            "observer_omega_rad_s {} against the {bw:.2} rad/s inner loop: ratio {ratio:.2} below the margin {OBSERVER_SEPARATION_MARGIN} (allow_fast_design = true)",
            design.gains.observer_omega_radps
        )),
        None => {}
    }
    if margins.settles_after(scenario.sim.settle_s).is_some() {
        warnings.push(margins.settling_message(scenario, design));
    }
    warnings.extend(margins.model_trigger_warnings(scenario, design));
    let trigger = scenario.controller.formation.trigger.mode;
    if design.gains.hold_lead > 0.0 && !trigger.is_predictive() {
        warnings.push(format!(
            "{} = {} has no effect: only the predictive self-trigger leads its hold, and this file's trigger is {}",
            keys::CONTROLLER_HOLD_LEAD,
            design.gains.hold_lead,
            trigger.name()
        ));
    }
    if design.eta1_min.is_none() {
        warnings.push(format!(
            "eigenvalues of M not computed for {} UAVs: the gain condition was not checked",
            graph.len()
        ));
    }
    warnings
}

/// What the envelope check let through: a file beyond the margin or a field
/// too dense for the vehicle (`sim.allow_beyond_envelope = true`), a transient
/// before the steady-state window that asks more than the vehicle has, and
/// listed columns closer than the vehicle can pass between.
fn envelope_warnings(scenario: &Scenario, check: Option<&EnvelopeCheck>) -> Vec<String> {
    let preset = scenario.vehicle_preset.name();
    let beyond = check.and_then(|c| c.beyond_margin()).map(|d| {
        format!(
            "beyond the vehicle's envelope (sim.allow_beyond_envelope = true): {}",
            d.describe(preset)
        )
    });
    let transient = check.and_then(|c| c.saturating_transient()).map(|d| {
        format!(
            "before the steady-state window (sim.settle_s = {}), {}: the UAVs trail their slots while it lasts",
            scenario.sim.settle_s,
            d.describe(preset)
        )
    });
    let dense = scenario.field_too_dense().map(|gap| {
        format!(
            "the field's columns may stand {gap} m apart, narrower than the {preset} can pass ({:.3} m; sim.allow_beyond_envelope = true)",
            scenario.passage_width_m()
        )
    });
    let gaps = scenario.narrow_gaps();
    let narrow = (!gaps.is_empty()).then(|| {
        let pairs: Vec<String> = gaps
            .iter()
            .take(5)
            .map(|g| {
                format!(
                    "obstacle[{}] and obstacle[{}] ({:.3} m)",
                    g.obstacles[0], g.obstacles[1], g.gap_m
                )
            })
            .collect();
        format!(
            "{} gap(s) between listed columns narrower than the {preset} can pass ({:.3} m), which it must go around{}: {}{}",
            gaps.len(),
            scenario.passage_width_m(),
            match scenario.avoidance.config.planner {
                PlannerMode::None => " (avoidance.planner = \"none\": the potential field alone)",
                PlannerMode::Auto | PlannerMode::Roadmap => " (planned round: avoidance.planner)",
            },
            pairs.join(", "),
            if gaps.len() > 5 { ", …" } else { "" }
        )
    });
    beyond
        .into_iter()
        .chain(transient)
        .chain(dense)
        .chain(narrow)
        .collect()
}

/// UAV `index` of the scenario, at rest at its start.
fn build_uav(cx: &BuildContext<'_>, index: usize, u: &UavSpec) -> Result<Uav, ScenarioError> {
    let scenario = cx.scenario;
    let s = &scenario.sim;
    // Every UAV flies the nominal vehicle's loop: clones share its constants.
    let inner = cx.inner.clone();
    let airframe = build_airframe(cx, u);
    let disturbances = build_disturbances(scenario, index, cx.control_dt_s)?;
    let (outer, estimate) = build_outer_loop(cx, index, u, &inner)?;
    let mut metrics = UavMetrics::new(u.id, s.settle_s, cx.control_dt_s, cx.step_test);
    if scenario.controller.kind.uses_network() {
        metrics = metrics
            .with_communication()
            .with_faults(cx.attack.last_end_s(), scenario.attack.recovery_bound_m);
    }
    let rotor0 = match &airframe {
        Airframe::Quadrotor { state, .. } => state.rotor_speeds_radps,
        Airframe::PointMass { .. } | Airframe::External { .. } => [f64::NAN; 4],
    };
    Ok(Uav {
        id: u.id,
        logged: s.log_uavs.as_ref().is_none_or(|l| l.contains(&u.id)),
        offset_m: u.offset_m,
        airframe,
        command: Command {
            setpoint: inner.setpoint(&Vector3::zeros(), u.start_yaw_rad, &Vector3::zeros()),
            accel_mps2: Vector3::zeros(),
            yaw_rad: u.start_yaw_rad,
            heading: skein_vehicle::inner::Heading::new(u.start_yaw_rad),
            rotor_radps: rotor0,
        },
        avoider: build_avoider(scenario, u, &inner, cx.roadmap.as_ref()).map(Box::new),
        link: Box::new(LinkState::new(
            position_pid(scenario, &inner),
            u.start_m,
            u.start_yaw_rad,
        )),
        inner,
        outer,
        estimate: estimate.map(Box::new),
        disturbances,
        energy: Energy {
            meter: EnergyMeter::default(),
            model: cx.energy.clone(),
        },
        departure: Departure {
            window_s: (scenario.attack.departures.iter())
                .find(|d| d.0 == u.id)
                .map(|&(_, s0, s1)| (s0, s1)),
            landing_spot_m: None,
        },
        reference: ReferenceSample::default(),
        measured_position_m: u.start_m,
        triggered_now: false,
        denied: false,
        metrics: Box::new(metrics),
        track: Box::new(AvoidTrack::new()),
        policy_accel_mps2: None,
    })
}

/// The true vehicle's airframe at rest at the UAV's start; one that starts above the
/// ground starts in hover there.
fn build_airframe(cx: &BuildContext<'_>, u: &UavSpec) -> Airframe {
    let true_vehicle = cx.true_vehicle;
    let g = cx.scenario.sim.gravity_mps2;
    match &cx.plant {
        Some(plant) => {
            let w0 = if u.start_m.z > 0.0 {
                true_vehicle.hover_rotor_speed_radps(g)
            } else {
                true_vehicle.rotor_speed_min_radps
            };
            Airframe::Quadrotor {
                plant: Arc::clone(plant),
                state: QuadState::at_rest(u.start_m, u.start_yaw_rad, w0),
            }
        }
        None => Airframe::PointMass {
            plant: PointMassPlant {
                mass_kg: true_vehicle.mass_kg,
                drag_n_s_per_m: Vector3::from(true_vehicle.drag_diag_n_s_per_m()),
                gravity_mps2: g,
            },
            state: PointMassState {
                position_m: u.start_m,
                velocity_mps: Vector3::zeros(),
                world_from_body: UnitQuaternion::from_euler_angles(0.0, 0.0, u.start_yaw_rad),
            },
        },
    }
}

/// UAV `index`'s seeded disturbances and position sensor.
fn build_disturbances(
    scenario: &Scenario,
    index: usize,
    control_dt_s: f64,
) -> Result<Disturbances, ScenarioError> {
    let d = &scenario.disturbance;
    let stream = index as u64 * STREAMS_PER_UAV;
    let turbulence = match d.turbulence {
        TurbulenceSeverity::None => None,
        sev => Some(
            DrydenTurbulence::new(
                sev,
                scenario.turbulence_altitude_m(),
                scenario.turbulence_airspeed_mps(),
                d.wind_mps,
                control_dt_s,
                seeded_rng(scenario.seed, stream + STREAM_TURBULENCE),
            )
            .map_err(|e| ScenarioError::new(keys::DISTURBANCE_TURBULENCE, e.to_string()))?,
        ),
    };
    let accel = (d.accel_noise_mps2 > 0.0).then(|| {
        GaussMarkovAccel::new(
            d.accel_noise_mps2,
            d.accel_noise_correlation_s,
            control_dt_s,
            seeded_rng(scenario.seed, stream + STREAM_ACCEL_DISTURBANCE),
        )
    });
    Ok(Disturbances::new(DisturbanceProcesses {
        position_noise: GaussianNoise::new(
            d.position_noise_m,
            seeded_rng(scenario.seed, stream + STREAM_POSITION_NOISE),
        ),
        position_delay: DelayLine::new(1e-3 * d.position_latency_ms, control_dt_s),
        turbulence,
        accel,
        mean_wind_mps: d.wind_mps,
    }))
}

/// The conventional position PID within the vehicle's envelope (the PID outer loop,
/// the leader–follower baseline and a vehicle link's hold).
fn position_pid(scenario: &Scenario, inner: &InnerLoop) -> PositionPid {
    PositionPid::new(
        scenario.controller.pid,
        inner.max_horizontal_accel_mps2(),
        VERTICAL_ACCEL_LIMIT_G * scenario.sim.gravity_mps2,
    )
}

/// UAV `index`'s law, built by the scenario's registered law (the built-in ones
/// too), and the observer the engine runs for a law without one of its own.
fn build_outer_loop(
    cx: &BuildContext<'_>,
    index: usize,
    u: &UavSpec,
    inner: &InnerLoop,
) -> Result<(Box<dyn FlownLaw>, Option<OwnEstimate>), ScenarioError> {
    let scenario = cx.scenario;
    let registry = crate::scenario::laws::registry();
    let factory = (registry.factory(scenario.controller.kind))
        .ok_or_else(|| registry.unknown(scenario.controller.kind.name()))?;
    // The controllers know their sensor's latency (as PX4's EKF2 is told it).
    let measurement_delay_steps = DelayLine::new(
        1e-3 * scenario.disturbance.position_latency_ms,
        cx.control_dt_s,
    )
    .steps();
    let graph = cx.formation.map(|(g, _)| g);
    let ids_of = |nodes: &[usize]| -> Vec<u32> {
        let g = graph.expect("nodes come from a graph");
        nodes.iter().map(|&j| g.ids()[j]).collect()
    };
    let setup = LawSetup {
        index,
        uav: u,
        in_neighbours: graph
            .map(|g| ids_of(g.neighbours(index)))
            .unwrap_or_default(),
        receivers: graph
            .map(|g| ids_of(g.receivers(index)))
            .unwrap_or_default(),
        control_dt_s: cx.control_dt_s,
        measurement_delay_steps,
        max_horizontal_accel_mps2: inner.max_horizontal_accel_mps2(),
        max_vertical_accel_mps2: VERTICAL_ACCEL_LIMIT_G * scenario.sim.gravity_mps2,
        inner_lag_s: match scenario.sim.plant {
            PlantKind::Quadrotor => inner_loop_lag_s(&scenario.vehicle),
            PlantKind::DoubleIntegrator => 0.0,
        },
    };
    let law_cx = LawContext {
        scenario,
        graph,
        design: cx.formation.map(|(_, d)| d),
    };
    let law = factory.build(&law_cx, &setup)?;
    let estimate = if law.own_estimator() {
        None
    } else {
        let field = |e: &dyn std::fmt::Display| {
            ScenarioError::new(keys::CONTROLLER_OBSERVER_BANDWIDTH_RADPS, e.to_string())
        };
        let observer = ExtendedStateObserver::new(
            cx.control_dt_s,
            scenario.controller.observer_bandwidth_radps,
            u.start_m,
        )
        .map_err(|e| field(&e))?
        .with_measurement_delay(measurement_delay_steps);
        let realised = match scenario.sim.plant {
            PlantKind::Quadrotor => Some(
                RealisedAccelModel::new(
                    &ActuationLag::of_vehicle(&scenario.vehicle),
                    cx.control_dt_s,
                )
                .map_err(|e| field(&e))?,
            ),
            PlantKind::DoubleIntegrator => None,
        };
        Some(OwnEstimate { observer, realised })
    };
    Ok((law, estimate))
}

/// The roadmap every avoider of the scenario plans on, where `avoidance.planner`
/// asks for one ([`skein_avoid::AvoidanceConfig::roadmap`]).
fn roadmap(scenario: &Scenario, map: &ObstacleMap) -> Option<Arc<Roadmap>> {
    let cfg = &scenario.avoidance.config;
    if cfg.method == AvoidanceMethod::None {
        return None;
    }
    cfg.roadmap(map, scenario.vehicle.body_radius_m)
        .map(Arc::new)
}

/// The UAV's avoider, if the scenario avoids.
fn build_avoider(
    scenario: &Scenario,
    u: &UavSpec,
    inner: &InnerLoop,
    roadmap: Option<&Arc<Roadmap>>,
) -> Option<Avoider> {
    (scenario.avoidance.config.method != AvoidanceMethod::None).then(|| {
        let avoider = Avoider::new(
            scenario.avoidance.config,
            u.id,
            scenario.vehicle.body_radius_m,
            AccelLimits {
                horizontal_mps2: inner.max_horizontal_accel_mps2(),
                vertical_mps2: VERTICAL_ACCEL_LIMIT_G * scenario.sim.gravity_mps2,
                response_lag_s: match scenario.sim.plant {
                    PlantKind::Quadrotor => inner_loop_lag_s(&scenario.vehicle),
                    PlantKind::DoubleIntegrator => 0.0,
                },
            },
        );
        match roadmap {
            Some(r) => avoider.with_roadmap(Arc::clone(r)),
            None => avoider,
        }
    })
}

/// The graph's simulated network (links, attack, silences) and what the h1 check
/// and the summary need of the design.
fn formation_runtime(
    scenario: &Scenario,
    graph: Graph,
    design: &FormationDesign,
    attack: &AttackSchedule,
) -> FormationRuntime {
    let model = LinkModel {
        latency_s: scenario.network.latency_s,
        loss: scenario.network.loss,
        ..scenario.network.impairments
    };
    let ids = graph.ids();
    let mut links = Vec::with_capacity(graph.link_count());
    for j in 0..graph.len() {
        for &i in graph.receivers(j) {
            let own = (scenario.network.overrides.iter())
                .find(|(l, _)| *l == [ids[j], ids[i]])
                .map(|(_, m)| *m);
            links.push((j, i, own.unwrap_or(model)));
        }
    }
    let index: std::collections::HashMap<u32, usize> =
        ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let jammed = (scenario.attack.links.as_ref())
        .map(|l| l.iter().map(|[a, b]| (index[a], index[b])).collect());
    let silences: Vec<_> = (scenario.attack.silences.iter())
        .map(|&(id, a, b)| (index[&id], a, b))
        .collect();
    let network = SimNetwork::new(graph.len(), &links, scenario.seed ^ NETWORK_SEED_MIX)
        .with_attack(attack.clone(), jammed)
        .with_silences(&silences);
    let f = &scenario.controller.formation;
    let margins = DesignMargins::of(scenario, design);
    FormationRuntime {
        network,
        xi1: design.gains.xi1,
        floor: f.trigger.floor,
        trigger: (crate::scenario::laws::registry().factory(scenario.controller.kind))
            .map_or(FlownTrigger::Own, |l| l.trigger(scenario)),
        eta1_min: design.eta1_min,
        q_weight: design.gains.q_weight,
        eta1: design.gains.eta1,
        chosen_gains: ChosenGain::of(f.choose),
        observer_input: f.observer_input,
        inner_bandwidth_radps: margins.plant_inner_bandwidth_radps(),
        separation_ratio: margins.plant_separation_ratio(),
        min_damping: margins.min_damping,
        min_damping_full_loop: margins.min_damping_full_loop,
        hold_lead: design.gains.hold_lead,
        graph,
    }
}
