//! The batched plant's kernel: [`QuadrotorPlant::derivative`] and RK4 written on
//! lane arrays, compiled for the baseline and for AVX2 / AVX-512 (chosen at run
//! time by [`super::BatchPlant`]). One kernel for the block and for the single
//! plant (one lane), so the two give the same numbers bit for bit (see the
//! module above).

use super::{InputBlock, StateBlock};
use crate::params::VehicleParams;
use crate::rotor::Rotor;

/// Number of packed state components (position 3, velocity 3, quaternion 4, body
/// rates 3, rotor speeds 4) in the order of the single plant's RK4 vector.
pub(crate) const STATE: usize = 17;

/// Which compilation of the kernel this processor runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    Avx512,
    Avx2,
    Baseline,
}

impl Kernel {
    /// The widest the processor running this supports (the vector kernels use
    /// its fused multiply-add too).
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let fma = std::arch::is_x86_feature_detected!("fma");
            if fma && std::arch::is_x86_feature_detected!("avx512f") {
                return Kernel::Avx512;
            }
            if fma && std::arch::is_x86_feature_detected!("avx2") {
                return Kernel::Avx2;
            }
        }
        Kernel::Baseline
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Avx512 => "avx512",
            Kernel::Avx2 => "avx2",
            Kernel::Baseline => "baseline",
        }
    }
}

/// The plant constants the kernel reads, taken once from the vehicle's
/// parameters, with the signs and products the kernel would otherwise form
/// every stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Constants {
    thrust_coeff: f64,
    /// `1/τ` up and down, `1/I`, `1/m`: the single plant's reciprocals.
    inv_tau_up: f64,
    inv_tau_down: f64,
    speed_min: f64,
    speed_max: f64,
    /// `−l K4`, `−l K5`, `−K6`: the body rates' damping torque per rad/s.
    minus_damping: [f64; 3],
    inertia: [f64; 3],
    inv_inertia: [f64; 3],
    /// The drag force per m/s of air speed, negated.
    minus_drag: [f64; 3],
    inv_mass: f64,
    /// `(−m) g`, as the single plant forms it.
    weight_z: f64,
    rotors: [RotorConstants; 4],
}

/// One rotor's constants in the kernel's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RotorConstants {
    /// Its thrust's arm about body x (`y`) and about body y (`−x`).
    y: f64,
    minus_x: f64,
    /// Yaw torque per (rad/s)² of its speed: `−s K_q` for spin sign `s`.
    drag_torque: f64,
    /// `s J_r`: its angular momentum about body z per rad/s.
    spin_inertia: f64,
}

