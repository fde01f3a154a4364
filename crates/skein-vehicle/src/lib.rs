//! The vehicle layer of Skein: everything one UAV is, without any I/O.
//!
//! - [`params`]: vehicle constants with units and sources, and the presets.
//! - [`rotor`]: rotor geometry, the allocation of Eq 7 and the saturating mixer.
//! - [`plant`]: the Newton–Euler quadrotor of Eqs 5–8, integrated with RK4.
//! - [`batch`]: the same plant stepped for many vehicles at once (SIMD, bit-identical).
//! - [`point_mass`]: the paper's analysis model, a double integrator per axis (exact ZOH).
//! - [`actuation`]: the acceleration the inner loop realises from a command (its designed lag).
//! - [`inner`]: acceleration command → thrust and attitude, and the attitude controller.
//! - [`position`]: the conventional cascaded PID position controller (the baseline).
//! - [`estimator`]: a per-axis extended-state observer for position and velocity.
//! - [`atmosphere`]: mean wind, Dryden turbulence and random acceleration disturbances.
//! - [`envelope`]: the thrust and the tilt-limited horizontal force a vehicle can give.
//! - [`energy`]: rotor shaft power, drive losses, avionics and radio energy.

pub mod actuation;
pub mod atmosphere;
pub mod batch;
pub mod energy;
pub mod envelope;
pub mod estimator;
pub mod inner;
pub mod params;
pub mod plant;
pub mod point_mass;
pub mod position;
pub mod rotor;

pub use params::{FrameLayout, Preset, VehicleParams};

/// Errors in vehicle parameters or models.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VehicleError {
    #[error("vehicle parameter `{field}` = {value} is invalid: {reason}")]
    InvalidParameter {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("the rotor allocation matrix is singular for this geometry")]
    SingularAllocation,
    #[error("the vehicle cannot hover: maximum thrust {max_thrust_n:.2} N is below its weight {weight_n:.2} N")]
    CannotHover { max_thrust_n: f64, weight_n: f64 },
    #[error("turbulence model: {0}")]
    Turbulence(String),
}
