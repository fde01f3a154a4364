//! The scenario file's keys as errors name them (`section.key`, docs/scenario.md).
//! The file format is a public contract: validation and the file parser name a
//! field through these constants, so that an error and the documented key cannot
//! drift apart, and a test checks each against docs/scenario.md.

// [attack]
pub const ATTACK_DETECTION_MARGIN_S: &str = "attack.detection_margin_s";
pub const ATTACK_DETECTION_MISSES: &str = "attack.detection_misses";
pub const ATTACK_LINKS: &str = "attack.links";
pub const ATTACK_NEIGHBOUR_TIMEOUT_S: &str = "attack.neighbour_timeout_s";
pub const ATTACK_RECOVERY_BOUND_M: &str = "attack.recovery_bound_m";
pub const ATTACK_WINDOWS_S: &str = "attack.windows_s";

// [avoidance]
pub const AVOIDANCE_GOAL_TOLERANCE_M: &str = "avoidance.goal_tolerance_m";
pub const AVOIDANCE_METHOD: &str = "avoidance.method";
pub const AVOIDANCE_PLANNER: &str = "avoidance.planner";
pub const AVOIDANCE_REFORM_ERROR_M: &str = "avoidance.reform_error_m";

// [controller]
pub const CONTROLLER_CLIP_RATIO: &str = "controller.clip_ratio";
pub const CONTROLLER_ETA1: &str = "controller.eta1";
pub const CONTROLLER_KIND: &str = "controller.kind";
pub const CONTROLLER_PARAMS: &str = "controller.params";
pub const CONTROLLER_MAX_CORRECTION_XY_MPS: &str = "controller.max_correction_xy_mps";
pub const CONTROLLER_MAX_CORRECTION_Z_MPS: &str = "controller.max_correction_z_mps";
pub const CONTROLLER_MAX_INTEGRAL_MPS2: &str = "controller.max_integral_mps2";
pub const CONTROLLER_MAX_INTERVAL_S: &str = "controller.max_interval_s";
pub const CONTROLLER_HOLD_LEAD: &str = "controller.hold_lead";
pub const CONTROLLER_MIN_DWELL_S: &str = "controller.min_dwell_s";
pub const CONTROLLER_OBSERVER_BANDWIDTH_RADPS: &str = "controller.observer_bandwidth_radps";
pub const CONTROLLER_OBSERVER_INPUT: &str = "controller.observer_input";
pub const CONTROLLER_OBSERVER_OMEGA_RAD_S: &str = "controller.observer_omega_rad_s";
pub const CONTROLLER_PERIODIC_RATE_HZ: &str = "controller.periodic_rate_hz";
pub const CONTROLLER_POS_P_XY_PER_S: &str = "controller.pos_p_xy_per_s";
pub const CONTROLLER_POS_P_Z_PER_S: &str = "controller.pos_p_z_per_s";
pub const CONTROLLER_Q_WEIGHT: &str = "controller.q_weight";
pub const CONTROLLER_TRIGGER_FLOOR: &str = "controller.trigger_floor";
pub const CONTROLLER_VEL_I_XY_PER_S2: &str = "controller.vel_i_xy_per_s2";
pub const CONTROLLER_VEL_I_Z_PER_S2: &str = "controller.vel_i_z_per_s2";
pub const CONTROLLER_XI1: &str = "controller.xi1";
pub const CONTROLLER_VEL_P_XY_PER_S: &str = "controller.vel_p_xy_per_s";
pub const CONTROLLER_VEL_P_Z_PER_S: &str = "controller.vel_p_z_per_s";

// [disturbance]
pub const DISTURBANCE_ACCEL_NOISE_CORRELATION_S: &str = "disturbance.accel_noise_correlation_s";
pub const DISTURBANCE_ACCEL_NOISE_MPS2: &str = "disturbance.accel_noise_mps2";
pub const DISTURBANCE_INERTIA_SCALE: &str = "disturbance.inertia_scale";
pub const DISTURBANCE_MASS_SCALE: &str = "disturbance.mass_scale";
pub const DISTURBANCE_POSITION_LATENCY_MS: &str = "disturbance.position_latency_ms";
pub const DISTURBANCE_POSITION_NOISE_M: &str = "disturbance.position_noise_m";
pub const DISTURBANCE_TURBULENCE: &str = "disturbance.turbulence";
pub const DISTURBANCE_TURBULENCE_AIRSPEED_MPS: &str = "disturbance.turbulence_airspeed_mps";
pub const DISTURBANCE_TURBULENCE_ALTITUDE_M: &str = "disturbance.turbulence_altitude_m";
pub const DISTURBANCE_WIND_MPS: &str = "disturbance.wind_mps";

// [field]
pub const FIELD_CLEAR_RADIUS_M: &str = "field.clear_radius_m";
pub const FIELD_COUNT: &str = "field.count";
pub const FIELD_MIN_GAP_M: &str = "field.min_gap_m";

