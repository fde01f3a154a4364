//! What a vehicle link (MAVLink, a ground station, an offboard computer) sees of a
//! simulated UAV and what it may tell it: flight modes, offboard setpoints, and the
//! telemetry an autopilot would report. Also the other direction: the state a real
//! vehicle reports, for a controller flying it. World frame as everywhere in Skein:
//! x east, y north, z up.

use nalgebra::{UnitQuaternion, Vector3};

/// Who decides a simulated UAV's acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleMode {
    /// The scenario's own controller (PID, formation, leader–follower).
    Auto,
    /// Hold the position and heading it had when it entered this mode, or fly
    /// to a reposition target and hold there (PX4's AUTO.LOITER and
    /// DO_REPOSITION).
    Hold,
    /// Follow the latest offboard setpoint; without one for
    /// [`OFFBOARD_TIMEOUT_S`] it falls back to `Hold` (as PX4 does).
    Offboard,
    /// Descend where it is, in two stages as PX4 does (see [`AutopilotParams`]),
    /// and stay on the ground.
    Land,
    /// Climb straight up to the take-off altitude above home, then hold (PX4's
    /// AUTO.TAKEOFF).
    Takeoff,
    /// Fly the uploaded mission ([`MissionItem`]), then hold at its end (PX4's
    /// AUTO.MISSION).
    Mission,
    /// Climb to the return altitude, fly home, land (PX4's AUTO.RTL).
    ReturnToLaunch,
}

impl VehicleMode {
    pub fn name(self) -> &'static str {
        match self {
            VehicleMode::Auto => "auto",
            VehicleMode::Hold => "hold",
            VehicleMode::Offboard => "offboard",
            VehicleMode::Land => "land",
            VehicleMode::Takeoff => "takeoff",
            VehicleMode::Mission => "mission",
            VehicleMode::ReturnToLaunch => "rtl",
        }
    }
}

/// Offboard setpoints older than this are stale: the vehicle holds (PX4's
/// `COM_OF_LOSS_T` default is 1 s; 0.5 s is ArduPilot's guided-mode timeout order).
pub const OFFBOARD_TIMEOUT_S: f64 = 0.5;

/// Gain from velocity error to acceleration when a setpoint carries a velocity
/// [1/s] (the autopilot's velocity loop, kept simple).
pub const SETPOINT_VELOCITY_GAIN_PER_S: f64 = 2.0;

/// Integral gain of that velocity loop [1/s²] (it carries the weight a model error
/// adds), and the bound on the integrated velocity error \[m\].
pub const SETPOINT_VELOCITY_INTEGRAL_PER_S2: f64 = 1.0;
pub const VELOCITY_INTEGRAL_MAX_M: f64 = 3.0;

/// Gain from position error to velocity target [1/s] in the position-controlled
/// modes (hold excepted): take-off, mission, return, land, offboard position
/// setpoints. PX4's `MPC_XY_P` is 0.95 and `MPC_Z_P` 1.0.
pub const POSITION_GAIN_PER_S: f64 = 1.0;

/// The autopilot settings a simulated vehicle honours, each the counterpart of a
/// PX4 parameter (named in its doc) with PX4's default unless said otherwise.
/// Distances are heights above the flat ground (z = 0) or metres in Skein's world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotParams {
    /// `COM_OF_LOSS_T`: offboard setpoints older than this are lost and the
    /// vehicle holds. Skein's default is [`OFFBOARD_TIMEOUT_S`] (PX4's is 1 s).
    pub offboard_loss_timeout_s: f64,
    /// `MPC_XY_VEL_MAX`: the fastest horizontal speed in any mode.
    pub max_horizontal_speed_mps: f64,
    /// `MPC_XY_CRUISE`: the horizontal speed of missions and returns.
    pub cruise_speed_mps: f64,
    /// `MPC_Z_VEL_MAX_UP`: the fastest climb.
    pub max_climb_mps: f64,
    /// `MPC_Z_VEL_MAX_DN`: the fastest descent.
    pub max_descent_mps: f64,
    /// `MPC_LAND_SPEED`: the touch-down speed, below `land_slow_below_m`.
    pub land_speed_mps: f64,
    /// `MPC_LAND_ALT1`: above this a landing descends at `max_descent_mps`.
    pub land_fast_above_m: f64,
    /// `MPC_LAND_ALT2`: below this it descends at `land_speed_mps`; between the two
    /// the speed goes linearly from one to the other.
    pub land_slow_below_m: f64,
    /// `MPC_TKO_SPEED`: the climb speed of a take-off.
    pub takeoff_speed_mps: f64,
    /// `MIS_TAKEOFF_ALT`: the take-off altitude above home.
    pub takeoff_altitude_m: f64,
    /// `RTL_RETURN_ALT`: a return climbs to at least this height above home first.
    pub return_altitude_m: f64,
    /// `NAV_ACC_RAD`: a mission waypoint is reached this close (horizontally).
    pub acceptance_radius_m: f64,
    /// `COM_DISARM_LAND`: disarm this long after landing (0 or less: never).
    pub disarm_after_land_s: f64,
    /// `COM_DISARM_PRFLT`: disarm when armed this long on the ground without
    /// taking off (0 or less: never).
    pub disarm_preflight_s: f64,
}

