//! The batched plant's kernel: [`QuadrotorPlant::derivative`] and RK4 written on
//! lane arrays, compiled for the baseline and for AVX2 / AVX-512 (chosen at run
//! time by [`super::BatchPlant`]). Every expression is the single plant's, in its
//! order, so the results are bit-identical (see the module above).

use super::{InputBlock, StateBlock, STATE};
use crate::plant::QuadrotorPlant;

/// The plant constants the kernel reads, taken once from a [`QuadrotorPlant`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Constants {
    thrust_coeff: f64,
    torque_coeff: f64,
    rotor_inertia: f64,
    /// `1/τ` up and down, `1/I`, `1/m`: the single plant's reciprocals.
    inv_tau_up: f64,
    inv_tau_down: f64,
    speed_min: f64,
    speed_max: f64,
    /// `l K4`, `l K5`, `K6`, multiplied as the single plant multiplies them.
    damping: [f64; 3],
    inertia: [f64; 3],
    inv_inertia: [f64; 3],
    drag: [f64; 3],
    inv_mass: f64,
    /// `(−m) g`, as the single plant forms it.
    weight_z: f64,
    /// Per rotor: `x`, `y` and the spin sign.
    rotors: [[f64; 3]; 4],
}

impl Constants {
    /// Zero constants, for a plant being built (replaced before any step).
    pub(crate) const UNSET: Self = Self {
        thrust_coeff: 0.0,
        torque_coeff: 0.0,
        rotor_inertia: 0.0,
        inv_tau_up: 0.0,
        inv_tau_down: 0.0,
        speed_min: 0.0,
        speed_max: 0.0,
        damping: [0.0; 3],
        inertia: [0.0; 3],
        inv_inertia: [0.0; 3],
        drag: [0.0; 3],
        inv_mass: 0.0,
        weight_z: 0.0,
        rotors: [[0.0; 3]; 4],
    };

