//! The scenario file as TOML gives it: one `Raw*` type per section, with the
//! file's key names (a public format; docs/scenario.md), before any checking.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    #[serde(rename = "schema")]
    pub(super) _schema: u32,
    pub(super) name: String,
    pub(super) duration_s: f64,
    #[serde(default)]
    pub(super) seed: u64,
    #[serde(default)]
    pub(super) sim: RawSim,
    #[serde(default)]
    pub(super) vehicle: toml::Table,
    pub(super) leader: toml::Table,
    #[serde(default, rename = "uav")]
    pub(super) uavs: Vec<RawUav>,
    #[serde(default)]
    pub(super) disturbance: RawDisturbance,
    #[serde(default)]
    pub(super) controller: RawController,
    #[serde(default)]
    pub(super) network: RawNetwork,
    #[serde(default)]
    pub(super) attack: RawAttack,
    #[serde(default, rename = "outage")]
    pub(super) outages: Vec<RawOutage>,
    pub(super) avoidance: Option<RawAvoidance>,
    #[serde(default, rename = "obstacle")]
    pub(super) obstacles: Vec<RawObstacle>,
    pub(super) field: Option<RawField>,
}

/// `[avoidance]`: every field but `method` has a default (docs/avoidance.md).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAvoidance {
    pub(super) method: String,
    pub(super) influence_range_m: Option<f64>,
    pub(super) safety_distance_m: Option<f64>,
    pub(super) repulsion_gain: Option<f64>,
    pub(super) inter_uav_gain: Option<f64>,
    pub(super) braking_accel_mps2: Option<f64>,
    pub(super) braking_gain_per_s: Option<f64>,
    pub(super) min_clearance_m: Option<f64>,
    pub(super) cbf_rate_per_s: Option<f64>,
    pub(super) sensing_range_m: Option<f64>,
    pub(super) escape: Option<bool>,
    pub(super) stall_time_s: Option<f64>,
    pub(super) stall_speed_mps: Option<f64>,
    pub(super) stall_distance_m: Option<f64>,
    pub(super) escape_accel_mps2: Option<f64>,
    pub(super) escape_timeout_s: Option<f64>,
    pub(super) escape_progress_m: Option<f64>,
    pub(super) max_speed_near_mps: Option<f64>,
    pub(super) planner: Option<String>,
    pub(super) reform_error_m: Option<f64>,
    pub(super) goal_tolerance_m: Option<f64>,
}

/// `[[obstacle]]`: a column (`center_m = [x, y]`, `radius_m`, optional `height_m`),
/// a sphere (`center_m = [x, y, z]`, `radius_m`) or a box (`min_m`, `max_m`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObstacle {
    pub(super) kind: RawObstacleKind,
    pub(super) center_m: Option<Vec<f64>>,
    pub(super) radius_m: Option<f64>,
    pub(super) height_m: Option<f64>,
    pub(super) min_m: Option<[f64; 3]>,
    pub(super) max_m: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawObstacleKind {
    Column,
    Sphere,
    Box,
}

/// `[field]`: a seeded random forest of columns.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawField {
    pub(super) count: usize,
    pub(super) region_min_m: [f64; 2],
    pub(super) region_max_m: [f64; 2],
    /// `[min, max]`.
    pub(super) radius_m: [f64; 2],
    pub(super) height_m: Option<f64>,
    pub(super) min_gap_m: f64,
    pub(super) clear_radius_m: Option<f64>,
}

