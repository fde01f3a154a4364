//! The quadrotor plant of [`crate::plant`], stepped for many vehicles at once.
//!
//! Vehicles are grouped in blocks of [`LANES`]; inside a block every state component
//! is one array across the vehicles (structure of arrays), so each arithmetic step of
//! the model is one vector instruction over the block. The kernel is written once,
//! on plain `[f64; LANES]` arrays, and compiled twice: for the machine's baseline
//! and, chosen at run time, for AVX-512 or AVX2 where the processor has them.
//!
//! **Same numbers as the single-vehicle plant.** The kernel performs exactly the
//! floating-point operations of [`QuadrotorPlant::step`], in the same order (the
//! nalgebra formulas for the cross product, the quaternion rotation, the Hamilton
//! product and the norm spelled out), and Rust never contracts `a * b + c` into a
//! fused multiply-add on its own. So a batched step gives bit-for-bit the state
//! the single plant gives; the tests here hold it to that on random states and
//! inputs, and the engine's recorded outputs (`scripts/behaviour-check`) did not
//! change when the engine moved to it. The ground contact, which only a vehicle at
//! or below z = 0 needs, runs the single plant's own code lane by lane.

use crate::plant::{GroundContact, PlantInput, QuadState, QuadrotorPlant};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Vehicles per block: eight `f64` are one AVX-512 register.
pub const LANES: usize = 4;

/// One component across the vehicles of a block.
type Lane = [f64; LANES];

/// Number of packed state components (position 3, velocity 3, quaternion 4, body
/// rates 3, rotor speeds 4) in the order of the single plant's RK4 vector.
const STATE: usize = 17;

/// The state of a block of vehicles, one array per component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBlock {
    x: [Lane; STATE],
}

/// The inputs of a block of vehicles, one array per component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputBlock {
    rotor_cmd: [Lane; 4],
    wind: [Lane; 3],
    accel: [Lane; 3],
}

impl Default for InputBlock {
    fn default() -> Self {
        Self {
            rotor_cmd: [[0.0; LANES]; 4],
            wind: [[0.0; LANES]; 3],
            accel: [[0.0; LANES]; 3],
        }
    }
}

impl Default for StateBlock {
    fn default() -> Self {
        Self::splat(&QuadState::default())
    }
}

impl StateBlock {
    /// Lanes `n..` set to a copy of lane 0 (padding for a partly filled block).
    pub fn fill_from_lane0(&mut self, n: usize) {
        for row in &mut self.x {
            for l in n..LANES {
                row[l] = row[0];
            }
        }
    }

    /// Lane `l` holding `states[l]`; lanes past the end hold `states[0]`.
    /// `states` has 1 to `LANES` entries.
    pub fn gather(states: &[QuadState]) -> Self {
        let mut b = Self {
            x: [[0.0; LANES]; STATE],
        };
        for l in 0..LANES {
            b.set(l, &states[if l < states.len() { l } else { 0 }]);
        }
        b
    }

    /// Every lane holding `s`.
    pub fn splat(s: &QuadState) -> Self {
        let mut b = Self {
            x: [[0.0; LANES]; STATE],
        };
        for l in 0..LANES {
            b.set(l, s);
        }
        b
    }

    pub fn set(&mut self, lane: usize, s: &QuadState) {
        let q = s.world_from_body.quaternion();
        let v = [
            s.position_m.x,
            s.position_m.y,
            s.position_m.z,
            s.velocity_mps.x,
            s.velocity_mps.y,
            s.velocity_mps.z,
            q.w,
            q.i,
            q.j,
            q.k,
            s.body_rates_radps.x,
            s.body_rates_radps.y,
            s.body_rates_radps.z,
            s.rotor_speeds_radps[0],
            s.rotor_speeds_radps[1],
            s.rotor_speeds_radps[2],
            s.rotor_speeds_radps[3],
        ];
        for (row, value) in self.x.iter_mut().zip(v) {
            row[lane] = value;
        }
    }

