//! The attitude loop's rotor commands for a block of vehicles at once
//! ([`InnerLoop::rotor_commands_lanes`]), one array per component across the
//! block's [`LANES`], so that each arithmetic step is one vector instruction
//! over the block, as in the plant's kernel.
//!
//! **The same bits as [`InnerLoop::rotor_commands`] on each lane.** Every
//! lane does the IEEE operations of the single loop in the same order:
//! nalgebra's quaternion product and rotation of a vector, its cross product,
//! its matrix-vector product (a column at a time, left to right) and its dot
//! product, written out (Rust contracts no multiply and add on its own). The
//! common case is computed across the block: no rate shaping (both roll and
//! pitch errors within the shaping's free band) and a wrench the mixer
//! delivers exactly (every rotor in range). A lane outside it takes the single
//! loop's own code. Test `rotor_commands_lanes_are_rotor_commands_bit_for_bit`.

use super::{AttitudeSetpoint, InnerLoop, MIN_COLLECTIVE_FRACTION};
use crate::batch::LANES;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// One component across the vehicles of a block.
type Lane = [f64; LANES];

/// What the attitude loop reads of each vehicle of a block, one array per
/// component (quaternions as nalgebra stores them: i, j, k, w).
#[derive(Debug, Clone, Copy, Default)]
pub struct AttitudeInputs {
    setpoint: [Lane; 4],
    thrust_world_n: [Lane; 3],
    yaw_rad: Lane,
    world_from_body: [Lane; 4],
    body_rates_radps: [Lane; 3],
    rotor_speeds_radps: [Lane; 4],
}

impl AttitudeInputs {
    /// Lane `lane` set to one vehicle's setpoint, attitude, body rates and
    /// rotor speeds.
    pub fn set(
        &mut self,
        lane: usize,
        sp: &AttitudeSetpoint,
        world_from_body: &UnitQuaternion<f64>,
        body_rates_radps: &Vector3<f64>,
        rotor_speeds_radps: &[f64; 4],
    ) {
        for (i, &speed) in rotor_speeds_radps.iter().enumerate() {
            self.setpoint[i][lane] = sp.world_from_body.coords[i];
            self.world_from_body[i][lane] = world_from_body.coords[i];
            self.rotor_speeds_radps[i][lane] = speed;
        }
        // Indexed, not nalgebra's zipped iterators: those compiled to a loop
        // of some 150 instructions for six stores (docs/performance.md).
        for i in 0..3 {
            self.thrust_world_n[i][lane] = sp.thrust_world_n[i];
            self.body_rates_radps[i][lane] = body_rates_radps[i];
        }
        self.yaw_rad[lane] = sp.yaw_rad;
    }

    /// Lane `lane`'s rotor commands by the single loop.
    fn one_lane(&self, inner: &InnerLoop, lane: usize) -> [f64; 4] {
        let quaternion = |q: &[Lane; 4]| {
            UnitQuaternion::new_unchecked(Quaternion::new(
                q[3][lane], q[0][lane], q[1][lane], q[2][lane],
            ))
        };
        let sp = AttitudeSetpoint {
            world_from_body: quaternion(&self.setpoint),
            thrust_world_n: Vector3::from_fn(|i, _| self.thrust_world_n[i][lane]),
            yaw_rad: self.yaw_rad[lane],
        };
        inner
            .rotor_commands(
                &sp,
                &quaternion(&self.world_from_body),
                &Vector3::from_fn(|i, _| self.body_rates_radps[i][lane]),
                &std::array::from_fn(|i| self.rotor_speeds_radps[i][lane]),
            )
            .rotor_speed_cmd_radps
    }
}

/// `f` on every lane.
#[inline(always)]
fn each(f: impl Fn(usize) -> f64) -> Lane {
    std::array::from_fn(f)
}

