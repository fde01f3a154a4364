//! TOML scenario files (`schema = 1`). The field names are a public format:
//! documented in docs/scenario.md, extended but never renamed.

use crate::IoError;
use nalgebra::Vector3;
use serde::Deserialize;
use skein_avoid::{AvoidanceMethod, Obstacle};
use skein_formation::agent::DenialEstimator;
use skein_formation::design::GainChoice;
use skein_formation::{Graph, SelfTriggerRule, TriggerMode};
use skein_net::{AttackModel, GilbertElliott, LinkModel};
use skein_sim::{
    AttackSpec, AvoidanceSpec, ControllerKind, ControllerSpec, DisturbanceSpec, FieldSpec,
    NetworkSpec, ObserverInput, PlantKind, Scenario, SimConfig, UavSpec,
};
use skein_traj::Trajectory;
use skein_vehicle::atmosphere::TurbulenceSeverity;
use skein_vehicle::params::{FrameLayout, NUMERIC_FIELDS};
use skein_vehicle::Preset;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    #[serde(rename = "schema")]
    _schema: u32,
    name: String,
    duration_s: f64,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    sim: RawSim,
    #[serde(default)]
    vehicle: toml::Table,
    leader: toml::Table,
    #[serde(default, rename = "uav")]
    uavs: Vec<RawUav>,
    #[serde(default)]
    disturbance: RawDisturbance,
    #[serde(default)]
    controller: RawController,
    #[serde(default)]
    network: RawNetwork,
    #[serde(default)]
    attack: RawAttack,
    #[serde(default, rename = "outage")]
    outages: Vec<RawOutage>,
    avoidance: Option<RawAvoidance>,
    #[serde(default, rename = "obstacle")]
    obstacles: Vec<RawObstacle>,
    field: Option<RawField>,
}

/// `[avoidance]`: every field but `method` has a default (docs/avoidance.md).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAvoidance {
    method: String,
    influence_range_m: Option<f64>,
    safety_distance_m: Option<f64>,
    repulsion_gain: Option<f64>,
    inter_uav_gain: Option<f64>,
    braking_accel_mps2: Option<f64>,
    braking_gain_per_s: Option<f64>,
    min_clearance_m: Option<f64>,
    cbf_rate_per_s: Option<f64>,
    sensing_range_m: Option<f64>,
    escape: Option<bool>,
    stall_time_s: Option<f64>,
    stall_speed_mps: Option<f64>,
    stall_distance_m: Option<f64>,
    escape_accel_mps2: Option<f64>,
    escape_timeout_s: Option<f64>,
    escape_progress_m: Option<f64>,
    max_speed_near_mps: Option<f64>,
    reform_error_m: Option<f64>,
    goal_tolerance_m: Option<f64>,
}

/// `[[obstacle]]`: a column (`center_m = [x, y]`, `radius_m`, optional `height_m`),
/// a sphere (`center_m = [x, y, z]`, `radius_m`) or a box (`min_m`, `max_m`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    kind: RawObstacleKind,
    center_m: Option<Vec<f64>>,
    radius_m: Option<f64>,
    height_m: Option<f64>,
    min_m: Option<[f64; 3]>,
    max_m: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum RawObstacleKind {
    Column,
    Sphere,
    Box,
}

/// `[field]`: a seeded random forest of columns.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawField {
    count: usize,
    region_min_m: [f64; 2],
    region_max_m: [f64; 2],
    /// `[min, max]`.
    radius_m: [f64; 2],
    height_m: Option<f64>,
    min_gap_m: f64,
    clear_radius_m: Option<f64>,
}

