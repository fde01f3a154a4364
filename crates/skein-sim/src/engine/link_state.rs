//! The autopilot's state of one UAV a vehicle link flies (mode, setpoints, home,
//! mission, parameters): data the UAV holds, apart from what acts on the UAV
//! (`super::link`, `super::autopilot`), so that a UAV can hold it without the
//! modules that act on UAVs.

use crate::vehicle_link::{AutopilotParams, MissionItem, OffboardSetpoint, VehicleMode};
use nalgebra::Vector3;
use skein_vehicle::position::PositionPid;

/// Where a return to launch is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum ReturnPhase {
    /// Up to the return height where it is.
    Climb,
    /// Home at the return height.
    Home,
    /// Down at home.
    Land,
}

/// The autopilot's side of one UAV.
#[derive(Debug, Clone)]
pub(super) struct LinkState {
    pub(super) mode: VehicleMode,
    /// The newest offboard setpoint and when it came.
    pub(super) offboard: Option<(f64, OffboardSetpoint)>,
    pub(super) hold_at_m: Vector3<f64>,
    pub(super) hold_yaw_rad: f64,
    pub(super) hold_pid: PositionPid,
    /// Integral of the offboard velocity error (the autopilot's velocity PI).
    pub(super) velocity_integral_mps: Vector3<f64>,
    /// The inner loop's mass estimate the integral was last squared with (see
    /// `autopilot::hand_over_to_the_mass_estimate`); None until the first command.
    pub(super) integral_mass_kg: Option<f64>,
    pub(super) params: AutopilotParams,
    /// Where a return goes (PX4 sets it at arming); the start position at first.
    pub(super) home_m: Vector3<f64>,
    pub(super) mission: Vec<MissionItem>,
    pub(super) mission_current: usize,
    pub(super) mission_reached: Vec<usize>,
    /// The mission's speed since its last change-speed item.
    pub(super) mission_speed_mps: Option<f64>,
    /// When the current waypoint came within its acceptance radius.
    pub(super) arrived_at_s: Option<f64>,
    /// Where the current mission item (or the return) started.
    pub(super) leg_from_m: Vector3<f64>,
    /// A take-off's end point; a return's height (its z).
    pub(super) target_m: Vector3<f64>,
    pub(super) return_phase: ReturnPhase,
    /// The height of the next take-off (None: the take-off altitude parameter).
    pub(super) takeoff_height_m: Option<f64>,
    /// Where `Hold` is flying to before it holds (a reposition), and how fast
    /// (horizontally, m/s). Any mode change drops it.
    pub(super) reposition: Option<(Vector3<f64>, f64)>,
}

impl LinkState {
    /// The newest offboard setpoint, if not older than the offboard-loss timeout.
    pub(super) fn fresh_offboard(&self, t_s: f64) -> Option<OffboardSetpoint> {
        self.offboard
            .filter(|(at, _)| t_s - at <= self.params.offboard_loss_timeout_s)
            .map(|(_, sp)| sp)
    }

    pub(super) fn new(hold_pid: PositionPid, at_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            mode: VehicleMode::Auto,
            offboard: None,
            hold_at_m: at_m,
            hold_yaw_rad: yaw_rad,
            hold_pid,
            velocity_integral_mps: Vector3::zeros(),
            integral_mass_kg: None,
            params: AutopilotParams::default(),
            home_m: at_m,
            mission: Vec::new(),
            mission_current: 0,
            mission_reached: Vec::new(),
            mission_speed_mps: None,
            arrived_at_s: None,
            leg_from_m: at_m,
            target_m: at_m,
            return_phase: ReturnPhase::Climb,
            takeoff_height_m: None,
            reposition: None,
        }
    }
}