/// nalgebra's `a × b`, lane by lane.
#[inline(always)]
fn cross(a: &[Lane; 3], b: &[Lane; 3]) -> [Lane; 3] {
    [
        each(|l| a[1][l] * b[2][l] - a[2][l] * b[1][l]),
        each(|l| a[2][l] * b[0][l] - a[0][l] * b[2][l]),
        each(|l| a[0][l] * b[1][l] - a[1][l] * b[0][l]),
    ]
}

/// Rotor commands of a block's lanes, and which of them the block's common case
/// computed (the others took the single loop).
type LaneCommands = ([[f64; 4]; LANES], [bool; LANES]);

impl InnerLoop {
    /// [`Self::rotor_commands`] on lanes `0..n` of `x`, bit for bit (see the
    /// module); the lanes from `n` on are zero. The rotor commands read only the
    /// loop's design, not its mass estimate, so one loop serves every vehicle
    /// that flies its design ([`Self::shares_design_with`]).
    pub fn rotor_commands_lanes(&self, x: &AttitudeInputs, n: usize) -> [[f64; 4]; LANES] {
        self.lane_commands(x, n).0
    }

    skein_math::avx2_or_baseline! {
        /// The rotor commands of lanes `0..n` and which took the common case;
        /// compiled for AVX2 too (skein_math::isa).
        fn lane_commands(
            &self,
            x: &AttitudeInputs,
            n: usize,
        ) -> LaneCommands => lane_commands_avx2, lane_commands_baseline
    }

    #[inline(always)]
    fn lane_commands_baseline(&self, x: &AttitudeInputs, n: usize) -> LaneCommands {
        let d = &*self.design;
        let q = &x.world_from_body;
        let qv = [q[0], q[1], q[2]];
        // The collective: the setpoint's thrust on the body z axis (nalgebra's
        // rotation of a vector: t = 2 (q_v × v), q_w t + q_v × t + v).
        let z_axis = [[0.0; LANES], [0.0; LANES], [1.0; LANES]];
        let t = cross(&qv, &z_axis).map(|c| each(|l| c[l] * 2.0));
        let c = cross(&qv, &t);
        let body_z: [Lane; 3] =
            std::array::from_fn(|i| each(|l| t[i][l] * q[3][l] + c[i][l] + z_axis[i][l]));
        let th = &x.thrust_world_n;
        let floor = MIN_COLLECTIVE_FRACTION * d.max_thrust_n;
        let collective = each(|l| {
            (th[0][l] * body_z[0][l] + th[1][l] * body_z[1][l] + th[2][l] * body_z[2][l]).max(floor)
        });
        // The attitude error: the setpoint's conjugate times the attitude
        // (nalgebra's product), its vector part times twice its scalar part.
        let s = &x.setpoint;
        let (s0, s1, s2, s3) = (s[0].map(|v| -v), s[1].map(|v| -v), s[2].map(|v| -v), s[3]);
        let e_w = each(|l| s3[l] * q[3][l] - s0[l] * q[0][l] - s1[l] * q[1][l] - s2[l] * q[2][l]);
        let e_v = [
            each(|l| s3[l] * q[0][l] + s0[l] * q[3][l] + s1[l] * q[2][l] - s2[l] * q[1][l]),
            each(|l| s3[l] * q[1][l] - s0[l] * q[2][l] + s1[l] * q[3][l] + s2[l] * q[0][l]),
            each(|l| s3[l] * q[2][l] + s0[l] * q[1][l] - s1[l] * q[0][l] + s2[l] * q[3][l]),
        ];
        let e_r = e_v.map(|e| each(|l| e[l] * (2.0 * e_w[l])));
        let free = &d.shaping_free_error;
        // The torque: the PD less the delivered torque's feedback, plus the
        // gyroscopic term.
        let w = &x.body_rates_radps;
        let iw: [Lane; 3] = std::array::from_fn(|i| each(|l| d.inertia[i] * w[i][l]));
        let r = &x.rotor_speeds_radps;
        let w2: [Lane; 4] = std::array::from_fn(|j| each(|l| r[j][l] * r[j][l]));
        let m = &d.mixer.allocation().matrix;
        let delivered: [Lane; 3] = std::array::from_fn(|i| {
            each(|l| {
                m[(i + 1, 0)] * w2[0][l]
                    + m[(i + 1, 1)] * w2[1][l]
                    + m[(i + 1, 2)] * w2[2][l]
                    + m[(i + 1, 3)] * w2[3][l]
            })
        });
        let gyro = cross(w, &iw);
        let torque: [Lane; 3] = std::array::from_fn(|i| {
            each(|l| {
                let pd = -(d.kr[i] * e_r[i][l]) - d.kw[i] * w[i][l];
                pd - d.km[i] * delivered[i][l] + gyro[i][l]
            })
        });
        // The mixer's exact case: every rotor in range.
        let inv = &d.mixer.allocation().inverse;
        let (w_min, w_max) = d.mixer.speed_squared_range();
        let exact: [Lane; 4] = std::array::from_fn(|i| {
            each(|l| {
                let thrust_part = inv[(i, 0)] * collective[l];
                let rp_part = inv[(i, 1)] * torque[0][l] + inv[(i, 2)] * torque[1][l];
                let yaw_part = inv[(i, 3)] * torque[2][l];
                thrust_part + rp_part + yaw_part
            })
        });
        let mut out = [[0.0; 4]; LANES];
        let mut common = [false; LANES];
        for l in 0..n.min(LANES) {
            let shaped = e_r[0][l].abs() > free[0] || e_r[1][l].abs() > free[1];
            let in_range = (0..4).all(|i| exact[i][l] >= w_min && exact[i][l] <= w_max);
            common[l] = !shaped && in_range;
            out[l] = if common[l] {
                std::array::from_fn(|i| exact[i][l].sqrt())
            } else {
                x.one_lane(self, l)
            };
        }
        (out, common)
    }