impl Constants {
    /// The constants of a plant of `p` with `rotors` under `gravity_mps2`, the
    /// reciprocals formed as [`crate::plant::QuadrotorPlant`] forms them.
    pub(crate) fn of(p: &VehicleParams, rotors: &[Rotor; 4], gravity_mps2: f64) -> Self {
        Self {
            thrust_coeff: p.thrust_coeff_n_per_radps2,
            inv_tau_up: 1.0 / p.motor_time_constant_up_s,
            inv_tau_down: 1.0 / p.motor_time_constant_down_s,
            speed_min: p.rotor_speed_min_radps,
            speed_max: p.rotor_speed_max_radps,
            minus_damping: [
                -(p.arm_length_m * p.k4_n_s_per_rad),
                -(p.arm_length_m * p.k5_n_s_per_rad),
                -p.k6_n_m_s_per_rad,
            ],
            inertia: p.inertia_diag_kg_m2(),
            inv_inertia: p.inertia_diag_kg_m2().map(|i| 1.0 / i),
            minus_drag: p.drag_diag_n_s_per_m().map(|d| -d),
            inv_mass: 1.0 / p.mass_kg,
            weight_z: -p.mass_kg * gravity_mps2,
            rotors: rotors.map(|r| {
                let spin = r.spin.sign();
                RotorConstants {
                    y: r.y_m,
                    minus_x: -r.x_m,
                    drag_torque: -(spin * p.torque_coeff_nm_per_radps2),
                    spin_inertia: spin * p.rotor_inertia_kg_m2,
                }
            }),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
pub(super) unsafe fn rk4_avx512(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn rk4_avx2(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn plainly_within_avx512(
    s: &StateBlock,
    bounds: &super::PlainBounds,
) -> [bool; super::LANES] {
    s.plainly_within(bounds)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn plainly_within_avx2(
    s: &StateBlock,
    bounds: &super::PlainBounds,
) -> [bool; super::LANES] {
    s.plainly_within(bounds)
}

/// The block's RK4 step on the lanes of the block.
#[inline(always)]
pub(super) fn rk4(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4_lanes(k, &mut s.x, &Inputs::of(u), dt)
}

/// One vehicle's RK4 step: the kernel on a single lane, scalar code with the
/// block's operations (and so the block's numbers), without the block's
/// gather and scatter. `x` is the packed state in the block's order. Compiled
/// for AVX2 and AVX-512 too (the same scalar operations; the fused
/// multiply-add one instruction there, and the VEX encoding's three operands
/// save the register copies SSE needs).
pub(crate) fn rk4_one(kernel: Kernel, k: &Constants, x: &mut [f64; STATE], u: &OneInput, dt: f64) {
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the plant took `kernel` from `Kernel::detect` on this processor.
        Kernel::Avx512 => unsafe { rk4_one_avx512(k, x, u, dt) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Kernel::Avx2 => unsafe { rk4_one_avx2(k, x, u, dt) },
        _ => rk4_one_lane(k, x, u, dt),
    }
}

/// One vehicle's input in the kernel's order: rotor commands, wind, disturbance.
pub(crate) struct OneInput {
    pub(crate) rotor_cmd: [f64; 4],
    pub(crate) wind: [f64; 3],
    pub(crate) accel: [f64; 3],
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn rk4_one_avx512(k: &Constants, x: &mut [f64; STATE], u: &OneInput, dt: f64) {
    rk4_one_lane(k, x, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rk4_one_avx2(k: &Constants, x: &mut [f64; STATE], u: &OneInput, dt: f64) {
    rk4_one_lane(k, x, u, dt)
}

#[inline(always)]
fn rk4_one_lane(k: &Constants, x: &mut [f64; STATE], u: &OneInput, dt: f64) {
    let (rotor_cmd, wind, accel) = (&u.rotor_cmd, &u.wind, &u.accel);
    let mut lanes: [[f64; 1]; STATE] = x.map(|v| [v]);
    let inputs = Inputs {
        rotor_cmd: rotor_cmd.map(|v| [v]),
        wind: wind.map(|v| [v]),
        accel: accel.map(|v| [v]),
    };
    rk4_lanes(k, &mut lanes, &inputs, dt);
    *x = lanes.map(|[v]| v);
}

/// The inputs of `N` lanes, one array per component.
struct Inputs<const N: usize> {
    rotor_cmd: [[f64; N]; 4],
    wind: [[f64; N]; 3],
    accel: [[f64; N]; 3],
}

impl Inputs<{ super::LANES }> {
    #[inline(always)]
    fn of(u: &InputBlock) -> Self {
        Self {
            rotor_cmd: u.rotor_cmd,
            wind: u.wind,
            accel: u.accel,
        }
    }
}

/// `[f(0), f(1), …, f(16)]` written out, one statement per state component: a
/// loop over the components would be vectorised across them (with gathers)
/// instead of across the vehicles.
macro_rules! per_component {
    (|$i:ident| $e:expr) => {{
        [
            {
                let $i = 0;
                $e
            },
            {
                let $i = 1;
                $e
            },
            {
                let $i = 2;
                $e
            },
            {
                let $i = 3;
                $e
            },
            {
                let $i = 4;
                $e
            },
            {
                let $i = 5;
                $e
            },
            {
                let $i = 6;
                $e
            },
            {
                let $i = 7;
                $e
            },
            {
                let $i = 8;
                $e
            },
            {
                let $i = 9;
                $e
            },
            {
                let $i = 10;
                $e
            },
            {
                let $i = 11;
                $e
            },
            {
                let $i = 12;
                $e
            },
            {
                let $i = 13;
                $e
            },
            {
                let $i = 14;
                $e
            },
            {
                let $i = 15;
                $e
            },
            {
                let $i = 16;
                $e
            },
        ]
    }};
}

/// RK4 on the block, the stages `x + k h` and the step `x + (k1 + 2 (k2 + k3) +
/// k4) (dt / 6)` each one fused multiply-add a component; the quaternion is
/// renormalised at the end (multiplied by the reciprocal of its norm).
#[inline(always)]
fn rk4_lanes<const N: usize>(k: &Constants, s: &mut [[f64; N]; STATE], u: &Inputs<N>, dt: f64) {
    let half = V::splat(0.5 * dt);
    let full = V::splat(dt);
    let x: [V<N>; STATE] = per_component!(|i| V(s[i]));
    let k1 = derivative(k, &x, u);
    let k2 = derivative(k, &per_component!(|i| k1[i].mul_add(half, x[i])), u);
    let k3 = derivative(k, &per_component!(|i| k2[i].mul_add(half, x[i])), u);
    let k4 = derivative(k, &per_component!(|i| k3[i].mul_add(full, x[i])), u);
    let (two, sixth) = (V::splat(2.0), V::splat(dt / 6.0));
    let next: [V<N>; STATE] = per_component!(|i| (k2[i] + k3[i])
        .mul_add(two, k1[i] + k4[i])
        .mul_add(sixth, x[i]));
    let (w, i, j, kk) = (next[6], next[7], next[8], next[9]);
    let norm = i.mul_add(i, kk * kk) + j.mul_add(j, w * w);
    let inv_norm = 1.0 / norm.map(f64::sqrt);
    *s = per_component!(|c| if (6..10).contains(&c) {
        (next[c] * inv_norm).0
    } else {
        next[c].0
    });
}

/// A component across the lanes, with lane-wise arithmetic: what the kernel is
/// written in, so that every operation is one loop over the lanes that the
/// compiler turns into vector instructions.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct V<const N: usize>([f64; N]);

impl<const N: usize> V<N> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        V([v; N])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        V(self.0.map(f))
    }
    #[inline(always)]
    fn zip(self, o: V<N>, f: impl Fn(f64, f64) -> f64) -> Self {
        V(std::array::from_fn(|l| f(self.0[l], o.0[l])))
    }
    /// `self * m + a` rounded once (IEEE fused multiply-add: the same result on
    /// every kernel, one instruction where the processor has FMA).
    #[inline(always)]
    fn mul_add(self, m: impl Into<V<N>>, a: impl Into<V<N>>) -> Self {
        let (m, a) = (m.into(), a.into());
        V(std::array::from_fn(|l| self.0[l].mul_add(m.0[l], a.0[l])))
    }
}

impl<const N: usize> From<f64> for V<N> {
    #[inline(always)]
    fn from(v: f64) -> Self {
        V::splat(v)
    }
}

impl<const N: usize> std::ops::Neg for V<N> {
    type Output = V<N>;
    #[inline(always)]
    fn neg(self) -> V<N> {
        self.map(|a| -a)
    }
}

macro_rules! lane_op {
    ($tr:ident, $m:ident, $op:tt) => {
        impl<const N: usize> std::ops::$tr for V<N> {
            type Output = V<N>;
            #[inline(always)]
            fn $m(self, o: V<N>) -> V<N> {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl<const N: usize> std::ops::$tr<f64> for V<N> {
            type Output = V<N>;
            #[inline(always)]
            fn $m(self, o: f64) -> V<N> {
                self.map(|a| a $op o)
            }
        }
        impl<const N: usize> std::ops::$tr<V<N>> for f64 {
            type Output = V<N>;
            #[inline(always)]
            fn $m(self, o: V<N>) -> V<N> {
                o.map(|b| self $op b)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

/// `QuadrotorPlant::derivative` on the block (see there for the physics),
/// written for the machine: products with a zero factor (the thrust's body x and
/// y, the pure quaternion of the rates) left out, sums of products fused except
/// the rotors' (which must cancel exactly for a symmetric vehicle). The
/// results differ from the reference's in the last digits (`batch::tests`).
#[inline(always)]
fn derivative<const N: usize>(k: &Constants, x: &[V<N>; STATE], u: &Inputs<N>) -> [V<N>; STATE] {
    // The rotors' sums are of plain products, each rounded alone: a vehicle
    // whose opposite rotors turn at one speed then has exactly zero torque (a
    // fused sum would leave the rounding of one product over).
    let mut rotor_accel = [V::splat(0.0); 4];
    let mut thrust = V::splat(0.0);
    let mut torque = [V::splat(0.0); 3];
    let mut rotor_momentum = V::splat(0.0);
    let mut spin_up_reaction = V::splat(0.0);
    for (i, r) in k.rotors.iter().enumerate() {
        let w = x[13 + i];
        let f = k.thrust_coeff * w * w;
        thrust = thrust + f;
        torque[0] = torque[0] + r.y * f;
        torque[1] = torque[1] + r.minus_x * f;
        // Motor lag: `(target − ω)/τ`, target the command clamped as f64::clamp does.
        let min = k.speed_min;
        let lo = w.map(|w| min.min(w.max(0.0)));
        let target = V(u.rotor_cmd[i]).zip(lo, |c, lo| if c < lo { lo } else { c });
        let max = k.speed_max;
        let target = target.map(|c| if c > max { max } else { c });
        let (up, down) = (k.inv_tau_up, k.inv_tau_down);
        let inv_tau = target.zip(w, |t, w| if t > w { up } else { down });
        let accel = (target - w) * inv_tau;
        rotor_accel[i] = accel;
        // Drag torque of the spinning rotor, the reaction to its spin-up, its
        // angular momentum.
        torque[2] = torque[2] + r.drag_torque * w * w;
        spin_up_reaction = spin_up_reaction - r.spin_inertia * accel;
        rotor_momentum = rotor_momentum + r.spin_inertia * w;
    }
    torque[2] = torque[2] + spin_up_reaction;
    let wb = [x[10], x[11], x[12]];
    for a in 0..3 {
        torque[a] = wb[a].mul_add(k.minus_damping[a], torque[a]);
    }
    let h = [
        k.inertia[0] * wb[0],
        k.inertia[1] * wb[1],
        wb[2].mul_add(k.inertia[2], rotor_momentum),
    ];
    let gyro = cross(&wb, &h);
    let rates_dot = [
        (torque[0] - gyro[0]) * k.inv_inertia[0],
        (torque[1] - gyro[1]) * k.inv_inertia[1],
        (torque[2] - gyro[2]) * k.inv_inertia[2],
    ];

    // The thrust along body z in the world frame: the thrust times the third
    // column of the rotation matrix of q = (w, x, y, z).
    let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
    let thrust_2 = thrust + thrust;
    let thrust_world = [
        qw.mul_add(qy, qx * qz) * thrust_2,
        (-qw).mul_add(qx, qy * qz) * thrust_2,
        (-qx.mul_add(qx, qy * qy)).mul_add(thrust_2, thrust),
    ];
    let accel = [
        translational(k, 0, thrust_world[0], x[3], u),
        translational(k, 1, thrust_world[1], x[4], u),
        translational(k, 2, thrust_world[2] + k.weight_z, x[5], u),
    ];
    // q̇ = ½ q ⊗ (0, ω).
    let hw = [wb[0] * 0.5, wb[1] * 0.5, wb[2] * 0.5];
    [
        x[3],
        x[4],
        x[5],
        accel[0],
        accel[1],
        accel[2],
        -qx.mul_add(hw[0], qy.mul_add(hw[1], qz * hw[2])),
        qw.mul_add(hw[0], qy.mul_add(hw[2], -(qz * hw[1]))),
        qw.mul_add(hw[1], qz.mul_add(hw[0], -(qx * hw[2]))),
        qw.mul_add(hw[2], qx.mul_add(hw[1], -(qy * hw[0]))),
        rates_dot[0],
        rates_dot[1],
        rates_dot[2],
        rotor_accel[0],
        rotor_accel[1],
        rotor_accel[2],
        rotor_accel[3],
    ]
}

/// Axis `a` of the acceleration: `force` (the thrust, with the weight on z),
/// drag against the air, the disturbance.
#[inline(always)]
fn translational<const N: usize>(
    k: &Constants,
    a: usize,
    force: V<N>,
    velocity: V<N>,
    u: &Inputs<N>,
) -> V<N> {
    let air = velocity - V(u.wind[a]);
    air.mul_add(k.minus_drag[a], force)
        .mul_add(k.inv_mass, V(u.accel[a]))
}

/// The cross product, each component one product and one fused multiply-add.
#[inline(always)]
fn cross<const N: usize>(a: &[V<N>; 3], b: &[V<N>; 3]) -> [V<N>; 3] {
    [
        a[1].mul_add(b[2], -(a[2] * b[1])),
        a[2].mul_add(b[0], -(a[0] * b[2])),
        a[0].mul_add(b[1], -(a[1] * b[0])),
    ]
}
