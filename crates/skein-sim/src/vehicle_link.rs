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
    /// Hold the position and heading it had when it entered this mode.
    Hold,
    /// Follow the latest offboard setpoint; without one for
    /// [`OFFBOARD_TIMEOUT_S`] it falls back to `Hold` (as PX4 does).
    Offboard,
    /// Descend at up to 1 m/s where it is and stay on the ground.
    Land,
}

impl VehicleMode {
    pub fn name(self) -> &'static str {
        match self {
            VehicleMode::Auto => "auto",
            VehicleMode::Hold => "hold",
            VehicleMode::Offboard => "offboard",
            VehicleMode::Land => "land",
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
/// adds), and the bound on the integrated velocity error [m].
pub const SETPOINT_VELOCITY_INTEGRAL_PER_S2: f64 = 1.0;
pub const VELOCITY_INTEGRAL_MAX_M: f64 = 3.0;

/// An offboard setpoint: any of acceleration (feed-forward), velocity, heading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardSetpoint {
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
