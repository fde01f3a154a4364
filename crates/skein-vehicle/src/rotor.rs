//! Rotor geometry, the control allocation of Eq 7 and the saturating mixer.
//!
//! Eq 7 maps squared rotor speeds `w_i = ω_i²` to the collective thrust and the three
//! body torques: `[T, τx, τy, τz]ᵀ = A w`. For the `Plus` layout this is exactly
//! the paper's Eq 7 (multiplied by m, I1, I2, I3) with rotor indices settled; the
//! `X` layout follows from the same rotor positions rotated. See `docs/model.md`.

use crate::params::{Airmode, FrameLayout, VehicleParams};
use crate::VehicleError;
use nalgebra::{Matrix4, Vector4};

/// Spin direction seen from above (body +z up).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spin {
    Clockwise,
    CounterClockwise,
}

impl Spin {
    /// Sign of the rotor's angular velocity along body +z.
    pub fn sign(self) -> f64 {
        match self {
            Spin::Clockwise => -1.0,
            Spin::CounterClockwise => 1.0,
        }
    }
}

/// One rotor: where it is in the body frame and which way it turns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    pub x_m: f64,
    pub y_m: f64,
    pub spin: Spin,
}

/// The four rotors of a layout, numbered 1..4 as in `FrameLayout`'s documentation.
pub fn rotor_layout(params: &VehicleParams) -> [Rotor; 4] {
    let l = params.arm_length_m;
    // Assumption (8): odd rotors clockwise, even rotors counter-clockwise.
    let spin = |i: usize| {
        if i.is_multiple_of(2) {
            Spin::Clockwise
        } else {
            Spin::CounterClockwise
        }
    };
    let xy: [(f64, f64); 4] = match params.frame {
        FrameLayout::Plus => [(l, 0.0), (0.0, -l), (-l, 0.0), (0.0, l)],
        FrameLayout::X => {
            let (s, c) = params.arm_angle_deg.to_radians().sin_cos();
            [
                (l * c, -l * s),
                (-l * c, -l * s),
                (-l * c, l * s),
                (l * c, l * s),
            ]
        }
    };
    std::array::from_fn(|i| Rotor {
        x_m: xy[i].0,
        y_m: xy[i].1,
        spin: spin(i),
    })
}

/// Collective thrust and body torques.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    pub thrust_n: f64,
    pub torque_body_nm: [f64; 3],
}

impl Wrench {
    fn to_vector(self) -> Vector4<f64> {
        Vector4::new(
            self.thrust_n,
            self.torque_body_nm[0],
            self.torque_body_nm[1],
            self.torque_body_nm[2],
        )
    }
}

/// Eq 7 as a matrix, `[T, τx, τy, τz] = A [ω1², …, ω4²]`, with its inverse.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation {
    pub rotors: [Rotor; 4],
    pub matrix: Matrix4<f64>,
    pub inverse: Matrix4<f64>,
}

impl Allocation {
    pub fn new(params: &VehicleParams) -> Result<Self, VehicleError> {
        let rotors = rotor_layout(params);
        let b = params.thrust_coeff_n_per_radps2;
        let c = params.torque_coeff_nm_per_radps2;
        let mut m = Matrix4::zeros();
        for (i, r) in rotors.iter().enumerate() {
            m[(0, i)] = b;
            m[(1, i)] = r.y_m * b;
            m[(2, i)] = -r.x_m * b;
            // Reaction torque opposes the rotor's spin.
            m[(3, i)] = -r.spin.sign() * c;
        }
        let inverse = m.try_inverse().ok_or(VehicleError::SingularAllocation)?;
        Ok(Self {
            rotors,
            matrix: m,
            inverse,
        })
    }

    /// Wrench produced by the given rotor speeds (steady state, Eq 7).
    pub fn wrench(&self, rotor_speeds_radps: &[f64; 4]) -> Wrench {
        let w = Vector4::from_fn(|i, _| rotor_speeds_radps[i] * rotor_speeds_radps[i]);
        let v = self.matrix * w;
        Wrench {
            thrust_n: v[0],
            torque_body_nm: [v[1], v[2], v[3]],
        }
    }
}

/// What the mixer did with a requested wrench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    pub rotor_speed_cmd_radps: [f64; 4],
    /// Fraction of the requested roll/pitch torque delivered (1 = all).
    pub roll_pitch_scale: f64,
    /// Fraction of the requested yaw torque delivered (1 = all).
    pub yaw_scale: f64,
    /// True when the collective thrust had to be moved to fit the rotor limits.
    pub thrust_clipped: bool,
}