    pub(crate) fn of(plant: &QuadrotorPlant) -> Self {
        let p = plant.params();
        Self {
            thrust_coeff: p.thrust_coeff_n_per_radps2,
            torque_coeff: p.torque_coeff_nm_per_radps2,
            rotor_inertia: p.rotor_inertia_kg_m2,
            inv_tau_up: plant.inv_tau_up_per_s(),
            inv_tau_down: plant.inv_tau_down_per_s(),
            speed_min: p.rotor_speed_min_radps,
            speed_max: p.rotor_speed_max_radps,
            damping: [
                p.arm_length_m * p.k4_n_s_per_rad,
                p.arm_length_m * p.k5_n_s_per_rad,
                p.k6_n_m_s_per_rad,
            ],
            inertia: p.inertia_diag_kg_m2(),
            inv_inertia: plant.inv_inertia().into(),
            drag: p.drag_diag_n_s_per_m(),
            inv_mass: plant.inv_mass_per_kg(),
            weight_z: -p.mass_kg * plant.gravity_mps2(),
            rotors: plant.rotors().map(|r| [r.x_m, r.y_m, r.spin.sign()]),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn rk4_avx512(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn rk4_avx2(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
}

/// The block's RK4 step on the lanes of the block.
#[inline(always)]
pub(super) fn rk4(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4_lanes(k, &mut s.x, &Inputs::of(u), dt)
}

/// One vehicle's RK4 step: the kernel on a single lane, scalar code with the
/// block's operations (and so the single plant's numbers), without the
/// block's gather and scatter. `x` is the packed state in the block's order.
/// Compiled for AVX2 and AVX-512 too (the same scalar operations; the VEX
/// encoding's three operands save the register copies SSE needs).
pub(crate) fn rk4_one(
    kernel: super::Kernel,
    k: &Constants,
    x: &mut [f64; STATE],
    u: &OneInput,
    dt: f64,
) {
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the plant took `kernel` from `Kernel::detect` on this processor.
        super::Kernel::Avx512 => unsafe { rk4_one_avx512(k, x, u, dt) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        super::Kernel::Avx2 => unsafe { rk4_one_avx2(k, x, u, dt) },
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
#[target_feature(enable = "avx512f")]
unsafe fn rk4_one_avx512(k: &Constants, x: &mut [f64; STATE], u: &OneInput, dt: f64) {
    rk4_one_lane(k, x, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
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

/// `skein_math::integrate::rk4_step` on the block, with the same operation order:
/// stages `x + k h`, then `x + (k1 + 2 k2 + 2 k3 + k4) (dt / 6)`; the quaternion
/// is renormalised at the end.
#[inline(always)]
fn rk4_lanes<const N: usize>(k: &Constants, s: &mut [[f64; N]; STATE], u: &Inputs<N>, dt: f64) {
    let half = 0.5 * dt;
    let x: [V<N>; STATE] = per_component!(|i| V(s[i]));
    let k1 = derivative(k, &x, u);
    let k2 = derivative(k, &per_component!(|i| x[i] + k1[i] * half), u);
    let k3 = derivative(k, &per_component!(|i| x[i] + k2[i] * half), u);
    let k4 = derivative(k, &per_component!(|i| x[i] + k3[i] * dt), u);
    let sixth = dt / 6.0;
    let next: [V<N>; STATE] =
        per_component!(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth);
    // UnitQuaternion::from_quaternion: divide by the norm, which nalgebra sums as
    // (i² + k²) + (j² + w²).
    let (w, i, j, kk) = (next[6], next[7], next[8], next[9]);
    let n = ((i * i + kk * kk) + (j * j + w * w)).map(f64::sqrt);
    *s = per_component!(|c| if (6..10).contains(&c) {
        (next[c] / n).0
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

/// `QuadrotorPlant::derivative` on the block (see there for the physics); every
/// expression is the single plant's, in its order.
#[inline(always)]
fn derivative<const N: usize>(k: &Constants, x: &[V<N>; STATE], u: &Inputs<N>) -> [V<N>; STATE] {
    let mut rotor_accel = [V::splat(0.0); 4];
    let mut thrust = V::splat(0.0);
    let mut torque = [V::splat(0.0); 3];
    let mut rotor_momentum = V::splat(0.0);
    let mut spin_up_reaction = V::splat(0.0);
    for (i, r) in k.rotors.iter().enumerate() {
        let w = x[13 + i];
        let f = k.thrust_coeff * w * w;
        thrust = thrust + f;
        torque[0] = torque[0] + r[1] * f;
        torque[1] = torque[1] - r[0] * f;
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
        torque[2] = torque[2] - r[2] * k.torque_coeff * w * w;
        spin_up_reaction = spin_up_reaction - r[2] * k.rotor_inertia * accel;
        rotor_momentum = rotor_momentum + r[2] * k.rotor_inertia * w;
    }
    torque[2] = torque[2] + spin_up_reaction;
    let wb = [x[10], x[11], x[12]];
    for a in 0..3 {
        torque[a] = torque[a] - k.damping[a] * wb[a];
    }
    let h = [
        k.inertia[0] * wb[0] + 0.0,
        k.inertia[1] * wb[1] + 0.0,
        k.inertia[2] * wb[2] + rotor_momentum,
    ];
    let gyro = cross(&wb, &h);
    let rates_dot = [
        (torque[0] - gyro[0]) * k.inv_inertia[0],
        (torque[1] - gyro[1]) * k.inv_inertia[1],
        (torque[2] - gyro[2]) * k.inv_inertia[2],
    ];

    let (qw, qv) = (x[6], [x[7], x[8], x[9]]);
    // UnitQuaternion * Vector3: t = 2 (v × r); t w + v × t + r.
    let zero = V::splat(0.0);
    let r = [zero, zero, thrust];
    let t = cross(&qv, &r);
    let t = [t[0] * 2.0, t[1] * 2.0, t[2] * 2.0];
    let c2 = cross(&qv, &t);
    let accel = [
        translational(k, 0, t[0] * qw + c2[0] + r[0], x[3], u),
        translational(k, 1, t[1] * qw + c2[1] + r[1], x[4], u),
        translational(k, 2, t[2] * qw + c2[2] + r[2], x[5], u),
    ];
    // q̇ = q ⊗ (0, ω) · ½, the Hamilton product as nalgebra writes it
    // (self[3] = w, rhs = (ωx, ωy, ωz, 0)).
    let (a0, a1, a2, a3) = (qv[0], qv[1], qv[2], qw);
    let (b0, b1, b2, b3) = (wb[0], wb[1], wb[2], zero);
    [
        x[3],
        x[4],
        x[5],
        accel[0],
        accel[1],
        accel[2],
        (a3 * b3 - a0 * b0 - a1 * b1 - a2 * b2) * 0.5,
        (a3 * b0 + a0 * b3 + a1 * b2 - a2 * b1) * 0.5,
        (a3 * b1 - a0 * b2 + a1 * b3 + a2 * b0) * 0.5,
        (a3 * b2 + a0 * b1 - a1 * b0 + a2 * b3) * 0.5,
        rates_dot[0],
        rates_dot[1],
        rates_dot[2],
        rotor_accel[0],
        rotor_accel[1],
        rotor_accel[2],
        rotor_accel[3],
    ]
}

/// Axis `a` of the acceleration: thrust, drag against the air, weight, disturbance.
#[inline(always)]
fn translational<const N: usize>(
    k: &Constants,
    a: usize,
    thrust_world: V<N>,
    velocity: V<N>,
    u: &Inputs<N>,
) -> V<N> {
    let weight = [0.0, 0.0, k.weight_z];
    let air = velocity - V(u.wind[a]);
    let force = thrust_world - k.drag[a] * air + weight[a];
    force * k.inv_mass + V(u.accel[a])
}

/// nalgebra's cross product, term for term.
#[inline(always)]
fn cross<const N: usize>(a: &[V<N>; 3], b: &[V<N>; 3]) -> [V<N>; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
