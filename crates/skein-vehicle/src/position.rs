//! The conventional position controller autopilots fly (PX4's multicopter position
//! control has this shape): a proportional position loop produces a velocity
//! setpoint around the reference velocity, a PI velocity loop with acceleration
//! feed-forward produces the commanded acceleration, with anti-windup and limits.
//! It makes one UAV track a reference and is Skein's "traditional" baseline.

use nalgebra::Vector3;

/// Gains and limits, identical on x and y, separate for z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionPidGains {
    pub pos_p_xy_per_s: f64,
    pub pos_p_z_per_s: f64,
    pub vel_p_xy_per_s: f64,
    pub vel_p_z_per_s: f64,
    pub vel_i_xy_per_s2: f64,
    pub vel_i_z_per_s2: f64,
    /// Largest velocity correction the position loop adds to the reference velocity.
    pub max_correction_xy_mps: f64,
    pub max_correction_z_mps: f64,
    /// Limit on the integral term's magnitude per axis.
    pub max_integral_mps2: f64,
}

impl PositionPidGains {
    /// The inner loop's bandwidth over the velocity loop's ω_v in the default gains
    /// (docs/robustness.md: with 1.25× inertia the M300 class limit-cycles at a
    /// ratio of 3.9 (ω_v = 2.0) and flies at 4.4 (ω_v = 1.75); 5 keeps a margin of
    /// about 1.3 in ω_v over that worst corner of the robustness envelope).
    pub const INNER_SEPARATION: f64 = 5.0;

    /// Gains scaled to the inner loop's bandwidth (attitude design and motor lag,
    /// [`crate::inner::inner_loop_bandwidth_radps`]) so the cascade keeps its
    /// separation: velocity loop at ω_v = min(2.5, ω_inner/5) rad/s, critically damped
    /// PI (K_v = 2 ω_v, K_i = ω_v²), position loop at ω_v/2; vertical gains as PX4's
    /// MPC_Z_* defaults (P 1.0, vel P 4.0, vel I 2.0) scaled the same way.
    pub fn for_inner_bandwidth(inner_bandwidth_radps: f64) -> Self {
        let wv = (inner_bandwidth_radps / Self::INNER_SEPARATION).min(2.5);
        let scale = wv / 2.5;
        Self {
            pos_p_xy_per_s: 0.5 * wv,
            pos_p_z_per_s: 1.0 * scale.max(0.6),
            vel_p_xy_per_s: 2.0 * wv,
            vel_p_z_per_s: 4.0 * scale.max(0.6),
            vel_i_xy_per_s2: wv * wv,
            vel_i_z_per_s2: 2.0 * scale.max(0.6),
            max_correction_xy_mps: 5.0,
            max_correction_z_mps: 2.5,
            max_integral_mps2: 4.0,
        }
    }
}

/// One sample of a reference trajectory (defined in skein-math, shared by every
/// layer).
pub use skein_math::reference::ReferenceSample;

/// Cascaded P / PI position controller with feed-forward and integral action.
#[derive(Debug, Clone)]
pub struct PositionPid {
    gains: PositionPidGains,
    integral: Vector3<f64>,
    max_accel_xy_mps2: f64,
    max_accel_z_mps2: f64,
}

impl PositionPid {
    pub fn new(gains: PositionPidGains, max_accel_xy_mps2: f64, max_accel_z_mps2: f64) -> Self {
        Self {
            gains,
            integral: Vector3::zeros(),
            max_accel_xy_mps2,
            max_accel_z_mps2,
        }
    }

    pub fn gains(&self) -> &PositionPidGains {
        &self.gains
    }

    /// Commanded world acceleration from the estimated state and the reference.
    pub fn update(
        &mut self,
        dt_s: f64,
        position_m: &Vector3<f64>,
        velocity_mps: &Vector3<f64>,
        reference: &ReferenceSample,
    ) -> Vector3<f64> {
        let g = &self.gains;
        let e_p = reference.position_m - position_m;
        let mut corr = Vector3::new(
            g.pos_p_xy_per_s * e_p.x,
            g.pos_p_xy_per_s * e_p.y,
            g.pos_p_z_per_s * e_p.z,
        );
        let h = corr.xy().norm();
        if h > g.max_correction_xy_mps {
            let s = g.max_correction_xy_mps / h;
            corr.x *= s;
            corr.y *= s;
        }
        corr.z = corr
            .z
            .clamp(-g.max_correction_z_mps, g.max_correction_z_mps);
        let e_v = reference.velocity_mps + corr - velocity_mps;
        let kp = Vector3::new(g.vel_p_xy_per_s, g.vel_p_xy_per_s, g.vel_p_z_per_s);
        let ki = Vector3::new(g.vel_i_xy_per_s2, g.vel_i_xy_per_s2, g.vel_i_z_per_s2);
        let unsat = reference.accel_mps2 + kp.component_mul(&e_v) + self.integral;
        let sat = self.saturate(unsat);
        // Conditional integration: do not wind up an axis that is saturated in the
        // direction the integral would push it.
        for i in 0..3 {
            let pushing_out = (unsat[i] - sat[i]).abs() > 1e-12 && e_v[i] * unsat[i] > 0.0;
            if !pushing_out {
                self.integral[i] = (self.integral[i] + ki[i] * e_v[i] * dt_s)
                    .clamp(-g.max_integral_mps2, g.max_integral_mps2);
            }
        }
        sat
    }

    fn saturate(&self, a: Vector3<f64>) -> Vector3<f64> {
        saturate_accel(a, self.max_accel_xy_mps2, self.max_accel_z_mps2)
    }
}

/// Saturates an acceleration command to a horizontal magnitude (direction kept) and
/// a symmetric vertical bound.
pub fn saturate_accel(mut a: Vector3<f64>, max_xy_mps2: f64, max_z_mps2: f64) -> Vector3<f64> {
    let h = a.xy().norm();
    if h > max_xy_mps2 {
        let s = max_xy_mps2 / h;
        a.x *= s;
        a.y *= s;
    }
    a.z = a.z.clamp(-max_z_mps2, max_z_mps2);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_a_constant_disturbance_on_an_ideal_double_integrator() {
        let gains = PositionPidGains::for_inner_bandwidth(17.5);
        let mut pid = PositionPid::new(gains, 7.0, 8.0);
        let dt = 0.01;
        let (mut p, mut v) = (Vector3::new(1.0, -2.0, 0.5), Vector3::zeros());
        let d = Vector3::new(0.4, -0.3, -1.0);
        let r = ReferenceSample::default();
        for _ in 0..4000 {
            let a = pid.update(dt, &p, &v, &r) + d;
            p += v * dt + a * (0.5 * dt * dt);
            v += a * dt;
        }
        assert!(p.norm() < 1e-4, "{p}");
    }
}