    /// Whether `other` flies this loop's design (the clones of one loop do), so
    /// that [`Self::rotor_commands_lanes`] of one serves both.
    pub fn shares_design_with(&self, other: &InnerLoop) -> bool {
        std::sync::Arc::ptr_eq(&self.design, &other.design)
    }

    /// Takes `other`'s design where it is this loop's to the bit (every
    /// constant printed the same: finite values round-trip, and −0 and +0
    /// differ), so that the two share it; whether they now do. Meant for loops
    /// built apart from one vehicle (a campaign's seeds); costs a formatting of
    /// both designs where they are not already shared.
    pub fn adopt_design_of(&mut self, other: &InnerLoop) -> bool {
        if self.shares_design_with(other) {
            return true;
        }
        let same = format!("{:?}", self.design) == format!("{:?}", other.design);
        if same {
            self.design = other.design.clone();
        }
        same
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;
    use skein_math::STANDARD_GRAVITY_MPS2 as G;

    proptest::proptest! {
        /// The attitude loop across a block's lanes gives each lane the single
        /// loop's rotor commands bit for bit, in both compilations, on every preset:
        /// at the setpoint, near it and far from it, rates small and large, rotors
        /// in range and saturated; the block's common case is taken where it
        /// applies (it does near hover) and the single loop elsewhere.
        #[test]
        fn rotor_commands_lanes_are_rotor_commands_bit_for_bit(
            preset in 0usize..3,
            lanes in proptest::collection::vec((
                proptest::array::uniform3(-8.0f64..8.0),
                -3.2f64..3.2,
                proptest::array::uniform3(-1.0f64..1.0),
                proptest::sample::select(vec![0.0, 1e-4, 1e-3, 0.05, 1.0]),
                proptest::array::uniform3(-1.0f64..1.0),
                proptest::sample::select(vec![0.0, 1e-3, 0.01, 6.0]),
                proptest::sample::select(vec![0.0, 1e-3, 0.05, 1.0]),
                proptest::array::uniform4(-1.0f64..1.0),
            ), crate::batch::LANES),
            n in 1usize..=crate::batch::LANES,
        ) {
            use crate::batch::LANES;
            let p = [Preset::Iris, Preset::M300, Preset::Crazyflie][preset].params();
            let inner = InnerLoop::new(&p, G).unwrap();
            let hover = p.hover_rotor_speed_radps(G);
            let mut x = AttitudeInputs::default();
            let mut want = Vec::new();
            for (l, (accel, yaw, axis, angle, rates, rate_scale, spread, u)) in lanes.iter().enumerate() {
                let sp = inner.setpoint(&Vector3::from(*accel), *yaw, &Vector3::zeros());
                // The attitude: the setpoint's, turned by `angle` about `axis`.
                let axis = Vector3::from(*axis);
                let turn = if axis.norm() > 1e-3 {
                    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), *angle)
                } else {
                    UnitQuaternion::identity()
                };
                let q = sp.world_from_body * turn;
                let rates = Vector3::from(*rates) * *rate_scale;
                // Rotors about hover, by `spread` (up to twice hover and down to 0).
                let rotors = u.map(|u| hover * (1.0 + spread * u));
                x.set(l, &sp, &q, &rates, &rotors);
                want.push(inner.rotor_commands(&sp, &q, &rates, &rotors).rotor_speed_cmd_radps.map(f64::to_bits));
            }
            let (got, common) = inner.lane_commands_baseline(&x, n);
            for l in 0..LANES {
                let expected = if l < n { want[l] } else { [0.0f64.to_bits(); 4] };
                proptest::prop_assert_eq!(got[l].map(f64::to_bits), expected, "lane {} (common case {})", l, common[l]);
            }
            proptest::prop_assert_eq!(inner.rotor_commands_lanes(&x, n), got);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor has AVX2, checked just above.
                let avx2 = unsafe { inner.lane_commands_avx2(&x, n) };
                proptest::prop_assert_eq!(avx2.0.map(|r| r.map(f64::to_bits)), got.map(|r| r.map(f64::to_bits)));
                proptest::prop_assert_eq!(avx2.1, common);
            }
        }
    }

    /// Loops built apart from one vehicle come to share its design; a loop of
    /// another vehicle keeps its own.
    #[test]
    fn loops_of_one_vehicle_adopt_one_design() {
        let p = Preset::Iris.params();
        let first = InnerLoop::new(&p, G).unwrap();
        let mut second = InnerLoop::new(&p, G).unwrap();
        assert!(!second.shares_design_with(&first));
        assert!(second.adopt_design_of(&first));
        assert!(second.shares_design_with(&first));
        let mut other_vehicle = p.clone();
        other_vehicle.ixx_kg_m2 *= 1.01;
        let mut other = InnerLoop::new(&other_vehicle, G).unwrap();
        assert!(!other.adopt_design_of(&first));
        assert!(!other.shares_design_with(&first));
    }

    /// Near hover the block's common case computes every lane (the test above
    /// would pass with the single loop on every lane; this one would not).
    #[test]
    fn near_hover_the_lanes_take_the_common_case() {
        use crate::batch::LANES;
        for preset in Preset::ALL {
            let p = preset.params();
            let inner = InnerLoop::new(&p, G).unwrap();
            let hover = p.hover_rotor_speed_radps(G);
            let mut x = AttitudeInputs::default();
            for l in 0..LANES {
                let sp = inner.setpoint(
                    &Vector3::new(0.1 * l as f64, -0.2, 0.3),
                    0.4,
                    &Vector3::zeros(),
                );
                let q = sp.world_from_body
                    * UnitQuaternion::from_euler_angles(1e-4, -2e-4, 1e-4 * l as f64);
                x.set(l, &sp, &q, &Vector3::new(1e-3, -2e-3, 1e-3), &[hover; 4]);
            }
            let (_, common) = inner.lane_commands(&x, LANES);
            assert_eq!(common, [true; LANES], "{}", preset.name());
        }
    }
}
