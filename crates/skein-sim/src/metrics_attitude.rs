//! The metrics' attitude tests: the yaw band and the roll and pitch error,
//! computed without the Euler angles where they are not needed.

use super::ATTITUDE_BAND_RAD;

/// Whether the yaw of `world_from_body` is within [`ATTITUDE_BAND_RAD`] of
/// `yaw_ref_rad` (wrapped to ±π): the same answer as
/// `wrap(EulerZyx::yaw_of(r) − yaw_ref).abs() <= ATTITUDE_BAND_RAD`, which it
/// computes only near the band's edge. Elsewhere the heading (r₀₀, r₁₀) against
/// the reference's (cos ψ, sin ψ) decides, with a margin of 1e-6 of the band
/// (3.5e-8 rad, far beyond the rounding of either form): `h cos Δ` and `h sin Δ`
/// by two products each, no `atan2`.
pub fn yaw_in_band(world_from_body: &nalgebra::Matrix3<f64>, yaw_ref_rad: f64) -> bool {
    yaw_in_band_of(world_from_body, &YawTrig::of(yaw_ref_rad))
}

/// A yaw reference with its sine and cosine: [`UavMetrics`](super::UavMetrics)
/// keeps the last one, so a reference that holds (a hover, a straight leg) costs
/// no `sin_cos` a sample.
#[derive(Debug, Clone, Copy)]
pub(super) struct YawTrig {
    pub(super) yaw_rad: f64,
    sin: f64,
    cos: f64,
}

impl YawTrig {
    /// None yet: the first reference is computed.
    pub(super) const UNSEEN: YawTrig = YawTrig {
        yaw_rad: f64::NAN,
        sin: f64::NAN,
        cos: f64::NAN,
    };

    pub(super) fn of(yaw_rad: f64) -> Self {
        let (sin, cos) = yaw_rad.sin_cos();
        Self { yaw_rad, sin, cos }
    }
}

/// [`yaw_in_band`] with the reference's sine and cosine given.
pub(super) fn yaw_in_band_of(world_from_body: &nalgebra::Matrix3<f64>, yaw_ref: &YawTrig) -> bool {
    let r = world_from_body;
    let yaw_ref_rad = yaw_ref.yaw_rad;
    let (x, y) = (r[(0, 0)], r[(1, 0)]);
    let (sin, cos) = (yaw_ref.sin, yaw_ref.cos);
    let h_cos = x * cos + y * sin;
    let h_sin = y * cos - x * sin;
    let h2 = x * x + y * y;
    let edge2 = SIN_BAND * SIN_BAND * h2;
    let s2 = h_sin * h_sin;
    if h_cos > 0.0 && s2 < edge2 * (1.0 - 2e-6) {
        return true;
    }
    if (h_cos < 0.0 && h2 > 1e-12) || s2 > edge2 * (1.0 + 2e-6) {
        return false;
    }
    let yaw = skein_math::rotation::EulerZyx::yaw_of(r);
    skein_math::rotation::wrap_angle_rad(yaw - yaw_ref_rad).abs() <= ATTITUDE_BAND_RAD
}

/// The larger of the roll and the pitch errors (ZYX Euler angles) of the
/// attitude `world_from_body` against `setpoint`, each wrapped to ±π: the
/// metrics' attitude error. The roll error is one `atan2` of the cross and dot
/// products of the two (r₂₂, r₂₁) directions (the same angle as the
/// difference of the two rolls, wrapped, without a second `atan2` and the
/// wrap's remainder); the pitch error the difference of the two pitches,
/// which lies within ±π already. Where a roll is undefined (pitch ±90°, r₂₁ =
/// r₂₂ = 0) its error is 0.
pub fn roll_pitch_error_rad(
    world_from_body: &nalgebra::Matrix3<f64>,
    setpoint: &nalgebra::Matrix3<f64>,
) -> f64 {
    let (r, c) = (world_from_body, setpoint);
    let (ry, rx) = (r[(2, 1)], r[(2, 2)]);
    let (cy, cx) = (c[(2, 1)], c[(2, 2)]);
    let roll = (ry * cx - rx * cy).atan2(rx * cx + ry * cy);
    let pitch =
        skein_math::rotation::EulerZyx::pitch_of(r) - skein_math::rotation::EulerZyx::pitch_of(c);
    roll.abs().max(pitch.abs())
}

/// sin of [`ATTITUDE_BAND_RAD`].
pub(super) const SIN_BAND: f64 = 0.034_899_496_702_500_97;
