//! The quadrotor plant of [`crate::plant`], stepped for many vehicles at once.
//!
//! Vehicles are grouped in blocks of [`LANES`]; inside a block every state component
//! is one array across the vehicles (structure of arrays), so each arithmetic step of
//! the model is one vector instruction over the block. The kernel is written once,
//! on plain `[f64; LANES]` arrays, and compiled three times: for the target's
//! baseline and for AVX2 and AVX-512, the widest the processor has chosen at run
//! time ([`Kernel::detect`]).
//!
//! **Same numbers as the single-vehicle plant.** [`QuadrotorPlant::step`] runs
//! this kernel on one lane, so a batched step gives bit for bit the state the
//! single plant gives, on every kernel: the arithmetic is IEEE's (the fused
//! multiply-adds are written out as `mul_add`, correctly rounded on every
//! processor; Rust never contracts `a * b + c` on its own). The kernel is the
//! physics of [`QuadrotorPlant::derivative`] written for the machine (sums of
//! products fused, products with a zero factor left out), so it differs from
//! nalgebra's RK4 on that derivative ([`QuadrotorPlant::step_reference`]) in the
//! last digits; the tests here hold the kernels to each other bit for bit and to
//! the reference within a bound, on random states and inputs. The ground
//! contact, which only a vehicle at or below z = 0 needs, runs the single
//! plant's own code lane by lane.

pub(crate) mod kernel;

use crate::plant::{packed, unpacked, GroundContact, PlantInput, QuadState, QuadrotorPlant};
use kernel::rk4;
pub use kernel::Kernel;
#[cfg(target_arch = "x86_64")]
use kernel::{rk4_avx2, rk4_avx512};
use kernel::{Constants, STATE};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Vehicles per block: four `f64` are one AVX2 register. Eight (one AVX-512
/// register) ran slower on AVX2, the kernel's state no longer fitting the registers.
pub const LANES: usize = 4;

/// One component across the vehicles of a block.
type Lane = [f64; LANES];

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
        for (row, value) in self.x.iter_mut().zip(packed(s)) {
            row[lane] = value;
        }
    }

    pub fn get(&self, lane: usize) -> QuadState {
        unpacked(&std::array::from_fn(|i| self.x[i][lane]))
    }

    /// [`Self::get`] written into `s` field by field (no state-sized copy
    /// through the stack).
    #[inline]
    pub fn get_into(&self, lane: usize, s: &mut QuadState) {
        let x = |i: usize| self.x[i][lane];
        s.position_m = Vector3::new(x(0), x(1), x(2));
        s.velocity_mps = Vector3::new(x(3), x(4), x(5));
        s.world_from_body = UnitQuaternion::new_unchecked(Quaternion::new(x(6), x(7), x(8), x(9)));
        s.body_rates_radps = Vector3::new(x(10), x(11), x(12));
        s.rotor_speeds_radps = [x(13), x(14), x(15), x(16)];
    }

    /// Height of the vehicle in `lane` (the ground is at z = 0).
    pub fn height_m(&self, lane: usize) -> f64 {
        self.x[2][lane]
    }

    /// Which lanes hold a state plainly inside `bounds`, worked out across the
    /// lanes at once: every component finite, the squared distance from the
    /// origin and the squared speed (x² + y² + z², in that order) within their
    /// bounds, and the body z axis well up (of the quaternion as the lane holds
    /// it, r₂₂ = 1 − 2(i² + j²) > 0.1 and |r₂₀| = |2(ik − wj)| < 0.9: roll under
    /// 85°, pitch under 65°). A screen for per-vehicle checks: a lane it passes
    /// needs no closer look. [`BatchPlant::plainly_within`] runs it on the
    /// plant's vector kernel.
    #[inline(always)]
    pub fn plainly_within(&self, bounds: &PlainBounds) -> [bool; LANES] {
        let x = &self.x;
        // Straight-line arithmetic on whole lanes, which the compiler keeps in
        // vectors (see `plain_rule` for the components it adds up).
        let mut not_finite = [0.0; LANES];
        for row in &x[UNSCREENED_BY_THE_RULE] {
            for l in 0..LANES {
                not_finite[l] += row[l] * 0.0;
            }
        }
        std::array::from_fn(|l| plain_rule(|c| x[c][l], not_finite[l], bounds))
    }
}

