//! Rotations between the ground frame E (z up) and the body frame B (z up through
//! the rotor plane), following the paper's §2.1.2.
//!
//! The paper's Eqs 1–3 are *frame* (passive) rotations, from the rotated frame's point
//! of view. Eq 4 is `R = R(z,ψ)⁻¹ R(y,θ)⁻¹ R(x,φ)⁻¹`, the matrix that maps a vector
//! expressed in B into E: we call it `world_from_body`, so that
//! `v_world = world_from_body * v_body` reads left to right.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// ZYX (yaw–pitch–roll) Euler angles of the body frame relative to the ground frame.
///
/// Roll φ about body x, pitch θ about body y, yaw ψ about ground z, applied
/// yaw first (paper §2.1.2 (c)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EulerZyx {
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

impl EulerZyx {
    pub const fn new(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Self {
        Self {
            roll_rad,
            pitch_rad,
            yaw_rad,
        }
    }

    /// Euler angles of a rotation matrix `world_from_body` (inverse of Eq 4).
    ///
    /// Pitch is returned in [−π/2, π/2], roll and yaw in [−π, π].
    pub fn from_world_from_body(r: &Matrix3<f64>) -> Self {
        Self::new(Self::roll_of(r), Self::pitch_of(r), Self::yaw_of(r))
    }

    /// The roll of [`Self::from_world_from_body`] alone (one `atan2`), for a
    /// caller that needs one angle of many rotations.
    pub fn roll_of(r: &Matrix3<f64>) -> f64 {
        r[(2, 1)].atan2(r[(2, 2)])
    }

    /// The pitch of [`Self::from_world_from_body`] alone (one `asin`).
    pub fn pitch_of(r: &Matrix3<f64>) -> f64 {
        (-r[(2, 0)]).clamp(-1.0, 1.0).asin()
    }

    /// The yaw of [`Self::from_world_from_body`] alone (one `atan2`).
    pub fn yaw_of(r: &Matrix3<f64>) -> f64 {
        r[(1, 0)].atan2(r[(0, 0)])
    }

    /// Euler angles of a unit quaternion `world_from_body`.
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::from_world_from_body(q.to_rotation_matrix().matrix())
    }

    pub fn is_finite(&self) -> bool {
        self.roll_rad.is_finite() && self.pitch_rad.is_finite() && self.yaw_rad.is_finite()
    }
}