/// A scripted radio outage: the UAV neither sends nor hears anything.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOutage {
    pub(super) uav: u32,
    /// `silent` (radio dead, default) or `leave` (lands, radio off, rejoins at end_s).
    #[serde(default)]
    pub(super) kind: RawOutageKind,
    pub(super) start_s: f64,
    pub(super) end_s: f64,
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawOutageKind {
    #[default]
    Silent,
    Leave,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAttack {
    pub(super) kind: Option<RawAttackKind>,
    pub(super) period_s: Option<f64>,
    pub(super) duty: Option<f64>,
    pub(super) start_s: Option<f64>,
    pub(super) end_s: Option<f64>,
    pub(super) windows_s: Option<Vec<[f64; 2]>>,
    /// Random attacks: minimum spacing τ_D between starts and the ratio T
    /// (attacked fraction at most 1/T), De Persis–Tesi.
    pub(super) tau_d_s: Option<f64>,
    pub(super) t_ratio: Option<f64>,
    pub(super) links: Option<Vec<[u32; 2]>>,
    pub(super) estimator: Option<RawEstimator>,
    pub(super) detection_margin_s: Option<f64>,
    pub(super) detection_misses: Option<u32>,
    pub(super) recovery_bound_m: Option<f64>,
    pub(super) neighbour_timeout_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawAttackKind {
    None,
    Periodic,
    Random,
    Windows,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawEstimator {
    Paper,
    Predictive,
    Hold,
    Zero,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNetwork {
    /// `[from, to]` pairs.
    pub(super) links: Option<Vec<[u32; 2]>>,
    /// Generated links instead of (or in addition to) `links`.
    pub(super) topology: Option<RawTopology>,
    /// Mean number of neighbours per UAV for `topology = "random"`.
    pub(super) mean_degree: Option<f64>,
    pub(super) latency_ms: Option<f64>,
    pub(super) loss: Option<f64>,
    pub(super) jitter_ms: Option<f64>,
    /// Gilbert–Elliott bursty loss: per-message probabilities of entering and
    /// leaving the bad state, and the loss probability in it (default 1).
    pub(super) burst_enter_prob: Option<f64>,
    pub(super) burst_exit_prob: Option<f64>,
    pub(super) burst_loss: Option<f64>,
    pub(super) duplicate: Option<f64>,
    pub(super) reorder: Option<f64>,
    pub(super) reorder_delay_ms: Option<f64>,
    /// Links with values of their own: `[[network.link]] from = 1, to = 2, loss = 0.3`.
    #[serde(default)]
    pub(super) link: Vec<RawLinkOverride>,
}

/// One link's own impairments; unset fields keep the network-wide value.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLinkOverride {
    pub(super) from: u32,
    pub(super) to: u32,
    pub(super) latency_ms: Option<f64>,
    pub(super) loss: Option<f64>,
    pub(super) jitter_ms: Option<f64>,
    pub(super) burst_enter_prob: Option<f64>,
    pub(super) burst_exit_prob: Option<f64>,
    pub(super) burst_loss: Option<f64>,
    pub(super) duplicate: Option<f64>,
    pub(super) reorder: Option<f64>,
    pub(super) reorder_delay_ms: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawTopology {
    Ring,
    BidirectionalRing,
    Random,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    pub(super) plant: Option<RawPlant>,
    pub(super) plant_rate_hz: Option<u32>,
    pub(super) control_rate_hz: Option<u32>,
    pub(super) inner_rate_hz: Option<u32>,
    pub(super) log_rate_hz: Option<u32>,
    pub(super) settle_s: Option<f64>,
    pub(super) gravity_mps2: Option<f64>,
    pub(super) log_uavs: Option<Vec<u32>>,
    pub(super) divergence_error_m: Option<f64>,
    pub(super) allow_beyond_envelope: Option<bool>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawPlant {
    Quadrotor,
    DoubleIntegrator,
}

/// The leader table, dispatched on `kind` by hand so that errors name the field
/// (serde's internally tagged enums lose the key of a mistyped value).
#[derive(Debug, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub(super) enum RawLeader {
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
pub(super) struct RawUav {
    pub(super) id: u32,
    pub(super) start_m: [f64; 3],
    #[serde(default)]
    pub(super) offset_m: [f64; 3],
    #[serde(default)]
    pub(super) start_yaw_deg: f64,
    #[serde(default)]
    pub(super) leader_gain: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDisturbance {
    pub(super) wind_mps: Option<[f64; 3]>,
    pub(super) turbulence: Option<RawTurbulence>,
    pub(super) turbulence_airspeed_mps: Option<f64>,
    pub(super) turbulence_altitude_m: Option<f64>,
    pub(super) accel_noise_mps2: Option<f64>,
    pub(super) accel_noise_correlation_s: Option<f64>,
    pub(super) position_noise_m: Option<f64>,
    pub(super) position_latency_ms: Option<f64>,
    pub(super) mass_scale: Option<f64>,
    pub(super) inertia_scale: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(super) enum RawTurbulence {
    None,
    Light,
    Moderate,
    Severe,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawController {
    /// A registered law's name (`pid` when absent).
    pub(super) kind: Option<String>,
    /// The law's own parameters, read by its registration.
    pub(super) params: Option<toml::Table>,
    pub(super) observer_bandwidth_radps: Option<f64>,
    pub(super) pos_p_xy_per_s: Option<f64>,
    pub(super) pos_p_z_per_s: Option<f64>,
    pub(super) vel_p_xy_per_s: Option<f64>,
    pub(super) vel_p_z_per_s: Option<f64>,
    pub(super) vel_i_xy_per_s2: Option<f64>,
    pub(super) vel_i_z_per_s2: Option<f64>,
    pub(super) max_correction_xy_mps: Option<f64>,
    pub(super) max_correction_z_mps: Option<f64>,
    pub(super) max_integral_mps2: Option<f64>,
    // Formation controller.
    pub(super) trigger: Option<RawTrigger>,
    pub(super) self_trigger_rule: Option<RawSelfRule>,
    pub(super) periodic_rate_hz: Option<f64>,
    pub(super) event_use_h2: Option<bool>,
    pub(super) eta1: Option<f64>,
    pub(super) xi1: Option<f64>,
    pub(super) xi2: Option<f64>,
    pub(super) clip_ratio: Option<f64>,
    pub(super) q_weight: Option<f64>,
    pub(super) observer_omega_rad_s: Option<f64>,
    pub(super) observer_damping: Option<f64>,
    pub(super) leader_feedforward: Option<bool>,
    pub(super) disturbance_compensation: Option<bool>,
    pub(super) allow_low_gain: Option<bool>,
    pub(super) allow_fast_design: Option<bool>,
    pub(super) observer_input: Option<RawObserverInput>,
    pub(super) trigger_floor: Option<f64>,
    pub(super) min_dwell_s: Option<f64>,
    pub(super) max_interval_s: Option<f64>,
    pub(super) hold_lead: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawObserverInput {
    Realised,
    Commanded,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawTrigger {
    Continuous,
    Periodic,
    Event,
    #[serde(rename = "self")]
    SelfTriggered,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawSelfRule {
    Paper,
    Predictive,
    Model,
}