    pub fn get(&self, lane: usize) -> QuadState {
        let x = |i: usize| self.x[i][lane];
        QuadState {
            position_m: Vector3::new(x(0), x(1), x(2)),
            velocity_mps: Vector3::new(x(3), x(4), x(5)),
            world_from_body: UnitQuaternion::new_unchecked(Quaternion::new(x(6), x(7), x(8), x(9))),
            body_rates_radps: Vector3::new(x(10), x(11), x(12)),
            rotor_speeds_radps: [x(13), x(14), x(15), x(16)],
        }
    }

    /// Height of the vehicle in `lane` (the ground is at z = 0).
    pub fn height_m(&self, lane: usize) -> f64 {
        self.x[2][lane]
    }
}

impl InputBlock {
    /// Lane `l` holding `inputs[l]`; lanes past the end hold zero inputs.
    pub fn gather(inputs: &[PlantInput]) -> Self {
        let mut b = Self::default();
        for (l, u) in inputs.iter().enumerate().take(LANES) {
            b.set(l, u);
        }
        b
    }

    pub fn get(&self, lane: usize) -> PlantInput {
        PlantInput {
            rotor_speed_cmd_radps: std::array::from_fn(|i| self.rotor_cmd[i][lane]),
            wind_world_mps: Vector3::from_fn(|i, _| self.wind[i][lane]),
            accel_disturbance_mps2: Vector3::from_fn(|i, _| self.accel[i][lane]),
        }
    }

    pub fn set(&mut self, lane: usize, input: &PlantInput) {
        for i in 0..4 {
            self.rotor_cmd[i][lane] = input.rotor_speed_cmd_radps[i];
        }
        for i in 0..3 {
            self.wind[i][lane] = input.wind_world_mps[i];
            self.accel[i][lane] = input.accel_disturbance_mps2[i];
        }
    }
}

/// The plant constants the kernel reads, taken once from a [`QuadrotorPlant`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Constants {
    thrust_coeff: f64,
    torque_coeff: f64,
    rotor_inertia: f64,
    tau_up_s: f64,
    tau_down_s: f64,
    speed_min: f64,
    speed_max: f64,
    /// `l K4`, `l K5`, `K6`, multiplied as the single plant multiplies them.
    damping: [f64; 3],
    inertia: [f64; 3],
    drag: [f64; 3],
    mass_kg: f64,
    /// `(−m) g`, as the single plant forms it.
    weight_z: f64,
    /// Per rotor: `x`, `y` and the spin sign.
    rotors: [[f64; 3]; 4],
}

impl Constants {
    fn of(plant: &QuadrotorPlant) -> Self {
        let p = plant.params();
        Self {
            thrust_coeff: p.thrust_coeff_n_per_radps2,
            torque_coeff: p.torque_coeff_nm_per_radps2,
            rotor_inertia: p.rotor_inertia_kg_m2,
            tau_up_s: p.motor_time_constant_up_s,
            tau_down_s: p.motor_time_constant_down_s,
            speed_min: p.rotor_speed_min_radps,
            speed_max: p.rotor_speed_max_radps,
            damping: [
                p.arm_length_m * p.k4_n_s_per_rad,
                p.arm_length_m * p.k5_n_s_per_rad,
                p.k6_n_m_s_per_rad,
            ],
            inertia: p.inertia_diag_kg_m2(),
            drag: p.drag_diag_n_s_per_m(),
            mass_kg: p.mass_kg,
            weight_z: -p.mass_kg * plant.gravity_mps2(),
            rotors: plant.rotors().map(|r| [r.x_m, r.y_m, r.spin.sign()]),
        }
    }
}

/// Many quadrotors of one airframe, stepped together.
#[derive(Debug, Clone)]
pub struct BatchPlant {
    plant: QuadrotorPlant,
    constants: Constants,
    kernel: Kernel,
}

/// Which compilation of the kernel this processor runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    Avx512,
    Avx2,
    Baseline,
}