impl QuadState {
    /// [`StateBlock::plainly_within`] for one state, the same rule on the same
    /// packed components (so the same answer as the state in any lane of a
    /// block): the single plant's screen.
    #[inline]
    pub fn plainly_within(&self, bounds: &PlainBounds) -> bool {
        let x = packed(self);
        let not_finite = x[UNSCREENED_BY_THE_RULE]
            .iter()
            .fold(0.0, |sum, v| sum + v * 0.0);
        plain_rule(|c| x[c], not_finite, bounds)
    }
}

/// The packed components (body rates, rotor speeds) that [`plain_rule`]'s
/// bounds do not already find not finite.
const UNSCREENED_BY_THE_RULE: std::ops::Range<usize> = 10..STATE;

/// The screen's rule on one state's packed components `x(0..17)`, given
/// `not_finite`, the sum of `0 · x(c)` over [`UNSCREENED_BY_THE_RULE`]: 0·v is
/// ±0 for a finite v and NaN for an infinite or NaN one, so the sum is ±0
/// exactly when all of them are finite. The other ten need no such sum: a NaN
/// or an infinity among them fails a bound (the squared norms are then NaN or
/// +∞; r₂₂ is NaN or −∞ for i or j; r₂₀ is NaN or ±∞ for w or k, 0·∞ being
/// NaN), so the rule is "every component finite and within the bounds".
#[inline(always)]
fn plain_rule(x: impl Fn(usize) -> f64, not_finite: f64, bounds: &PlainBounds) -> bool {
    let position_sq = x(0) * x(0) + x(1) * x(1) + x(2) * x(2);
    let speed_sq = x(3) * x(3) + x(4) * x(4) + x(5) * x(5);
    let (w, i, j, k) = (x(6), x(7), x(8), x(9));
    let r22 = 1.0 - 2.0 * (i * i + j * j);
    let r20 = 2.0 * (i * k - w * j);
    (not_finite == 0.0)
        & (position_sq <= bounds.position_sq_m2)
        & (speed_sq <= bounds.speed_sq_m2ps2)
        & (r22 > 0.1)
        & (r20.abs() < 0.9)
}

/// The bounds of [`StateBlock::plainly_within`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlainBounds {
    /// The largest squared distance from the origin, m².
    pub position_sq_m2: f64,
    /// The largest squared speed, m²/s².
    pub speed_sq_m2ps2: f64,
}

impl InputBlock {
    /// Lanes `n..` set to a copy of lane 0 (padding for a partly filled block).
    pub fn fill_from_lane0(&mut self, n: usize) {
        for row in self
            .rotor_cmd
            .iter_mut()
            .chain(&mut self.wind)
            .chain(&mut self.accel)
        {
            for l in n..LANES {
                row[l] = row[0];
            }
        }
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

/// Many quadrotors of one airframe, stepped together.
#[derive(Debug, Clone)]
pub struct BatchPlant {
    plant: QuadrotorPlant,
    constants: Constants,
    kernel: Kernel,
}

impl BatchPlant {
    pub fn new(plant: QuadrotorPlant) -> Self {
        Self {
            constants: Constants::of(plant.params(), plant.rotors(), plant.gravity_mps2()),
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

    /// [`StateBlock::plainly_within`] compiled for the processor's vector unit
    /// (the kernel this plant steps on), the same answer.
    pub fn plainly_within(&self, state: &StateBlock, bounds: &PlainBounds) -> [bool; LANES] {
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::detect` found the feature on this processor.
            Kernel::Avx512 => unsafe { kernel::plainly_within_avx512(state, bounds) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Kernel::Avx2 => unsafe { kernel::plainly_within_avx2(state, bounds) },
            _ => state.plainly_within(bounds),
        }
    }

    /// One RK4 step of `dt_s` for every lane of a block, then renormalisation and
    /// the ground contact, as [`QuadrotorPlant::step`] gives them lane by lane.
    /// Lanes not in use are stepped too: give them a finite state (a copy of a
    /// used lane, [`StateBlock::fill_from_lane0`]) and ignore their results.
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
mod tests;