impl Default for AutopilotParams {
    fn default() -> Self {
        Self {
            offboard_loss_timeout_s: OFFBOARD_TIMEOUT_S,
            max_horizontal_speed_mps: 12.0,
            cruise_speed_mps: 5.0,
            max_climb_mps: 3.0,
            max_descent_mps: 1.5,
            land_speed_mps: 0.7,
            land_fast_above_m: 10.0,
            land_slow_below_m: 5.0,
            takeoff_speed_mps: 1.5,
            takeoff_altitude_m: 2.5,
            return_altitude_m: 60.0,
            acceptance_radius_m: 10.0,
            disarm_after_land_s: 2.0,
            disarm_preflight_s: 10.0,
        }
    }
}

impl AutopilotParams {
    /// The descent speed of a landing at `height_m` above the ground (m/s,
    /// positive): PX4's two stages.
    pub fn landing_descent_mps(&self, height_m: f64) -> f64 {
        let (fast, slow) = (self.max_descent_mps, self.land_speed_mps);
        let (hi, lo) = (self.land_fast_above_m, self.land_slow_below_m);
        if height_m >= hi {
            fast
        } else if height_m <= lo || hi <= lo {
            slow
        } else {
            slow + (fast - slow) * (height_m - lo) / (hi - lo)
        }
    }

    /// Every speed, height and time finite and the speeds positive; the name of the
    /// first that is not.
    pub fn check(&self) -> Result<(), &'static str> {
        let positive = [
            (self.offboard_loss_timeout_s, "offboard_loss_timeout_s"),
            (self.max_horizontal_speed_mps, "max_horizontal_speed_mps"),
            (self.cruise_speed_mps, "cruise_speed_mps"),
            (self.max_climb_mps, "max_climb_mps"),
            (self.max_descent_mps, "max_descent_mps"),
            (self.land_speed_mps, "land_speed_mps"),
            (self.takeoff_speed_mps, "takeoff_speed_mps"),
            (self.takeoff_altitude_m, "takeoff_altitude_m"),
            (self.acceptance_radius_m, "acceptance_radius_m"),
        ];
        let finite = [
            (self.land_fast_above_m, "land_fast_above_m"),
            (self.land_slow_below_m, "land_slow_below_m"),
            (self.return_altitude_m, "return_altitude_m"),
            (self.disarm_after_land_s, "disarm_after_land_s"),
            (self.disarm_preflight_s, "disarm_preflight_s"),
        ];
        for (v, name) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(name);
            }
        }
        for (v, name) in finite {
            if !v.is_finite() {
                return Err(name);
            }
        }
        Ok(())
    }
}

/// One step of an uploaded mission, in Skein's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionItem {
    /// Fly there at the cruise speed, hold `hold_s`, go on. `acceptance_radius_m`
    /// None: the vehicle's [`AutopilotParams::acceptance_radius_m`].
    Waypoint {
        position_m: Vector3<f64>,
        acceptance_radius_m: Option<f64>,
        hold_s: f64,
        yaw_rad: Option<f64>,
    },
    /// Climb straight up to this height above the ground.
    Takeoff { altitude_m: f64 },
    /// Land here, or at this horizontal position (x, y) first.
    Land { at_m: Option<[f64; 2]> },
    /// Return home and land.
    ReturnToLaunch,
    /// From here on fly at this horizontal speed (m/s).
    ChangeSpeed { speed_mps: f64 },
    /// A camera or gimbal command. No payload is simulated: passed at once
    /// (as PX4 passes one on to a camera or gimbal that is not there).
    Payload,
}

/// Where a vehicle is in its mission.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MissionProgress {
    /// The item being flown (the mission's length once finished).
    pub current: usize,
    pub count: usize,
}

/// An offboard setpoint: any of position, acceleration (feed-forward), velocity,
/// heading. With a position the velocity is a feed-forward on top of the
/// position loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardSetpoint {
    pub position_m: Option<Vector3<f64>>,
    pub accel_mps2: Option<Vector3<f64>>,
    pub velocity_mps: Option<Vector3<f64>>,
    pub yaw_rad: Option<f64>,
}

/// What an autopilot would report about a simulated UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleTelemetry {
    pub uav: u32,
    pub t_s: f64,
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub world_from_body: UnitQuaternion<f64>,
    /// Body rates p, q, r (zero on the point-mass plant).
    pub body_rates_radps: Vector3<f64>,
    pub mode: VehicleMode,
    /// Battery state of charge from the energy model, 0–1.
    pub battery_remaining: f64,
    pub energy_j: f64,
    /// Off the ground (or its rotors above idle).
    pub airborne: bool,
}

/// A change of flight mode, with why.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeChange {
    pub t_s: f64,
    pub uav: u32,
    pub from: VehicleMode,
    pub to: VehicleMode,
    pub reason: String,
}

/// The state a real vehicle reports, for a controller flying it
/// ([`crate::Simulation::set_external_state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalState {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub world_from_body: UnitQuaternion<f64>,
}

/// A controller's latest output for a real vehicle: the acceleration it wants
/// (gravity not included) and the heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleCommand {
    pub t_s: f64,
    pub accel_mps2: Vector3<f64>,
    pub yaw_rad: f64,
    /// The controller's own velocity estimate.
    pub velocity_estimate_mps: Vector3<f64>,
}