// [leader]
pub const LEADER_KIND: &str = "leader.kind";
pub const LEADER_RADIUS_M: &str = "leader.radius_m";
pub const LEADER_RAMP_S: &str = "leader.ramp_s";
pub const LEADER_SPEED_MPS: &str = "leader.speed_mps";

// [network]
pub const NETWORK_LATENCY_MS: &str = "network.latency_ms";
pub const NETWORK_LINKS: &str = "network.links";
pub const NETWORK_LOSS: &str = "network.loss";
pub const NETWORK_MEAN_DEGREE: &str = "network.mean_degree";
pub const NETWORK_TOPOLOGY: &str = "network.topology";

// [sim]
pub const SIM_ALLOW_BEYOND_ENVELOPE: &str = "sim.allow_beyond_envelope";
pub const SIM_CONTROL_RATE_HZ: &str = "sim.control_rate_hz";
pub const SIM_DIVERGENCE_ERROR_M: &str = "sim.divergence_error_m";
pub const SIM_GRAVITY_MPS2: &str = "sim.gravity_mps2";
pub const SIM_INNER_RATE_HZ: &str = "sim.inner_rate_hz";
pub const SIM_LOG_RATE_HZ: &str = "sim.log_rate_hz";
pub const SIM_PLANT_RATE_HZ: &str = "sim.plant_rate_hz";
pub const SIM_SETTLE_S: &str = "sim.settle_s";

// [uav]
pub const UAV_LEADER_GAIN: &str = "uav.leader_gain";

// [vehicle]
pub const VEHICLE_PRESET: &str = "vehicle.preset";

/// Every key above.
pub const ALL: [&str; 63] = [
    ATTACK_DETECTION_MARGIN_S,
    ATTACK_DETECTION_MISSES,
    ATTACK_LINKS,
    ATTACK_NEIGHBOUR_TIMEOUT_S,
    ATTACK_RECOVERY_BOUND_M,
    ATTACK_WINDOWS_S,
    AVOIDANCE_GOAL_TOLERANCE_M,
    AVOIDANCE_METHOD,
    AVOIDANCE_PLANNER,
    AVOIDANCE_REFORM_ERROR_M,
    CONTROLLER_CLIP_RATIO,
    CONTROLLER_ETA1,
    CONTROLLER_HOLD_LEAD,
    CONTROLLER_MAX_CORRECTION_XY_MPS,
    CONTROLLER_MAX_CORRECTION_Z_MPS,
    CONTROLLER_MAX_INTEGRAL_MPS2,
    CONTROLLER_MAX_INTERVAL_S,
    CONTROLLER_MIN_DWELL_S,
    CONTROLLER_OBSERVER_BANDWIDTH_RADPS,
    CONTROLLER_OBSERVER_INPUT,
    CONTROLLER_OBSERVER_OMEGA_RAD_S,
    CONTROLLER_PERIODIC_RATE_HZ,
    CONTROLLER_POS_P_XY_PER_S,
    CONTROLLER_POS_P_Z_PER_S,
    CONTROLLER_Q_WEIGHT,
    CONTROLLER_TRIGGER_FLOOR,
    CONTROLLER_VEL_I_XY_PER_S2,
    CONTROLLER_VEL_I_Z_PER_S2,
    CONTROLLER_XI1,
    CONTROLLER_VEL_P_XY_PER_S,
    CONTROLLER_VEL_P_Z_PER_S,
    DISTURBANCE_ACCEL_NOISE_CORRELATION_S,
    DISTURBANCE_ACCEL_NOISE_MPS2,
    DISTURBANCE_INERTIA_SCALE,
    DISTURBANCE_MASS_SCALE,
    DISTURBANCE_POSITION_LATENCY_MS,
    DISTURBANCE_POSITION_NOISE_M,
    DISTURBANCE_TURBULENCE,
    DISTURBANCE_TURBULENCE_AIRSPEED_MPS,
    DISTURBANCE_TURBULENCE_ALTITUDE_M,
    DISTURBANCE_WIND_MPS,
    FIELD_CLEAR_RADIUS_M,
    FIELD_COUNT,
    FIELD_MIN_GAP_M,
    LEADER_KIND,
    LEADER_RADIUS_M,
    LEADER_RAMP_S,
    LEADER_SPEED_MPS,
    NETWORK_LATENCY_MS,
    NETWORK_LINKS,
    NETWORK_LOSS,
    NETWORK_MEAN_DEGREE,
    NETWORK_TOPOLOGY,
    SIM_ALLOW_BEYOND_ENVELOPE,
    SIM_CONTROL_RATE_HZ,
    SIM_DIVERGENCE_ERROR_M,
    SIM_GRAVITY_MPS2,
    SIM_INNER_RATE_HZ,
    SIM_LOG_RATE_HZ,
    SIM_PLANT_RATE_HZ,
    SIM_SETTLE_S,
    UAV_LEADER_GAIN,
    VEHICLE_PRESET,
];