/// A scripted radio outage: the UAV neither sends nor hears anything.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutage {
    uav: u32,
    /// `silent` (radio dead, default) or `leave` (lands, radio off, rejoins at end_s).
    #[serde(default)]
    kind: RawOutageKind,
    start_s: f64,
    end_s: f64,
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum RawOutageKind {
    #[default]
    Silent,
    Leave,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAttack {
    kind: Option<RawAttackKind>,
    period_s: Option<f64>,
    duty: Option<f64>,
    start_s: Option<f64>,
    end_s: Option<f64>,
    windows_s: Option<Vec<[f64; 2]>>,
    /// Random attacks: minimum spacing τ_D between starts and the ratio T
    /// (attacked fraction at most 1/T), De Persis–Tesi.
    tau_d_s: Option<f64>,
    t_ratio: Option<f64>,
    links: Option<Vec<[u32; 2]>>,
    estimator: Option<RawEstimator>,
    detection_margin_s: Option<f64>,
    recovery_bound_m: Option<f64>,
    neighbour_timeout_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawAttackKind {
    None,
    Periodic,
    Random,
    Windows,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawEstimator {
    Paper,
    Predictive,
    Hold,
    Zero,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNetwork {
    /// `[from, to]` pairs.
    links: Option<Vec<[u32; 2]>>,
    /// Generated links instead of (or in addition to) `links`.
    topology: Option<RawTopology>,
    /// Mean number of neighbours per UAV for `topology = "random"`.
    mean_degree: Option<f64>,
    latency_ms: Option<f64>,
    loss: Option<f64>,
    jitter_ms: Option<f64>,
    /// Gilbert–Elliott bursty loss: per-message probabilities of entering and
    /// leaving the bad state, and the loss probability in it (default 1).
    burst_enter_prob: Option<f64>,
    burst_exit_prob: Option<f64>,
    burst_loss: Option<f64>,
    duplicate: Option<f64>,
    reorder: Option<f64>,
    reorder_delay_ms: Option<f64>,
    /// Links with values of their own: `[[network.link]] from = 1, to = 2, loss = 0.3`.
    #[serde(default)]
    link: Vec<RawLinkOverride>,
}

/// One link's own impairments; unset fields keep the network-wide value.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLinkOverride {
    from: u32,
    to: u32,
    latency_ms: Option<f64>,
    loss: Option<f64>,
    jitter_ms: Option<f64>,
    burst_enter_prob: Option<f64>,
    burst_exit_prob: Option<f64>,
    burst_loss: Option<f64>,
    duplicate: Option<f64>,
    reorder: Option<f64>,
    reorder_delay_ms: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawTopology {
    Ring,
    BidirectionalRing,
    Random,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSim {
    plant: Option<RawPlant>,
    plant_rate_hz: Option<u32>,
    control_rate_hz: Option<u32>,
    inner_rate_hz: Option<u32>,
    log_rate_hz: Option<u32>,
    settle_s: Option<f64>,
    gravity_mps2: Option<f64>,
    log_uavs: Option<Vec<u32>>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawPlant {
    Quadrotor,
    DoubleIntegrator,
}

/// The leader table, dispatched on `kind` by hand so that errors name the field
/// (serde's internally tagged enums lose the key of a mistyped value).
#[derive(Debug, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
enum RawLeader {
    Hover {
        position_m: [f64; 3],
        #[serde(default)]
        yaw_deg: f64,
    },
    Line {
        start_m: [f64; 3],
        speed_mps: f64,
        course_deg: f64,
        ramp_s: Option<f64>,
        #[serde(default)]
        yaw_deg: f64,
    },
    Circle {
        center_m: [f64; 3],
        radius_m: f64,
        speed_mps: f64,
        #[serde(default)]
        phase_deg: f64,
        ramp_s: Option<f64>,
        #[serde(default)]
        yaw_deg: f64,
    },
    Waypoints {
        points_m: Vec<[f64; 3]>,
        speed_mps: f64,
        ramp_s: Option<f64>,
        #[serde(default)]
        hold_s: f64,
        #[serde(default)]
        yaw_deg: f64,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUav {
    id: u32,
    start_m: [f64; 3],
    #[serde(default)]
    offset_m: [f64; 3],
    #[serde(default)]
    start_yaw_deg: f64,
    #[serde(default)]
    leader_gain: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDisturbance {
    wind_mps: Option<[f64; 3]>,
    turbulence: Option<RawTurbulence>,
    turbulence_airspeed_mps: Option<f64>,
    turbulence_altitude_m: Option<f64>,
    accel_noise_mps2: Option<f64>,
    accel_noise_correlation_s: Option<f64>,
    position_noise_m: Option<f64>,
    position_latency_ms: Option<f64>,
    mass_scale: Option<f64>,
    inertia_scale: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawTurbulence {
    None,
    Light,
    Moderate,
    Severe,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    kind: Option<RawControllerKind>,
    observer_bandwidth_radps: Option<f64>,
    pos_p_xy_per_s: Option<f64>,
    pos_p_z_per_s: Option<f64>,
    vel_p_xy_per_s: Option<f64>,
    vel_p_z_per_s: Option<f64>,
    vel_i_xy_per_s2: Option<f64>,
    vel_i_z_per_s2: Option<f64>,
    max_correction_xy_mps: Option<f64>,
    max_correction_z_mps: Option<f64>,
    max_integral_mps2: Option<f64>,
    // Formation controller.
    trigger: Option<RawTrigger>,
    self_trigger_rule: Option<RawSelfRule>,
    periodic_rate_hz: Option<f64>,
    event_use_h2: Option<bool>,
    eta1: Option<f64>,
    xi1: Option<f64>,
    xi2: Option<f64>,
    clip_ratio: Option<f64>,
    q_weight: Option<f64>,
    observer_omega_rad_s: Option<f64>,
    observer_damping: Option<f64>,
    leader_feedforward: Option<bool>,
    disturbance_compensation: Option<bool>,
    allow_low_gain: Option<bool>,
    allow_fast_design: Option<bool>,
    observer_input: Option<RawObserverInput>,
    trigger_floor: Option<f64>,
    min_dwell_s: Option<f64>,
    max_interval_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawObserverInput {
    Realised,
    Commanded,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawControllerKind {
    Pid,
    Formation,
    LeaderFollower,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawTrigger {
    Continuous,
    Periodic,
    Event,
    #[serde(rename = "self")]
    SelfTriggered,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawSelfRule {
    Paper,
    Predictive,
}

/// Reads and validates a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, IoError> {
    let text = std::fs::read_to_string(path).map_err(|source| IoError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scenario(&text, path)
}

/// Parses and validates scenario text; `origin` names it in errors.
pub fn parse_scenario(text: &str, origin: &Path) -> Result<Scenario, IoError> {
    let path = origin.to_path_buf();
    let value: toml::Table = toml::from_str(text).map_err(|e| IoError::Parse {
        path: path.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    reject_non_finite(&toml::Value::Table(value.clone()), "", &path)?;
    match value.get("schema") {
        Some(toml::Value::Integer(1)) => {}
        Some(other) => {
            return Err(invalid(
                &path,
                "schema",
                format!("unsupported schema {other}; this Skein reads schema = 1"),
            ));
        }
        None => {
            return Err(invalid(
                &path,
                "schema",
                "missing; add `schema = 1` at the top",
            ))
        }
    }
    let raw: RawScenario = toml::from_str(text).map_err(|e| IoError::Parse {
        path: path.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let scenario = build(raw, &path)?;
    scenario
        .validate()
        .map_err(|e| invalid(&path, &e.field, e.message))?;
    Ok(scenario)
}

fn invalid(path: &Path, field: &str, message: impl Into<String>) -> IoError {
    IoError::Invalid {
        path: path.to_path_buf(),
        field: field.to_string(),
        message: message.into(),
    }
}

/// TOML admits `nan` and `inf`; no Skein field does.
fn reject_non_finite(v: &toml::Value, at: &str, path: &PathBuf) -> Result<(), IoError> {
    match v {
        toml::Value::Float(f) if !f.is_finite() => Err(invalid(
            path,
            at,
            format!("must be a finite number, got {f}"),
        )),
        toml::Value::Table(t) => {
            for (k, v) in t {
                let child = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                reject_non_finite(v, &child, path)?;
            }
            Ok(())
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                reject_non_finite(v, &format!("{at}[{i}]"), path)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn default_ramp_s(speed_mps: f64) -> f64 {
    // Peak acceleration 1.5·V/T: ≤ 1.5 m/s² at low speed, 3 m/s² at 25 m/s.
    (speed_mps / 2.0).max(2.0)
}

fn parse_leader(table: &toml::Table, path: &Path) -> Result<RawLeader, IoError> {
    let kind = match table.get("kind") {
        Some(toml::Value::String(k)) => k.clone(),
        Some(other) => {
            return Err(invalid(
                path,
                "leader.kind",
                format!("must be a string, got {other}"),
            ))
        }
        None => {
            return Err(invalid(
                path,
                "leader.kind",
                "missing; one of hover, line, circle, waypoints",
            ))
        }
    };
    let mut rest = table.clone();
    rest.remove("kind");
    let mut wrapped = toml::Table::new();
    wrapped.insert(kind.clone(), toml::Value::Table(rest));
    let text = toml::to_string(&wrapped).map_err(|e| invalid(path, "leader", e.to_string()))?;
    toml::from_str::<RawLeader>(&text).map_err(|e| {
        let message = e.message().to_string();
        if message.contains("unknown variant") {
            return invalid(
                path,
                "leader.kind",
                format!("unknown kind `{kind}`; one of hover, line, circle, waypoints"),
            );
        }
        if message.contains("unexpected keys") || message.contains("unknown field") {
            invalid(path, "leader", message)
        } else {
            // Re-map the span onto the key inside the leader table.
            let key = e
                .span()
                .and_then(|span| text.get(..span.start))
                .and_then(|before| before.lines().last())
                .and_then(|line| line.split('=').next())
                .map(|k| k.trim().to_string())
                .filter(|k| !k.is_empty() && !k.starts_with('['));
            let field = key.map_or_else(|| "leader".to_string(), |k| format!("leader.{k}"));
            invalid(path, &field, message)
        }
    })
}

/// The attitude loop runs at 500 Hz or faster: the smallest multiple of the control
/// rate that is at least 500 Hz and divides the plant rate (else the plant rate).
fn default_inner_rate_hz(plant_rate_hz: u32, control_rate_hz: u32) -> u32 {
    if control_rate_hz == 0 || plant_rate_hz == 0 {
        return plant_rate_hz;
    }
    (1..=plant_rate_hz / control_rate_hz)
        .map(|k| k * control_rate_hz)
        .find(|&r| r >= 500 && plant_rate_hz.is_multiple_of(r))
        .unwrap_or(plant_rate_hz)
}

fn build(raw: RawScenario, path: &Path) -> Result<Scenario, IoError> {
    let avoidance = build_avoidance(&raw, path)?;
    let (preset, vehicle) = build_vehicle(&raw.vehicle, path)?;
    let defaults = SimConfig::default();
    let sim = SimConfig {
        plant: match raw.sim.plant {
            None | Some(RawPlant::Quadrotor) => PlantKind::Quadrotor,
            Some(RawPlant::DoubleIntegrator) => PlantKind::DoubleIntegrator,
        },
        plant_rate_hz: raw.sim.plant_rate_hz.unwrap_or(defaults.plant_rate_hz),
        control_rate_hz: raw.sim.control_rate_hz.unwrap_or(defaults.control_rate_hz),
        inner_rate_hz: raw.sim.inner_rate_hz.unwrap_or_else(|| {
            default_inner_rate_hz(
                raw.sim.plant_rate_hz.unwrap_or(defaults.plant_rate_hz),
                raw.sim.control_rate_hz.unwrap_or(defaults.control_rate_hz),
            )
        }),
        log_rate_hz: raw.sim.log_rate_hz.unwrap_or(defaults.log_rate_hz),
        settle_s: raw.sim.settle_s.unwrap_or(defaults.settle_s),
        gravity_mps2: raw.sim.gravity_mps2.unwrap_or(defaults.gravity_mps2),
        log_uavs: raw.sim.log_uavs.clone(),
    };
    let traj_err = |e: skein_traj::TrajectoryError| match e {
        skein_traj::TrajectoryError::Invalid { field, reason } => {
            invalid(path, &format!("leader.{field}"), reason)
        }
    };
    let leader = match parse_leader(&raw.leader, path)? {
        RawLeader::Hover {
            position_m,
            yaw_deg,
        } => Trajectory::hover(v3(position_m), yaw_deg.to_radians()),
        RawLeader::Line {
            start_m,
            speed_mps,
            course_deg,
            ramp_s,
            yaw_deg,
        } => Trajectory::line(
            v3(start_m),
            speed_mps,
            course_deg,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
        RawLeader::Circle {
            center_m,
            radius_m,
            speed_mps,
            phase_deg,
            ramp_s,
            yaw_deg,
        } => Trajectory::circle(
            v3(center_m),
            radius_m,
            speed_mps,
            phase_deg,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
        RawLeader::Waypoints {
            points_m,
            speed_mps,
            ramp_s,
            hold_s,
            yaw_deg,
        } => Trajectory::waypoints(
            points_m.into_iter().map(v3).collect(),
            speed_mps,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            hold_s,
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
    };
    let uavs = raw
        .uavs
        .into_iter()
        .map(|u| UavSpec {
            id: u.id,
            start_m: v3(u.start_m),
            offset_m: v3(u.offset_m),
            start_yaw_rad: u.start_yaw_deg.to_radians(),
            leader_gain: u.leader_gain,
        })
        .collect::<Vec<_>>();
    let network = build_network(&raw.network, &uavs, raw.seed, path)?;
    let mut attack = build_attack(&raw.attack, raw.duration_s, raw.seed, path)?;
    // A departed UAV's radio is off too.
    attack.silences = raw
        .outages
        .iter()
        .map(|o| (o.uav, o.start_s, o.end_s))
        .collect();
    attack.departures = raw
        .outages
        .iter()
        .filter(|o| o.kind == RawOutageKind::Leave)
        .map(|o| (o.uav, o.start_s, o.end_s))
        .collect();
    let dd = DisturbanceSpec::default();
    let d = raw.disturbance;
    let disturbance = DisturbanceSpec {
        wind_mps: d.wind_mps.map(v3).unwrap_or(dd.wind_mps),
        turbulence: match d.turbulence {
            None | Some(RawTurbulence::None) => TurbulenceSeverity::None,
            Some(RawTurbulence::Light) => TurbulenceSeverity::Light,
            Some(RawTurbulence::Moderate) => TurbulenceSeverity::Moderate,
            Some(RawTurbulence::Severe) => TurbulenceSeverity::Severe,
        },
        turbulence_airspeed_mps: d.turbulence_airspeed_mps,
        turbulence_altitude_m: d.turbulence_altitude_m,
        accel_noise_mps2: d.accel_noise_mps2.unwrap_or(dd.accel_noise_mps2),
        accel_noise_correlation_s: d
            .accel_noise_correlation_s
            .unwrap_or(dd.accel_noise_correlation_s),
        position_noise_m: d.position_noise_m.unwrap_or(dd.position_noise_m),
        position_latency_ms: d.position_latency_ms.unwrap_or(dd.position_latency_ms),
        mass_scale: d.mass_scale.unwrap_or(dd.mass_scale),
        inertia_scale: d.inertia_scale.unwrap_or(dd.inertia_scale),
    };
    let mut controller = ControllerSpec::default_for(&vehicle);
    let c = raw.controller;
    controller.kind = match c.kind {
        None | Some(RawControllerKind::Pid) => ControllerKind::PositionPid,
        Some(RawControllerKind::Formation) => ControllerKind::Formation,
        Some(RawControllerKind::LeaderFollower) => ControllerKind::LeaderFollower,
    };
    let f = &mut controller.formation;
    for (slot, value) in [
        (&mut f.gains.eta1, c.eta1),
        (&mut f.gains.xi1, c.xi1),
        (&mut f.gains.xi2, c.xi2),
        (&mut f.gains.q_weight, c.q_weight),
        (&mut f.gains.observer_omega_radps, c.observer_omega_rad_s),
        (&mut f.gains.observer_damping, c.observer_damping),
        (&mut f.trigger.clip_ratio, c.clip_ratio),
        (&mut f.trigger.floor, c.trigger_floor),
        (&mut f.trigger.min_dwell_s, c.min_dwell_s),
        (&mut f.trigger.max_interval_s, c.max_interval_s),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    for (slot, value) in [
        (&mut f.leader_feedforward, c.leader_feedforward),
        (&mut f.disturbance_compensation, c.disturbance_compensation),
        (&mut f.allow_low_gain, c.allow_low_gain),
        (&mut f.allow_fast_design, c.allow_fast_design),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    f.choose = GainChoice {
        q_weight: c.q_weight.is_none(),
        eta1: c.eta1.is_none(),
    };
    f.observer_input = match c.observer_input {
        // A design left to the vehicle uses the vehicle-aware observer; a file that
        // sets q_weight keeps the paper's Eq 12 (docs/robustness.md).
        None if c.q_weight.is_none() => ObserverInput::Realised,
        None => ObserverInput::Commanded,
        Some(RawObserverInput::Realised) => ObserverInput::Realised,
        Some(RawObserverInput::Commanded) => ObserverInput::Commanded,
    };
    f.trigger.mode = match c.trigger {
        None | Some(RawTrigger::SelfTriggered) => {
            TriggerMode::SelfTriggered(match c.self_trigger_rule {
                None | Some(RawSelfRule::Predictive) => SelfTriggerRule::Predictive,
                Some(RawSelfRule::Paper) => SelfTriggerRule::Paper,
            })
        }
        Some(RawTrigger::Continuous) => TriggerMode::Continuous,
        Some(RawTrigger::Periodic) => TriggerMode::Periodic {
            rate_hz: c.periodic_rate_hz.unwrap_or(100.0),
        },
        Some(RawTrigger::Event) => TriggerMode::Event {
            use_h2: c.event_use_h2.unwrap_or(false),
        },
    };
    let g = &mut controller.pid;
    for (slot, value) in [
        (
            &mut controller.observer_bandwidth_radps,
            c.observer_bandwidth_radps,
        ),
        (&mut g.pos_p_xy_per_s, c.pos_p_xy_per_s),
        (&mut g.pos_p_z_per_s, c.pos_p_z_per_s),
        (&mut g.vel_p_xy_per_s, c.vel_p_xy_per_s),
        (&mut g.vel_p_z_per_s, c.vel_p_z_per_s),
        (&mut g.vel_i_xy_per_s2, c.vel_i_xy_per_s2),
        (&mut g.vel_i_z_per_s2, c.vel_i_z_per_s2),
        (&mut g.max_correction_xy_mps, c.max_correction_xy_mps),
        (&mut g.max_correction_z_mps, c.max_correction_z_mps),
        (&mut g.max_integral_mps2, c.max_integral_mps2),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    Ok(Scenario {
        name: raw.name,
        duration_s: raw.duration_s,
        seed: raw.seed,
        sim,
        vehicle_preset: preset,
        vehicle,
        leader,
        uavs,
        disturbance,
        controller,
        network,
        attack,
        avoidance,
    })
}

fn build_avoidance(raw: &RawScenario, path: &Path) -> Result<AvoidanceSpec, IoError> {
    let mut spec = AvoidanceSpec::default();
    if let Some(a) = &raw.avoidance {
        spec.declared = true;
        let c = &mut spec.config;
        c.method = AvoidanceMethod::parse(&a.method).ok_or_else(|| {
            invalid(
                path,
                "avoidance.method",
                format!(
                    "unknown method {:?}: use none, apf, cbf or apf+cbf",
                    a.method
                ),
            )
        })?;
        for (slot, value) in [
            (&mut c.influence_range_m, a.influence_range_m),
            (&mut c.safety_distance_m, a.safety_distance_m),
            (&mut c.repulsion_gain, a.repulsion_gain),
            (&mut c.inter_uav_gain, a.inter_uav_gain),
            (&mut c.braking_accel_mps2, a.braking_accel_mps2),
            (&mut c.braking_gain_per_s, a.braking_gain_per_s),
            (&mut c.min_clearance_m, a.min_clearance_m),
            (&mut c.cbf_rate_per_s, a.cbf_rate_per_s),
            (&mut c.sensing_range_m, a.sensing_range_m),
            (&mut c.stall_time_s, a.stall_time_s),
            (&mut c.stall_speed_mps, a.stall_speed_mps),
            (&mut c.stall_distance_m, a.stall_distance_m),
            (&mut c.escape_accel_mps2, a.escape_accel_mps2),
            (&mut c.escape_timeout_s, a.escape_timeout_s),
            (&mut c.escape_progress_m, a.escape_progress_m),
            (&mut c.max_speed_near_mps, a.max_speed_near_mps),
            (&mut spec.reform_error_m, a.reform_error_m),
            (&mut spec.goal_tolerance_m, a.goal_tolerance_m),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        if let Some(e) = a.escape {
            c.escape = e;
        }
    }
    for (i, o) in raw.obstacles.iter().enumerate() {
        let at = |f: &str| format!("obstacle[{i}].{f}");
        let need = |v: Option<f64>, f: &str| v.ok_or_else(|| invalid(path, &at(f), "is required"));
        let reject = |present: bool, f: &str, kind: &str| {
            if present {
                Err(invalid(path, &at(f), format!("does not apply to a {kind}")))
            } else {
                Ok(())
            }
        };
        let center = o.center_m.as_deref();
        // The centre of a column or a sphere: present, with `n` coordinates.
        let center_of = |n: usize, kind: &str, form: &str| match center {
            Some(c) if c.len() == n => Ok(c),
            Some(c) => Err(invalid(
                path,
                &at("center_m"),
                format!("a {kind}'s centre is {form}, got {} values", c.len()),
            )),
            None => Err(invalid(path, &at("center_m"), "is required")),
        };
        let obstacle = match o.kind {
            RawObstacleKind::Column => {
                reject(o.min_m.is_some(), "min_m", "column")?;
                reject(o.max_m.is_some(), "max_m", "column")?;
                let c = center_of(2, "column", "[x, y]")?;
                Obstacle::Column {
                    center_m: nalgebra::Vector2::new(c[0], c[1]),
                    radius_m: need(o.radius_m, "radius_m")?,
                    height_m: o.height_m,
                }
            }
            RawObstacleKind::Sphere => {
                reject(o.min_m.is_some(), "min_m", "sphere")?;
                reject(o.max_m.is_some(), "max_m", "sphere")?;
                reject(o.height_m.is_some(), "height_m", "sphere")?;
                let c = center_of(3, "sphere", "[x, y, z]")?;
                Obstacle::Sphere {
                    center_m: Vector3::new(c[0], c[1], c[2]),
                    radius_m: need(o.radius_m, "radius_m")?,
                }
            }
            RawObstacleKind::Box => {
                reject(center.is_some(), "center_m", "box")?;
                reject(o.radius_m.is_some(), "radius_m", "box")?;
                reject(o.height_m.is_some(), "height_m", "box")?;
                let min_m = o
                    .min_m
                    .ok_or_else(|| invalid(path, &at("min_m"), "is required"))?;
                let max_m = o
                    .max_m
                    .ok_or_else(|| invalid(path, &at("max_m"), "is required"))?;
                Obstacle::Box {
                    min_m: v3(min_m),
                    max_m: v3(max_m),
                }
            }
        };
        obstacle.validate().map_err(|e| {
            let field = match &e {
                skein_avoid::ObstacleError::NotPositive { field, .. }
                | skein_avoid::ObstacleError::NotFinite { field } => at(field),
                skein_avoid::ObstacleError::EmptyBox => at("max_m"),
            };
            invalid(path, &field, e.to_string())
        })?;
        spec.obstacles.push(obstacle);
    }
    if let Some(f) = &raw.field {
        spec.field = Some(FieldSpec {
            count: f.count,
            region_min_m: nalgebra::Vector2::from(f.region_min_m),
            region_max_m: nalgebra::Vector2::from(f.region_max_m),
            radius_min_m: f.radius_m[0],
            radius_max_m: f.radius_m[1],
            height_m: f.height_m,
            min_gap_m: f.min_gap_m,
            clear_radius_m: f.clear_radius_m.unwrap_or(1.0),
        });
    }
    Ok(spec)
}

fn build_attack(
    raw: &RawAttack,
    duration_s: f64,
    seed: u64,
    path: &Path,
) -> Result<AttackSpec, IoError> {
    let defaults = AttackSpec::default();
    let start_s = raw.start_s.unwrap_or(0.0);
    let end_s = raw.end_s.unwrap_or(duration_s);
    let need = |field: &str, v: Option<f64>| {
        v.ok_or_else(|| invalid(path, &format!("attack.{field}"), "required for this kind"))
    };
    let model = match raw.kind.unwrap_or(RawAttackKind::None) {
        RawAttackKind::None => AttackModel::None,
        RawAttackKind::Periodic => AttackModel::Periodic {
            period_s: need("period_s", raw.period_s)?,
            duty: need("duty", raw.duty)?,
            start_s,
            end_s,
        },
        RawAttackKind::Random => AttackModel::Random {
            tau_d_s: need("tau_d_s", raw.tau_d_s)?,
            t_ratio: need("t_ratio", raw.t_ratio)?,
            start_s,
            end_s,
            seed,
        },
        RawAttackKind::Windows => AttackModel::Windows(
            raw.windows_s
                .as_ref()
                .ok_or_else(|| {
                    invalid(path, "attack.windows_s", "required for kind = \"windows\"")
                })?
                .iter()
                .map(|w| (w[0], w[1]))
                .collect(),
        ),
    };
    Ok(AttackSpec {
        model,
        links: raw.links.clone(),
        estimator: match raw.estimator {
            None | Some(RawEstimator::Predictive) => DenialEstimator::Predictive,
            Some(RawEstimator::Paper) => DenialEstimator::Paper,
            Some(RawEstimator::Hold) => DenialEstimator::Hold,
            Some(RawEstimator::Zero) => DenialEstimator::Zero,
        },
        detection_margin_s: raw
            .detection_margin_s
            .unwrap_or(defaults.detection_margin_s),
        recovery_bound_m: raw.recovery_bound_m.unwrap_or(defaults.recovery_bound_m),
        neighbour_timeout_s: raw
            .neighbour_timeout_s
            .unwrap_or(defaults.neighbour_timeout_s),
        silences: Vec::new(),
        departures: Vec::new(),
    })
}

fn build_network(
    raw: &RawNetwork,
    uavs: &[UavSpec],
    seed: u64,
    path: &Path,
) -> Result<NetworkSpec, IoError> {
    let mut links = raw.links.clone().unwrap_or_default();
    let ids: Vec<u32> = uavs.iter().map(|u| u.id).collect();
    match raw.topology {
        None => {}
        Some(RawTopology::Ring) => links.extend(Graph::ring_links(&ids, false)),
        Some(RawTopology::BidirectionalRing) => links.extend(Graph::ring_links(&ids, true)),
        Some(RawTopology::Random) => {
            let roots: Vec<u32> = uavs
                .iter()
                .filter(|u| u.leader_gain > 0.0)
                .map(|u| u.id)
                .collect();
            let degree = raw.mean_degree.unwrap_or(2.0);
            let generated = Graph::random_links(&ids, &roots, degree, seed)
                .map_err(|e| invalid(path, "network.topology", e.to_string()))?;
            links.extend(generated);
        }
    }
    if raw.mean_degree.is_some() && !matches!(raw.topology, Some(RawTopology::Random)) {
        return Err(invalid(
            path,
            "network.mean_degree",
            "only applies to topology = \"random\"",
        ));
    }
    links.sort_unstable();
    links.dedup();
    let burst = burst_model(
        raw.burst_enter_prob,
        raw.burst_exit_prob,
        raw.burst_loss,
        None,
        "network",
        path,
    )?;
    let spec = NetworkSpec {
        links,
        latency_s: raw.latency_ms.unwrap_or(0.0) / 1000.0,
        loss: raw.loss.unwrap_or(0.0),
        impairments: LinkModel {
            jitter_s: raw.jitter_ms.unwrap_or(0.0) / 1000.0,
            burst,
            duplicate: raw.duplicate.unwrap_or(0.0),
            reorder: raw.reorder.unwrap_or(0.0),
            reorder_delay_s: raw.reorder_delay_ms.unwrap_or(0.0) / 1000.0,
            ..Default::default()
        },
        overrides: Vec::new(),
    };
    with_link_overrides(spec, &raw.link, path)
}

fn burst_model(
    enter: Option<f64>,
    exit: Option<f64>,
    loss: Option<f64>,
    inherited: Option<GilbertElliott>,
    at: &str,
    path: &Path,
) -> Result<Option<GilbertElliott>, IoError> {
    match (enter, exit) {
        (None, None) => Ok(inherited.map(|ge| GilbertElliott {
            loss_bad: loss.unwrap_or(ge.loss_bad),
            ..ge
        })),
        (Some(enter), Some(exit)) => Ok(Some(GilbertElliott {
            p_good_to_bad: enter,
            p_bad_to_good: exit,
            loss_bad: loss.unwrap_or(1.0),
        })),
        _ => Err(invalid(
            path,
            &format!("{at}.burst_exit_prob"),
            "bursty loss needs both burst_enter_prob and burst_exit_prob",
        )),
    }
}

/// Resolves each `[[network.link]]` against the network-wide model.
fn with_link_overrides(
    mut spec: NetworkSpec,
    raw: &[RawLinkOverride],
    path: &Path,
) -> Result<NetworkSpec, IoError> {
    let base = LinkModel {
        latency_s: spec.latency_s,
        loss: spec.loss,
        ..spec.impairments
    };
    for (k, o) in raw.iter().enumerate() {
        let at = format!("network.link[{k}]");
        let ms = |v: Option<f64>, d: f64| v.map_or(d, |x| x / 1000.0);
        let model = LinkModel {
            latency_s: ms(o.latency_ms, base.latency_s),
            loss: o.loss.unwrap_or(base.loss),
            jitter_s: ms(o.jitter_ms, base.jitter_s),
            burst: burst_model(
                o.burst_enter_prob,
                o.burst_exit_prob,
                o.burst_loss,
                base.burst,
                &at,
                path,
            )?,
            duplicate: o.duplicate.unwrap_or(base.duplicate),
            reorder: o.reorder.unwrap_or(base.reorder),
            reorder_delay_s: ms(o.reorder_delay_ms, base.reorder_delay_s),
        };
        spec.overrides.push(([o.from, o.to], model));
    }
    Ok(spec)
}

fn build_vehicle(
    table: &toml::Table,
    path: &Path,
) -> Result<(Preset, skein_vehicle::VehicleParams), IoError> {
    let preset = match table.get("preset") {
        None => Preset::Iris,
        Some(toml::Value::String(name)) => Preset::from_name(name).ok_or_else(|| {
            let known: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            invalid(
                path,
                "vehicle.preset",
                format!("unknown preset `{name}`; known: {}", known.join(", ")),
            )
        })?,
        Some(other) => {
            return Err(invalid(
                path,
                "vehicle.preset",
                format!("must be a string, got {other}"),
            ))
        }
    };
    let mut params = preset.params();
    for (key, value) in table {
        let field = format!("vehicle.{key}");
        match key.as_str() {
            "preset" => {}
            "frame" => {
                params.frame = match value.as_str() {
                    Some("x") => FrameLayout::X,
                    Some("plus") => FrameLayout::Plus,
                    _ => {
                        return Err(invalid(
                            path,
                            &field,
                            format!("must be \"x\" or \"plus\", got {value}"),
                        ))
                    }
                }
            }
            name => {
                let slot = params.numeric_field_mut(name).ok_or_else(|| {
                    invalid(
                        path,
                        &field,
                        format!(
                            "unknown vehicle field; known: preset, frame, {}",
                            NUMERIC_FIELDS.join(", ")
                        ),
                    )
                })?;
                *slot = match value {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(i) => *i as f64,
                    other => {
                        return Err(invalid(
                            path,
                            &field,
                            format!("must be a number, got {other}"),
                        ))
                    }
                };
            }
        }
    }
    Ok((preset, params))
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
schema = 1
name = "single-waypoints"
duration_s = 30.0
seed = 7

[sim]
plant = "quadrotor"
plant_rate_hz = 1000
log_rate_hz = 50
settle_s = 15.0

[vehicle]
preset = "iris"

[leader]
kind = "waypoints"
points_m = [[0.0, 0.0, 5.0], [10.0, 0.0, 5.0], [10.0, 10.0, 8.0]]
speed_mps = 2.0

[[uav]]
id = 1
start_m = [0.0, 0.0, 0.0]
offset_m = [0.0, 0.0, 0.0]

[disturbance]
wind_mps = [2.0, 0.0, 0.0]
turbulence = "none"
position_noise_m = 0.01
mass_scale = 1.1
"#;

    fn err(text: &str) -> String {
        parse_scenario(text, Path::new("test.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn the_issue_example_parses() {
        let s = parse_scenario(EXAMPLE, Path::new("example.toml")).unwrap();
        assert_eq!(s.name, "single-waypoints");
        assert_eq!(s.seed, 7);
        assert_eq!(s.uavs.len(), 1);
        assert_eq!(s.disturbance.mass_scale, 1.1);
        assert_eq!(s.sim.settle_s, 15.0);
    }

    #[test]
    fn unknown_fields_are_rejected_with_their_name() {
        let e = err(&EXAMPLE.replace("seed = 7", "seed = 7\ncolour = \"red\""));
        assert!(e.contains("test.toml") && e.contains("colour"), "{e}");
        let e = err(&EXAMPLE.replace("mass_scale = 1.1", "mass_scale = 1.1\nwindy = true"));
        assert!(e.contains("windy"), "{e}");
        let e = err(&EXAMPLE.replace("preset = \"iris\"", "preset = \"iris\"\nmass = 2.0"));
        assert!(e.contains("vehicle.mass") && e.contains("mass_kg"), "{e}");
        let e = err(&EXAMPLE.replace("speed_mps = 2.0", "speed_mps = 2.0\nradius_m = 3.0"));
        assert!(e.contains("radius_m"), "{e}");
    }

    #[test]
    fn non_finite_values_are_rejected_with_their_path() {
        let e = err(&EXAMPLE.replace("[2.0, 0.0, 0.0]", "[nan, 0.0, 0.0]"));
        assert!(e.contains("disturbance.wind_mps[0]"), "{e}");
        let e = err(&EXAMPLE.replace("duration_s = 30.0", "duration_s = inf"));
        assert!(e.contains("duration_s"), "{e}");
    }

    #[test]
    fn contradictory_values_are_rejected() {
        let e = err(&EXAMPLE.replace("settle_s = 15.0", "settle_s = 45.0"));
        assert!(e.contains("sim.settle_s"), "{e}");
        let e = err(&EXAMPLE.replace(
            "plant_rate_hz = 1000",
            "plant_rate_hz = 1000\ncontrol_rate_hz = 300",
        ));
        assert!(e.contains("sim.control_rate_hz"), "{e}");
        let e = err(&EXAMPLE.replace(
            "preset = \"iris\"",
            "preset = \"iris\"\nrotor_speed_max_radps = 50.0",
        ));
        assert!(
            e.contains("vehicle.rotor_speed_min_radps") || e.contains("hover"),
            "{e}"
        );
        let e = err(&EXAMPLE.replace("mass_scale = 1.1", "mass_scale = 3.0"));
        assert!(e.contains("disturbance.mass_scale"), "{e}");
        let e = err(&EXAMPLE.replace("start_m = [0.0, 0.0, 0.0]", "start_m = [0.0, 0.0, -1.0]"));
        assert!(e.contains("uav[0].start_m"), "{e}");
        let e = err(&EXAMPLE.replace("schema = 1", "schema = 2"));
        assert!(e.contains("schema"), "{e}");
        let e = err(&EXAMPLE
            .replace("[10.0, 0.0, 5.0], ", "")
            .replace("[10.0, 10.0, 8.0]", "[0.0, 0.0, 5.0]"));
        assert!(e.contains("leader.points_m"), "{e}");
        let e = err(&EXAMPLE.replace("preset = \"iris\"", "preset = \"tello\""));
        assert!(e.contains("tello") && e.contains("m300"), "{e}");
        let e = err(&EXAMPLE.replace(
            "\n[[uav]]\nid = 1\nstart_m = [0.0, 0.0, 0.0]\noffset_m = [0.0, 0.0, 0.0]\n",
            "\n",
        ));
        assert!(e.contains("uav"), "{e}");
        let e = err(&EXAMPLE.replace("kind = \"waypoints\"", "kind = \"spiral\""));
        assert!(e.contains("spiral"), "{e}");
    }

    #[test]
    fn inner_rate_defaults_follow_the_control_rate() {
        assert_eq!(default_inner_rate_hz(1000, 100), 500);
        assert_eq!(default_inner_rate_hz(1000, 1000), 1000);
        assert_eq!(default_inner_rate_hz(1000, 250), 500);
        assert_eq!(default_inner_rate_hz(1200, 100), 600);
        assert_eq!(default_inner_rate_hz(100, 100), 100);
        let s = parse_scenario(
            &EXAMPLE.replace(
                "plant_rate_hz = 1000",
                "plant_rate_hz = 1000\ncontrol_rate_hz = 1000",
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        assert_eq!(s.sim.inner_rate_hz, 1000);
    }

    #[test]
    fn vehicle_overrides_apply() {
        let s = parse_scenario(
            &EXAMPLE.replace(
                "preset = \"iris\"",
                "preset = \"m300\"\nmass_kg = 7\nframe = \"plus\"",
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        assert_eq!(s.vehicle.mass_kg, 7.0);
        assert_eq!(s.vehicle.frame, FrameLayout::Plus);
        assert_eq!(s.vehicle_preset, Preset::M300);
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
            let _ = parse_scenario(&text, Path::new("fuzz.toml"));
        }

        #[test]
        fn mutated_example_never_panics(cut in 0usize..700, insert in "[\\[\\]=\"a-z0-9., \n-]{0,12}") {
            let mut text = EXAMPLE.to_string();
            let at = cut.min(text.len());
            let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            text.insert_str(at, &insert);
            let _ = parse_scenario(&text, Path::new("fuzz.toml"));
        }
    }
}