/// Inverts Eq 7 within the rotor speed limits. Priority: roll and pitch torque first,
/// then collective thrust, and yaw gives way first; with [`Airmode::Off`] (PX4's
/// default) the collective is never raised for roll and pitch: at the bottom of the
/// range their torque gives way instead.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    allocation: Allocation,
    w_min: f64,
    w_max: f64,
    airmode: Airmode,
}

impl Mixer {
    pub fn new(params: &VehicleParams) -> Result<Self, VehicleError> {
        Ok(Self {
            allocation: Allocation::new(params)?,
            w_min: params.rotor_speed_min_radps.powi(2),
            w_max: params.rotor_speed_max_radps.powi(2),
            airmode: params.airmode,
        })
    }

    /// The range of the squared rotor speeds, (min, max), (rad/s)².
    pub fn speed_squared_range(&self) -> (f64, f64) {
        (self.w_min, self.w_max)
    }

    pub fn allocation(&self) -> &Allocation {
        &self.allocation
    }

    /// The largest roll and pitch torque (N·m) the rotors can give about each axis
    /// alone, either way, without leaving their speed range around the collective
    /// `thrust_n` (zero where the collective alone is out of range).
    pub fn roll_pitch_authority_nm(&self, thrust_n: f64) -> [f64; 2] {
        [
            self.torque_authority_nm(thrust_n, [1.0, 0.0]),
            self.torque_authority_nm(thrust_n, [0.0, 1.0]),
        ]
    }

    /// The largest `s` for which the roll and pitch torque `s · direction_nm` (N·m
    /// per unit `s`), either way, keeps every rotor in its speed range around the
    /// collective `thrust_n` (zero where the collective alone is out of range).
    pub fn torque_authority_nm(&self, thrust_n: f64, direction_nm: [f64; 2]) -> f64 {
        let inv = &self.allocation.inverse;
        let mut most = f64::INFINITY;
        for i in 0..4 {
            let t = inv[(i, 0)] * thrust_n;
            let c = (inv[(i, 1)] * direction_nm[0] + inv[(i, 2)] * direction_nm[1]).abs();
            if c > 0.0 {
                most = most.min((self.w_max - t).min(t - self.w_min) / c);
            }
        }
        most.max(0.0)
    }