impl Kernel {
    /// The widest the processor running this supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Kernel::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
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

impl BatchPlant {
    pub fn new(plant: QuadrotorPlant) -> Self {
        Self {
            constants: Constants::of(&plant),
            plant,
            kernel: Kernel::detect(),
        }
    }

    /// The same plant on a narrower kernel (`kernel` wider than the processor
    /// supports falls back to what it has).
    pub fn with_kernel(mut self, kernel: Kernel) -> Self {
        let best = Kernel::detect();
        self.kernel = match (kernel, best) {
            (Kernel::Avx512, Kernel::Avx512) => Kernel::Avx512,
            (Kernel::Avx512 | Kernel::Avx2, Kernel::Avx512 | Kernel::Avx2) => Kernel::Avx2,
            _ => Kernel::Baseline,
        };
        self
    }

    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    pub fn plant(&self) -> &QuadrotorPlant {
        &self.plant
    }

    /// One RK4 step of `dt_s` for the `live` first lanes of a block (the rest are
    /// stepped too and must hold finite states; their contacts are not reported),
    /// then renormalisation and the ground contact, as [`QuadrotorPlant::step`].
    pub fn step(
        &self,
        state: &mut StateBlock,
        input: &InputBlock,
        dt_s: f64,
        contacts: &mut [GroundContact; LANES],
    ) {
        let k = &self.constants;
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::detect` found the feature on this processor.
            Kernel::Avx512 => unsafe { rk4_avx512(k, state, input, dt_s) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Kernel::Avx2 => unsafe { rk4_avx2(k, state, input, dt_s) },
            _ => rk4(k, state, input, dt_s),
        }
        for (lane, contact) in contacts.iter_mut().enumerate() {
            // `!(z > 0)` rather than `z <= 0`: a NaN height takes the single plant's path.
            *contact = if state.height_m(lane) > 0.0 {
                GroundContact::Airborne
            } else {
                let mut s = state.get(lane);
                let c = self.plant.ground_contact(&mut s);
                state.set(lane, &s);
                c
            };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn rk4_avx512(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn rk4_avx2(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    rk4(k, s, u, dt)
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
fn rk4(k: &Constants, s: &mut StateBlock, u: &InputBlock, dt: f64) {
    let half = 0.5 * dt;
    let x: [V; STATE] = per_component!(|i| V(s.x[i]));
    let k1 = derivative(k, &x, u);
    let k2 = derivative(k, &per_component!(|i| x[i] + k1[i] * half), u);
    let k3 = derivative(k, &per_component!(|i| x[i] + k2[i] * half), u);
    let k4 = derivative(k, &per_component!(|i| x[i] + k3[i] * dt), u);
    let sixth = dt / 6.0;
    let next: [V; STATE] =
        per_component!(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth);
    // UnitQuaternion::from_quaternion: divide by the norm, which nalgebra sums as
    // (i² + k²) + (j² + w²).
    let (w, i, j, kk) = (next[6], next[7], next[8], next[9]);
    let n = ((i * i + kk * kk) + (j * j + w * w)).map(f64::sqrt);
    s.x = per_component!(|c| if (6..10).contains(&c) {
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
struct V(Lane);

impl V {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        V([v; LANES])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        V(self.0.map(f))
    }
    #[inline(always)]
    fn zip(self, o: V, f: impl Fn(f64, f64) -> f64) -> Self {
        V(std::array::from_fn(|l| f(self.0[l], o.0[l])))
    }
}

macro_rules! lane_op {
    ($tr:ident, $m:ident, $op:tt) => {
        impl std::ops::$tr for V {
            type Output = V;
            #[inline(always)]
            fn $m(self, o: V) -> V {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl std::ops::$tr<f64> for V {
            type Output = V;
            #[inline(always)]
            fn $m(self, o: f64) -> V {
                self.map(|a| a $op o)
            }
        }
        impl std::ops::$tr<V> for f64 {
            type Output = V;
            #[inline(always)]
            fn $m(self, o: V) -> V {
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
fn derivative(k: &Constants, x: &[V; STATE], u: &InputBlock) -> [V; STATE] {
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
        let (up, down) = (k.tau_up_s, k.tau_down_s);
        let tau = target.zip(w, |t, w| if t > w { up } else { down });
        let accel = (target - w) / tau;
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
        (torque[0] - gyro[0]) / k.inertia[0],
        (torque[1] - gyro[1]) / k.inertia[1],
        (torque[2] - gyro[2]) / k.inertia[2],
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
fn translational(k: &Constants, a: usize, thrust_world: V, velocity: V, u: &InputBlock) -> V {
    let weight = [0.0, 0.0, k.weight_z];
    let air = velocity - V(u.wind[a]);
    let force = thrust_world - k.drag[a] * air + weight[a];
    force / k.mass_kg + V(u.accel[a])
}

/// nalgebra's cross product, term for term.
#[inline(always)]
fn cross(a: &[V; 3], b: &[V; 3]) -> [V; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Many vehicles of one airframe in blocks: the state of vehicle `i` is lane
/// `i % LANES` of block `i / LANES`. The padding lanes of the last block hold a
/// copy of vehicle 0 and are stepped but never reported.
#[derive(Debug, Clone)]
pub struct QuadBatch {
    plant: BatchPlant,
    len: usize,
    states: Vec<StateBlock>,
    inputs: Vec<InputBlock>,
    contacts: Vec<[GroundContact; LANES]>,
}

impl QuadBatch {
    /// `states.len()` vehicles (at least one) of `plant`, inputs zero.
    pub fn new(plant: QuadrotorPlant, states: &[QuadState]) -> Self {
        let len = states.len();
        let blocks = len.div_ceil(LANES).max(1);
        let filler = states
            .first()
            .copied()
            .unwrap_or_else(|| QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0));
        let mut batch = Self {
            plant: BatchPlant::new(plant),
            len,
            states: vec![StateBlock::splat(&filler); blocks],
            inputs: vec![InputBlock::default(); blocks],
            contacts: vec![[GroundContact::Airborne; LANES]; blocks],
        };
        for (i, s) in states.iter().enumerate() {
            batch.set_state(i, s);
        }
        batch
    }

    pub fn with_kernel(mut self, kernel: Kernel) -> Self {
        self.plant = self.plant.with_kernel(kernel);
        self
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn kernel(&self) -> Kernel {
        self.plant.kernel()
    }

    pub fn state(&self, i: usize) -> QuadState {
        self.states[i / LANES].get(i % LANES)
    }

    pub fn set_state(&mut self, i: usize, s: &QuadState) {
        self.states[i / LANES].set(i % LANES, s);
    }

    pub fn set_input(&mut self, i: usize, input: &PlantInput) {
        self.inputs[i / LANES].set(i % LANES, input);
    }

    /// What the last step did at the ground for vehicle `i`.
    pub fn contact(&self, i: usize) -> GroundContact {
        self.contacts[i / LANES][i % LANES]
    }

    /// One step of every vehicle.
    pub fn step(&mut self, dt_s: f64) {
        for ((s, u), c) in self
            .states
            .iter_mut()
            .zip(&self.inputs)
            .zip(&mut self.contacts)
        {
            self.plant.step(s, u, dt_s, c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;
    use proptest::prelude::*;
    use skein_math::STANDARD_GRAVITY_MPS2 as G;

    fn state_strategy() -> impl Strategy<Value = QuadState> {
        (
            prop::array::uniform3(-50.0..50.0f64),
            prop::array::uniform3(-10.0..10.0f64),
            prop::array::uniform4(-1.0..1.0f64),
            prop::array::uniform3(-6.0..6.0f64),
            prop::array::uniform4(0.0..1500.0f64),
        )
            .prop_map(|(p, v, q, w, r)| QuadState {
                position_m: Vector3::from(p),
                velocity_mps: Vector3::from(v),
                world_from_body: UnitQuaternion::from_quaternion(Quaternion::new(
                    q[0] + 1.5,
                    q[1],
                    q[2],
                    q[3],
                )),
                body_rates_radps: Vector3::from(w),
                rotor_speeds_radps: r,
            })
    }

    fn input_strategy() -> impl Strategy<Value = PlantInput> {
        (
            prop::array::uniform4(-100.0..2000.0f64),
            prop::array::uniform3(-15.0..15.0f64),
            prop::array::uniform3(-3.0..3.0f64),
        )
            .prop_map(|(c, w, a)| PlantInput {
                rotor_speed_cmd_radps: c,
                wind_world_mps: Vector3::from(w),
                accel_disturbance_mps2: Vector3::from(a),
            })
    }

    fn bits(s: &QuadState) -> Vec<u64> {
        let q = s.world_from_body.quaternion();
        s.position_m
            .iter()
            .chain(s.velocity_mps.iter())
            .chain([q.w, q.i, q.j, q.k].iter())
            .chain(s.body_rates_radps.iter())
            .chain(s.rotor_speeds_radps.iter())
            .map(|v| v.to_bits())
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Every kernel gives the single plant's state, bit for bit, and its contact.
        #[test]
        fn batched_step_is_the_single_step_bit_for_bit(
            preset in prop::sample::select(Preset::ALL.to_vec()),
            lanes in prop::collection::vec((state_strategy(), input_strategy()), LANES),
            dt_s in prop::sample::select(vec![0.0005, 0.001, 0.002, 0.004]),
        ) {
            let plant = QuadrotorPlant::new(preset.params(), G).unwrap();
            for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
                let batch = BatchPlant::new(plant.clone()).with_kernel(kernel);
                let mut sb = StateBlock::splat(&lanes[0].0);
                let mut ub = InputBlock::default();
                for (l, (s, u)) in lanes.iter().enumerate() {
                    sb.set(l, s);
                    ub.set(l, u);
                }
                let mut contacts = [GroundContact::Airborne; LANES];
                batch.step(&mut sb, &ub, dt_s, &mut contacts);
                for (l, (s, u)) in lanes.iter().enumerate() {
                    let (want, contact) = plant.step(s, u, dt_s);
                    prop_assert_eq!(bits(&sb.get(l)), bits(&want), "lane {} {:?}", l, kernel);
                    prop_assert_eq!(contacts[l], contact);
                }
            }
        }
    }

    #[test]
    fn a_batch_flies_like_its_vehicles_alone_through_ground_contact() {
        // Mixed vehicles: some hovering, one falling onto the ground, one resting.
        let plant = QuadrotorPlant::new(Preset::Iris.params(), G).unwrap();
        let w = plant.params().hover_rotor_speed_radps(G);
        let mut starts: Vec<QuadState> = (0..11)
            .map(|i| QuadState::at_rest(Vector3::new(i as f64, 0.0, 5.0), 0.1 * i as f64, w))
            .collect();
        starts[3].position_m.z = 0.02;
        starts[3].velocity_mps.z = -1.0;
        starts[7].position_m.z = 0.0;
        let mut batch = QuadBatch::new(plant.clone(), &starts);
        let mut single = starts.clone();
        for k in 0..500 {
            let mut contacts = Vec::new();
            for (i, s) in single.iter_mut().enumerate() {
                let input = PlantInput {
                    rotor_speed_cmd_radps: [w * (0.9 + 0.01 * i as f64); 4],
                    wind_world_mps: Vector3::new(1.0, 0.0, 0.0) * (k as f64 * 0.01).sin(),
                    ..Default::default()
                };
                batch.set_input(i, &input);
                let (next, contact) = plant.step(s, &input, 0.001);
                *s = next;
                contacts.push(contact);
            }
            batch.step(0.001);
            for (i, s) in single.iter().enumerate() {
                assert_eq!(bits(&batch.state(i)), bits(s), "vehicle {i} step {k}");
                assert_eq!(batch.contact(i), contacts[i], "vehicle {i} step {k}");
            }
        }
        assert_eq!(batch.len(), 11);
        assert_eq!(batch.contact(7), GroundContact::OnGround);
    }
}
