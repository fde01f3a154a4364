//! The quadrotor plant of [`crate::plant`], stepped for many vehicles at once.
//!
//! Vehicles are grouped in blocks of [`LANES`]; inside a block every state component
//! is one array across the vehicles (structure of arrays), so each arithmetic step of
//! the model is one vector instruction over the block. The kernel is written once,
//! on plain `[f64; LANES]` arrays, and compiled three times: for the target's
//! baseline and for AVX2 and AVX-512, the widest the processor has chosen at run
//! time ([`Kernel::detect`]).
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

mod kernel;

use crate::plant::{GroundContact, PlantInput, QuadState, QuadrotorPlant};
use kernel::rk4;
#[cfg(target_arch = "x86_64")]
use kernel::{rk4_avx2, rk4_avx512};
pub(crate) use kernel::{rk4_one, Constants, OneInput};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Vehicles per block: four `f64` are one AVX2 register. Eight (one AVX-512
/// register) ran slower on AVX2, the kernel's state no longer fitting the registers.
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

    /// Height of the vehicle in `lane` (the ground is at z = 0).
    pub fn height_m(&self, lane: usize) -> f64 {
        self.x[2][lane]
    }
}

/// `s` in the kernel's order of the state components.
pub(crate) fn packed(s: &QuadState) -> [f64; STATE] {
    let q = s.world_from_body.quaternion();
    [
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
    ]
}

/// The state of [`packed`] components (the quaternion taken as it is: the
/// kernel leaves it normalised).
pub(crate) fn unpacked(x: &[f64; STATE]) -> QuadState {
    QuadState {
        position_m: Vector3::new(x[0], x[1], x[2]),
        velocity_mps: Vector3::new(x[3], x[4], x[5]),
        world_from_body: UnitQuaternion::new_unchecked(Quaternion::new(x[6], x[7], x[8], x[9])),
        body_rates_radps: Vector3::new(x[10], x[11], x[12]),
        rotor_speeds_radps: [x[13], x[14], x[15], x[16]],
    }
}

impl InputBlock {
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
