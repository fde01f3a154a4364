//! The vocabulary type every layer shares for "where to be now": one sample of a
//! reference trajectory (the leader's plan, a UAV's slot, a hold point).

use nalgebra::Vector3;

/// One sample of a reference trajectory (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceSample {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
    pub yaw_rad: f64,
}