/// Eq 1: frame rotation about z by ψ.
pub fn frame_rotation_z(psi_rad: f64) -> Matrix3<f64> {
    let (s, c) = psi_rad.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Eq 2: frame rotation about y by θ.
pub fn frame_rotation_y(theta_rad: f64) -> Matrix3<f64> {
    let (s, c) = theta_rad.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Eq 3: frame rotation about x by φ.
pub fn frame_rotation_x(phi_rad: f64) -> Matrix3<f64> {
    let (s, c) = phi_rad.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Eq 4, written out element by element as printed in the paper.
pub fn world_from_body(e: &EulerZyx) -> Matrix3<f64> {
    let (sf, cf) = e.roll_rad.sin_cos();
    let (st, ct) = e.pitch_rad.sin_cos();
    let (sp, cp) = e.yaw_rad.sin_cos();
    Matrix3::new(
        ct * cp,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        ct * sp,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// `world_from_body` as a unit quaternion (same rotation as Eq 4).
pub fn quaternion_world_from_body(e: &EulerZyx) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(world_from_body(e)))
}

/// Euler-angle rates from body angular rates (ZYX kinematics).
///
/// Singular at |θ| = π/2, which is why the plant integrates a quaternion and the
/// attitude limits of assumption (7) are checked on the result.
pub fn euler_rates_from_body_rates(e: &EulerZyx, body_rates_radps: &Vector3<f64>) -> Vector3<f64> {
    let (sf, cf) = e.roll_rad.sin_cos();
    let (st, ct) = e.pitch_rad.sin_cos();
    let (p, q, r) = (body_rates_radps.x, body_rates_radps.y, body_rates_radps.z);
    Vector3::new(
        p + (q * sf + r * cf) * st / ct,
        q * cf - r * sf,
        (q * sf + r * cf) / ct,
    )
}

/// Wraps an angle to [−π, π).
pub fn wrap_angle_rad(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if w >= std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// The `vee` map of a skew-symmetric matrix: `vee(hat(v)) = v`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI};

    fn close(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
        (a - b).abs().max() < tol
    }

    #[test]
    fn eq4_matches_a_hand_computed_case() {
        // roll 30°, pitch 0, yaw 90°: body x points to world y; body y is tilted
        // by the roll towards world z.
        let r = world_from_body(&EulerZyx::new(FRAC_PI_6, 0.0, FRAC_PI_2));
        let s = 0.5;
        let c = 3f64.sqrt() / 2.0;
        let expected = Matrix3::new(0.0, -c, s, 1.0, 0.0, 0.0, 0.0, s, c);
        assert!(close(&r, &expected, 1e-12), "{r}");
    }

    #[test]
    fn eq4_is_the_product_of_eqs_1_to_3() {
        let e = EulerZyx::new(0.3, -0.2, 1.1);
        let product = frame_rotation_z(e.yaw_rad).transpose()
            * frame_rotation_y(e.pitch_rad).transpose()
            * frame_rotation_x(e.roll_rad).transpose();
        assert!(close(&world_from_body(&e), &product, 1e-14));
    }

    #[test]
    fn wrap_angle_covers_edges() {
        assert!((wrap_angle_rad(PI) + PI).abs() < 1e-12);
        assert!((wrap_angle_rad(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle_rad(-0.1) + 0.1).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn rotation_is_orthonormal_with_unit_determinant(
            roll in -PI..PI, pitch in -FRAC_PI_2..FRAC_PI_2, yaw in -PI..PI
        ) {
            let r = world_from_body(&EulerZyx::new(roll, pitch, yaw));
            prop_assert!(close(&(r.transpose() * r), &Matrix3::identity(), 1e-12));
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn eq4_agrees_with_nalgebra(
            roll in -PI..PI, pitch in -FRAC_PI_2..FRAC_PI_2, yaw in -PI..PI
        ) {
            // Independent reference: nalgebra applies roll, then pitch, then yaw.
            let reference = Rotation3::from_euler_angles(roll, pitch, yaw);
            let r = world_from_body(&EulerZyx::new(roll, pitch, yaw));
            prop_assert!(close(&r, reference.matrix(), 1e-12));
        }

        #[test]
        fn euler_angles_round_trip(
            roll in -3.0..3.0f64, pitch in -1.5..1.5f64, yaw in -3.0..3.0f64
        ) {
            let e = EulerZyx::new(roll, pitch, yaw);
            let back = EulerZyx::from_world_from_body(&world_from_body(&e));
            prop_assert!((back.roll_rad - roll).abs() < 1e-9);
            prop_assert!((back.pitch_rad - pitch).abs() < 1e-9);
            prop_assert!((back.yaw_rad - yaw).abs() < 1e-9);
            let q = quaternion_world_from_body(&e);
            let back_q = EulerZyx::from_quaternion(&q);
            prop_assert!((back_q.yaw_rad - yaw).abs() < 1e-9);
        }

        #[test]
        fn euler_rates_match_finite_differences(
            roll in -1.0..1.0f64, pitch in -1.0..1.0f64, yaw in -3.0..3.0f64,
            p in -2.0..2.0f64, q in -2.0..2.0f64, r in -2.0..2.0f64
        ) {
            let e = EulerZyx::new(roll, pitch, yaw);
            let w = Vector3::new(p, q, r);
            let dt = 1e-6;
            let q0 = quaternion_world_from_body(&e);
            let q1 = q0 * UnitQuaternion::from_scaled_axis(w * dt);
            let e1 = EulerZyx::from_quaternion(&q1);
            let numeric = Vector3::new(
                wrap_angle_rad(e1.roll_rad - roll),
                e1.pitch_rad - pitch,
                wrap_angle_rad(e1.yaw_rad - yaw),
            ) / dt;
            let analytic = euler_rates_from_body_rates(&e, &w);
            prop_assert!((numeric - analytic).norm() < 1e-4 * (1.0 + analytic.norm()));
        }
    }
}
