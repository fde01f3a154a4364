//! The paper's analysis model (control notes, "outer-loop model"): each axis a double
//! integrator `ṗ = v, v̇ = a`, stepped with the exact zero-order-hold solution
//! `p⁺ = p + v dt + a dt²/2, v⁺ = v + a dt`. The inner loop is ideal: the commanded
//! thrust vector is realised at once; mass error, drag, wind and disturbances still
//! act, evaluated at the start of each step and held over it.

use nalgebra::{UnitQuaternion, Vector3};

/// State of a point-mass vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMassState {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    /// Attitude an ideal inner loop would hold for the current thrust vector.
    pub world_from_body: UnitQuaternion<f64>,
}

/// Parameters of the point-mass plant (the *true* vehicle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMassPlant {
    pub mass_kg: f64,
    pub drag_n_s_per_m: Vector3<f64>,
    pub gravity_mps2: f64,
}

impl PointMassPlant {
    /// Acceleration produced by a world-frame thrust force with the given air and
    /// disturbance inputs.
    pub fn acceleration(
        &self,
        state: &PointMassState,
        thrust_world_n: &Vector3<f64>,
        wind_world_mps: &Vector3<f64>,
        accel_disturbance_mps2: &Vector3<f64>,
    ) -> Vector3<f64> {
        let drag = self
            .drag_n_s_per_m
            .component_mul(&(state.velocity_mps - wind_world_mps));
        (thrust_world_n - drag) / self.mass_kg - Vector3::new(0.0, 0.0, self.gravity_mps2)
            + accel_disturbance_mps2
    }

    /// Exact ZOH step with `accel_mps2` held over `dt_s`; a flat ground at z = 0.
    pub fn step(
        &self,
        state: &PointMassState,
        accel_mps2: &Vector3<f64>,
        dt_s: f64,
    ) -> PointMassState {
        let mut next = *state;
        next.position_m += state.velocity_mps * dt_s + accel_mps2 * (0.5 * dt_s * dt_s);
        next.velocity_mps += accel_mps2 * dt_s;
        if next.position_m.z < 0.0 {
            next.position_m.z = 0.0;
            next.velocity_mps = Vector3::zeros();
        }
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_step_is_exact_for_constant_acceleration() {
        let plant = PointMassPlant {
            mass_kg: 1.0,
            drag_n_s_per_m: Vector3::zeros(),
            gravity_mps2: 9.81,
        };
        let mut s = PointMassState {
            position_m: Vector3::new(0.0, 0.0, 100.0),
            velocity_mps: Vector3::new(1.0, 2.0, 0.0),
            world_from_body: UnitQuaternion::identity(),
        };
        let a = Vector3::new(0.5, -1.0, 0.2);
        // Same final state whatever the step: the ZOH solution is exact.
        let mut coarse = s;
        for _ in 0..10 {
            coarse = plant.step(&coarse, &a, 0.1);
        }
        for _ in 0..1000 {
            s = plant.step(&s, &a, 0.001);
        }
        assert!((coarse.position_m - s.position_m).norm() < 1e-9);
        let expected = Vector3::new(0.0, 0.0, 100.0) + Vector3::new(1.0, 2.0, 0.0) + a * 0.5;
        assert!((s.position_m - expected).norm() < 1e-9);
    }
}