    /// (Always inlined: into the AVX2 compilation of the attitude loop's
    /// `InnerLoop::rotor_commands` too.)
    #[inline(always)]
    pub fn mix(&self, requested: &Wrench) -> MixerOutput {
        let inv = &self.allocation.inverse;
        let req = requested.to_vector();
        let thrust_part: Vector4<f64> = inv.column(0) * req[0];
        let mut rp_part: Vector4<f64> = inv.column(1) * req[1] + inv.column(2) * req[2];
        let yaw_part: Vector4<f64> = inv.column(3) * req[3];
        let per_newton: Vector4<f64> = inv.column(0).into_owned();
        let span = self.w_max - self.w_min;

        // 0. A feasible request is delivered exactly.
        let exact = thrust_part + rp_part + yaw_part;
        if exact.iter().all(|&w| w >= self.w_min && w <= self.w_max) {
            return MixerOutput {
                rotor_speed_cmd_radps: std::array::from_fn(|i| exact[i].sqrt()),
                roll_pitch_scale: 1.0,
                yaw_scale: 1.0,
                thrust_clipped: false,
            };
        }

        // 1. Roll/pitch: scale down only if their spread alone exceeds the range.
        let rp_spread = rp_part.max() - rp_part.min();
        let mut roll_pitch_scale = 1.0;
        if rp_spread > span {
            roll_pitch_scale = span / rp_spread;
            rp_part *= roll_pitch_scale;
        }

        // 2. Thrust: move the collective to the nearest value that fits every rotor.
        let base = thrust_part + rp_part;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..4 {
            // w_min <= base_i + k per_newton_i <= w_max, per_newton_i > 0.
            lo = lo.max((self.w_min - base[i]) / per_newton[i]);
            hi = hi.min((self.w_max - base[i]) / per_newton[i]);
        }
        let mut shift = if lo <= hi {
            0.0f64.clamp(lo, hi)
        } else {
            0.5 * (lo + hi)
        };
        if self.airmode == Airmode::Off && shift > 0.0 {
            // Never raise the collective: the roll/pitch torque gives way, to the
            // largest fraction that keeps every rotor in range on the requested
            // collective (none where that collective alone is out of range).
            shift = 0.0;
            let mut keep: f64 = 1.0;
            for i in 0..4 {
                let (t, r) = (thrust_part[i], rp_part[i]);
                if r < 0.0 && t + r < self.w_min {
                    keep = keep.min(((t - self.w_min) / -r).max(0.0));
                } else if r > 0.0 && t + r > self.w_max {
                    keep = keep.min(((self.w_max - t) / r).max(0.0));
                }
            }
            rp_part *= keep;
            roll_pitch_scale *= keep;
        }
        let thrust_clipped = shift != 0.0;
        let base = thrust_part + rp_part + per_newton * shift;

        // 3. Yaw: the largest fraction of the request that keeps every rotor in range.
        let mut yaw_scale: f64 = 1.0;
        for i in 0..4 {
            let y = yaw_part[i];
            if y > 0.0 && base[i] + y > self.w_max {
                yaw_scale = yaw_scale.min(((self.w_max - base[i]) / y).max(0.0));
            } else if y < 0.0 && base[i] + y < self.w_min {
                yaw_scale = yaw_scale.min(((self.w_min - base[i]) / y).max(0.0));
            }
        }
        let w = base + yaw_part * yaw_scale;
        let rotor_speed_cmd_radps =
            std::array::from_fn(|i| w[i].clamp(self.w_min, self.w_max).sqrt());
        MixerOutput {
            rotor_speed_cmd_radps,
            roll_pitch_scale,
            yaw_scale,
            thrust_clipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;
    use proptest::prelude::*;

    fn plus_params() -> VehicleParams {
        let mut p = Preset::Iris.params();
        p.frame = FrameLayout::Plus;
        p
    }

    #[test]
    fn plus_layout_reproduces_eq7_with_settled_indices() {
        let p = plus_params();
        let alloc = Allocation::new(&p).unwrap();
        let w = [600.0, 650.0, 700.0, 750.0];
        let wr = alloc.wrench(&w);
        let (b, c, l) = (
            p.thrust_coeff_n_per_radps2,
            p.torque_coeff_nm_per_radps2,
            p.arm_length_m,
        );
        let sq = |x: f64| x * x;
        // Eq 7 × (m, I1, I2, I3): u2 = l b (ω4² − ω2²), u3 = l b (ω3² − ω1²),
        // u4 = C (ω1² − ω2² + ω3² − ω4²).
        let thrust = b * (sq(w[0]) + sq(w[1]) + sq(w[2]) + sq(w[3]));
        let roll = l * b * (sq(w[3]) - sq(w[1]));
        let pitch = l * b * (sq(w[2]) - sq(w[0]));
        let yaw = c * (sq(w[0]) - sq(w[1]) + sq(w[2]) - sq(w[3]));
        assert!((wr.thrust_n - thrust).abs() < 1e-9);
        assert!((wr.torque_body_nm[0] - roll).abs() < 1e-9);
        assert!((wr.torque_body_nm[1] - pitch).abs() < 1e-9);
        assert!((wr.torque_body_nm[2] - yaw).abs() < 1e-9);
    }

    #[test]
    fn x_layout_diagonals_share_a_spin_direction() {
        let rotors = rotor_layout(&Preset::M300.params());
        assert_eq!(rotors[0].spin, rotors[2].spin);
        assert_eq!(rotors[1].spin, rotors[3].spin);
        assert_ne!(rotors[0].spin, rotors[1].spin);
        // Rotor 1 front-right, numbering clockwise seen from above.
        assert!(rotors[0].x_m > 0.0 && rotors[0].y_m < 0.0);
        assert!(rotors[1].x_m < 0.0 && rotors[1].y_m < 0.0);
        assert!(rotors[2].x_m < 0.0 && rotors[2].y_m > 0.0);
    }

    #[test]
    fn yaw_gives_way_first() {
        let p = Preset::Iris.params();
        let mixer = Mixer::new(&p).unwrap();
        let hover = p.mass_kg * 9.80665;
        let out = mixer.mix(&Wrench {
            thrust_n: hover,
            torque_body_nm: [0.3, -0.2, 5.0],
        });
        assert!(out.yaw_scale < 1.0);
        assert_eq!(out.roll_pitch_scale, 1.0);
        let got = mixer.allocation().wrench(&out.rotor_speed_cmd_radps);
        assert!((got.thrust_n - hover).abs() < 1e-6 * hover);
        assert!((got.torque_body_nm[0] - 0.3).abs() < 1e-6);
        assert!((got.torque_body_nm[1] + 0.2).abs() < 1e-6);
        assert!(got.torque_body_nm[2] > 0.0);
    }

    proptest! {
        #[test]
        fn feasible_wrenches_are_reproduced_exactly(
            w1 in 150.0..1050.0f64, w2 in 150.0..1050.0f64,
            w3 in 150.0..1050.0f64, w4 in 150.0..1050.0f64
        ) {
            let p = Preset::Iris.params();
            let mixer = Mixer::new(&p).unwrap();
            let speeds = [w1, w2, w3, w4];
            let wrench = mixer.allocation().wrench(&speeds);
            let out = mixer.mix(&wrench);
            for (got, want) in out.rotor_speed_cmd_radps.iter().zip(speeds) {
                prop_assert!((got - want).abs() < 1e-6);
            }
            prop_assert_eq!(out.yaw_scale, 1.0);
        }

        #[test]
        fn mixer_output_is_always_within_limits(
            t in -10.0..80.0f64, tx in -20.0..20.0f64, ty in -20.0..20.0f64, tz in -5.0..5.0f64,
            airmode in proptest::bool::ANY,
        ) {
            let mut p = Preset::Iris.params();
            p.airmode = if airmode { Airmode::RollPitch } else { Airmode::Off };
            let mixer = Mixer::new(&p).unwrap();
            let out = mixer.mix(&Wrench { thrust_n: t, torque_body_nm: [tx, ty, tz] });
            for s in out.rotor_speed_cmd_radps {
                prop_assert!(s >= p.rotor_speed_min_radps - 1e-9 && s <= p.rotor_speed_max_radps + 1e-9);
            }
        }

        /// PX4's default: the collective delivered is never more than the one
        /// asked for, or than idle gives where that is less (MC_AIRMODE = 0), and
        /// whatever roll/pitch torque is delivered keeps the requested direction.
        #[test]
        fn without_airmode_the_collective_is_never_raised(
            t in 0.0..60.0f64, tx in -20.0..20.0f64, ty in -20.0..20.0f64,
        ) {
            let mut p = Preset::Iris.params();
            p.airmode = Airmode::Off;
            let mixer = Mixer::new(&p).unwrap();
            let out = mixer.mix(&Wrench { thrust_n: t, torque_body_nm: [tx, ty, 0.0] });
            let got = mixer.allocation().wrench(&out.rotor_speed_cmd_radps);
            let idle = 4.0 * p.thrust_coeff_n_per_radps2 * p.rotor_speed_min_radps.powi(2);
            prop_assert!(got.thrust_n <= t.max(idle) * (1.0 + 1e-9) + 1e-9, "{} > {}", got.thrust_n, t);
            let (gx, gy) = (got.torque_body_nm[0], got.torque_body_nm[1]);
            if t >= idle * 1.01 {
                // Roll and pitch scaled together: the delivered torque is along the request.
                prop_assert!((gx * ty - gy * tx).abs() <= 1e-6 * (1.0 + tx.abs() + ty.abs()), "{gx} {gy} vs {tx} {ty}");
                prop_assert!(gx * tx + gy * ty >= -1e-9);
            }
        }
    }

    /// Low collective, a large roll torque: with airmode the mixer raises the
    /// collective and keeps the whole torque (the vehicle climbs); without it
    /// (PX4's default) the collective stays and the torque gives way.
    #[test]
    fn at_the_bottom_airmode_raises_the_collective_and_px4_s_default_gives_torque_way() {
        let mut p = Preset::Iris.params();
        let hover = p.mass_kg * 9.81;
        let wrench = Wrench {
            thrust_n: 0.2 * hover,
            torque_body_nm: [1.2, 0.0, 0.0],
        };
        p.airmode = Airmode::RollPitch;
        let mixer = Mixer::new(&p).unwrap();
        let out = mixer.mix(&wrench);
        let got = mixer.allocation().wrench(&out.rotor_speed_cmd_radps);
        assert!(
            out.thrust_clipped && got.thrust_n > 0.25 * hover,
            "{}",
            got.thrust_n
        );
        assert!((got.torque_body_nm[0] - 1.2).abs() < 1e-6);
        p.airmode = Airmode::Off;
        let mixer = Mixer::new(&p).unwrap();
        let out = mixer.mix(&wrench);
        let got = mixer.allocation().wrench(&out.rotor_speed_cmd_radps);
        assert!(!out.thrust_clipped && (got.thrust_n - 0.2 * hover).abs() < 1e-6 * hover);
        assert!(out.roll_pitch_scale < 1.0 && got.torque_body_nm[0] > 0.0);
        assert!((got.torque_body_nm[0] - 1.2 * out.roll_pitch_scale).abs() < 1e-6);
    }
}
