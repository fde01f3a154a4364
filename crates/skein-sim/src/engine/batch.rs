//! The plant phase in blocks: the quadrotors of a tick, gathered [`LANES`] at a
//! time into the batched plant ([`skein_vehicle::batch`]), whether they belong to
//! one simulation (a formation) or to several run side by side
//! ([`run_together`], a campaign's seeds). The batched plant gives the single
//! plant's numbers bit for bit, so neither the grouping nor the thread count
//! changes a result.

use super::uav::Uav;
use super::Simulation;
use crate::metrics::Summary;
use crate::record::NullRecorder;
use crate::status::{RunStatus, QUADROTOR_SCREEN};
use skein_vehicle::batch::{BatchPlant, InputBlock, StateBlock, LANES};
use skein_vehicle::inner::AttitudeInputs;
use skein_vehicle::plant::GroundContact;

/// UAVs per unit of parallel work (a multiple of the plant's block).
const PARALLEL_CHUNK_UAVS: usize = 16 * LANES;

/// Up to [`LANES`] UAVs stepped as one block; `None` entries are empty lanes.
type Lanes<'a> = [Option<&'a mut Uav>; LANES];

/// What the plant step found wrong with each lane's UAV.
type LaneFailures = [Option<RunStatus>; LANES];

/// One tick's plant step, shared by every UAV: its length, whether the attitude
/// loop runs, and the time it ends at.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlantTick {
    pub(super) dt_s: f64,
    pub(super) inner_tick: bool,
    pub(super) t_next_s: f64,
}

/// The batched plant of a simulation, unless it was asked to step the single one.
pub(super) fn in_use(batch: &Option<BatchPlant>, single_plant: bool) -> Option<&BatchPlant> {
    batch.as_ref().filter(|_| !single_plant)
}

impl Simulation {
    /// The plant phase: every UAV's plant advanced by one step and checked.
    /// Each UAV's step touches only its own state, so the parallel and the
    /// sequential paths, and the batched and the single plant, give identical
    /// results; the first failure in UAV order is returned.
    pub(super) fn step_plants(&mut self, tick: PlantTick) -> Option<RunStatus> {
        use rayon::prelude::*;
        let PlantTick {
            dt_s,
            inner_tick,
            t_next_s,
        } = tick;
        // One UAV: nothing to batch.
        let batch = in_use(&self.batch, self.single_plant).filter(|_| self.uavs.len() > 1);
        let step = |uavs: &mut [Uav]| match batch {
            Some(plant) => {
                let mut blocks = Blocks::default();
                uavs.chunks_mut(LANES)
                    .map(|chunk| {
                        let mut lanes: Lanes<'_> = Default::default();
                        for (lane, a) in lanes.iter_mut().zip(chunk) {
                            *lane = Some(a);
                        }
                        step_block(plant, &mut lanes, tick, &mut blocks)
                            .into_iter()
                            .fold(None, Option::or)
                    })
                    .fold(None, Option::or)
            }
            None => uavs
                .iter_mut()
                .map(|a| a.step_plant(dt_s, inner_tick, t_next_s))
                .fold(None, Option::or),
        };
        if self.parallel() {
            self.uavs
                .par_chunks_mut(PARALLEL_CHUNK_UAVS)
                .map(step)
                .reduce(|| None, Option::or)
        } else {
            step(&mut self.uavs)
        }
    }
}

/// The state and input blocks the plant steps, kept from block to block (not
/// built for each). A lane a block leaves unused is set to a copy of its lane 0
/// (state and input): stepped in its own lane, never read.
#[derive(Default)]
struct Blocks {
    states: StateBlock,
    inputs: InputBlock,
    attitude: AttitudeInputs,
}

/// Fewest quadrotors of one design in a block for the attitude loop across
/// lanes: measured (callgrind), the block's loop costs about what two single
/// loops do, so with two it saves nothing and with three or four it does.
const ATTITUDE_LANES_MIN: usize = 3;

/// The attitude loop of a block's quadrotors across the lanes
/// ([`skein_vehicle::inner::InnerLoop::rotor_commands_lanes`], bit for bit each
/// UAV's own) for those that fly the first one's design (a formation's UAVs
/// share one), where at least [`ATTITUDE_LANES_MIN`] do: their rotor commands
/// set. Returns which lanes it set; the others run their own loop.
fn block_attitude(lanes: &mut Lanes<'_>, x: &mut AttitudeInputs) -> [bool; LANES] {
    let mut slot_of = [usize::MAX; LANES];
    let mut m = 0;
    let mut design: Option<&skein_vehicle::inner::InnerLoop> = None;
    for (lane, a) in lanes.iter().enumerate() {
        let Some(inner) = a.as_deref().and_then(Uav::quadrotor_inner) else {
            continue;
        };
        if design.is_none_or(|d| d.shares_design_with(inner)) {
            design.get_or_insert(inner);
            slot_of[lane] = m;
            m += 1;
        }
    }
    let mut done = [false; LANES];
    let Some(inner) = design.filter(|_| m >= ATTITUDE_LANES_MIN) else {
        return done;
    };
    for (lane, a) in lanes.iter().enumerate() {
        if let (Some(a), true) = (a, slot_of[lane] < m) {
            a.load_attitude_lane(x, slot_of[lane]);
        }
    }
    let commands = inner.rotor_commands_lanes(x, m);
    for (lane, a) in lanes.iter_mut().enumerate() {
        if let (Some(a), true) = (a, slot_of[lane] < m) {
            a.command.rotor_radps = commands[slot_of[lane]];
            done[lane] = true;
        }
    }
    done
}

/// One block of UAVs through the batched plant: inner loops and inputs per UAV,
/// one plant step for the block, then each UAV's state taken and checked. A UAV
/// that is not a quadrotor steps on its own.
fn step_block(
    plant: &BatchPlant,
    lanes: &mut Lanes<'_>,
    tick: PlantTick,
    blocks: &mut Blocks,
) -> LaneFailures {
    let PlantTick {
        dt_s,
        inner_tick,
        t_next_s,
    } = tick;
    let Blocks {
        states,
        inputs,
        attitude,
    } = blocks;
    let attitude_done = if inner_tick {
        block_attitude(lanes, attitude)
    } else {
        [false; LANES]
    };
    let mut slot_of = [usize::MAX; LANES];
    let mut n = 0;
    let mut failures: LaneFailures = Default::default();
    for (lane, a) in lanes.iter_mut().enumerate() {
        let Some(a) = a else { continue };
        if a.load_lane(inner_tick && !attitude_done[lane], states, inputs, n) {
            slot_of[lane] = n;
            n += 1;
        } else {
            failures[lane] = a.step_plant(dt_s, inner_tick, t_next_s);
        }
    }
    let mut contacts = [GroundContact::Airborne; LANES];
    match n {
        0 => return failures,
        // A block of one costs more than the single plant (same result).
        1 => {
            let (next, contact) = plant.plant().step(&states.get(0), &inputs.get(0), dt_s);
            states.set(0, &next);
            contacts[0] = contact;
        }
        _ => {
            // Unused lanes step a copy of lane 0: finite, never read.
            if n < LANES {
                states.fill_from_lane0(n);
                inputs.fill_from_lane0(n);
            }
            plant.step(states, inputs, dt_s, &mut contacts);
        }
    }
    let inside = plant.plainly_within(states, &QUADROTOR_SCREEN);
    for (lane, a) in lanes.iter_mut().enumerate() {
        let slot = slot_of[lane];
        if let (Some(a), true) = (a, slot < n) {
            failures[lane] =
                a.finish_quadrotor_step(states, slot, contacts[slot], inside[slot], dt_s, t_next_s);
        }
    }
    failures
}

/// Whether `sims` can share plant blocks: every one steps quadrotors of the same
/// airframe on the same clock.
fn can_share_blocks(sims: &[Simulation]) -> bool {
    let Some((first, plant)) = sims.first().and_then(|s| Some((s, s.batched_plant()?))) else {
        return false;
    };
    sims.iter().all(|s| {
        s.batched_plant()
            .is_some_and(|b| b.plant().params() == plant.plant().params())
            && s.clock.dt_s == first.clock.dt_s
            && s.clock.inner_div == first.clock.inner_div
            && s.clock.tick == first.clock.tick
    })
}

/// Runs simulations side by side to their ends, tick by tick, the quadrotors of
/// all of them stepped in shared blocks of the batched plant, and returns their
/// summaries in order. Meant for a campaign's seeds of one scenario: each summary
/// is the one [`Simulation::run`] gives for that simulation alone (tested), and
/// simulations that cannot share blocks (another airframe or clock) simply run
/// one after another.
pub fn run_together(sims: &mut [Simulation]) -> Vec<Summary> {
    let plant = match sims.first().and_then(|s| s.batched_plant().cloned()) {
        Some(plant) if can_share_blocks(sims) => plant,
        _ => {
            return sims
                .iter_mut()
                .map(|s| {
                    let Ok(summary) = s.run(&mut NullRecorder, |_| true);
                    summary
                })
                .collect()
        }
    };
    // The seeds' inner loops were built apart: where their designs are the same
    // to the bit, they share one, so that a block of them runs the attitude loop
    // across its lanes (block_attitude).
    if let Some(first) = sims[0].uavs.iter().find_map(Uav::quadrotor_inner).cloned() {
        for a in sims.iter_mut().flat_map(|s| s.uavs.iter_mut()) {
            if a.quadrotor_inner().is_some() {
                a.inner.adopt_design_of(&first);
            }
        }
    }
    let mut blocks = Blocks::default();
    let mut stepping = vec![false; sims.len()];
    let mut failures: Vec<Option<RunStatus>> = vec![None; sims.len()];
    loop {
        let mut any = false;
        for (sim, on) in sims.iter_mut().zip(&mut stepping) {
            let Ok(more) = sim.before_plants(&mut NullRecorder);
            *on = more;
            any |= more;
        }
        if !any {
            break;
        }
        // Every stepping simulation is on the same tick (they started together
        // and each advances one tick per round), so one plant tick for all.
        let first_on = stepping.iter().position(|&on| on).unwrap_or(0);
        let tick = sims[first_on].clock.plant_phase();
        let mut lanes: Lanes<'_> = Default::default();
        let mut owner = [0usize; LANES];
        let mut filled = 0;
        let all = sims
            .iter_mut()
            .zip(&stepping)
            .enumerate()
            .filter(|(_, (_, &on))| on)
            .flat_map(|(k, (sim, _))| sim.uavs.iter_mut().map(move |a| (k, a)));
        for (k, a) in all {
            lanes[filled] = Some(a);
            owner[filled] = k;
            filled += 1;
            if filled == LANES {
                take_failures(
                    &mut failures,
                    &owner,
                    step_block(&plant, &mut lanes, tick, &mut blocks),
                );
                lanes = Default::default();
                filled = 0;
            }
        }
        if filled > 0 {
            take_failures(
                &mut failures,
                &owner,
                step_block(&plant, &mut lanes, tick, &mut blocks),
            );
        }
        for ((sim, &on), failure) in sims.iter_mut().zip(&stepping).zip(&mut failures) {
            if on {
                let Ok(_) = sim.after_plants(failure.take(), &mut NullRecorder);
            }
        }
    }
    sims.iter().map(Simulation::summary).collect()
}

/// Each lane's failure kept for its simulation, the first in UAV order.
fn take_failures(failures: &mut [Option<RunStatus>], owner: &[usize; LANES], block: LaneFailures) {
    for (lane, f) in block.into_iter().enumerate() {
        if let Some(f) = f {
            failures[owner[lane]].get_or_insert(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{ControllerKind, Scenario};

    /// A noisy, gusty three-UAV formation (so that seeds differ), flown by `kind`.
    fn trio(seed: u64, kind: ControllerKind) -> Scenario {
        let mut s = super::super::hover_line(kind, &[-1.5, 0.0, 1.5], 2.5);
        s.name = "together".into();
        s.duration_s = 3.0;
        s.seed = seed;
        s.network.links = vec![[1, 2], [2, 1], [2, 3], [3, 2]];
        s.controller.formation.allow_low_gain = true;
        s.disturbance.position_noise_m = 0.02;
        s.disturbance.accel_noise_mps2 = 0.3;
        s
    }

    fn json(summaries: &[Summary]) -> Vec<String> {
        summaries
            .iter()
            .map(|s| serde_json::to_string(s).unwrap())
            .collect()
    }

    #[test]
    fn seeds_run_together_give_the_summaries_they_give_alone() {
        for kind in [ControllerKind::FORMATION, ControllerKind::PID] {
            // Five seeds: 15 UAVs, blocks spanning simulations and a partial last one.
            let scenarios: Vec<Scenario> = (1..=5).map(|seed| trio(seed, kind)).collect();
            let alone: Vec<Summary> = scenarios
                .iter()
                .map(|s| {
                    let mut sim = Simulation::new(s.clone()).unwrap().with_single_plant();
                    sim.run(&mut NullRecorder, |_| true).unwrap()
                })
                .collect();
            let mut sims: Vec<Simulation> = scenarios
                .iter()
                .map(|s| Simulation::new(s.clone()).unwrap())
                .collect();
            assert!(can_share_blocks(&sims));
            let together = run_together(&mut sims);
            assert_eq!(json(&together), json(&alone), "{kind:?}");
            // The seeds did differ.
            assert_ne!(json(&alone)[0], json(&alone)[1]);
        }
    }

    #[test]
    fn a_run_that_ends_early_leaves_the_others_running() {
        let mut scenarios: Vec<Scenario> = (1..=3)
            .map(|seed| trio(seed, ControllerKind::FORMATION))
            .collect();
        // Seed 2's UAVs 2 and 3 are sent to the same slot: they collide on the way.
        scenarios[1].uavs[2].offset_m = scenarios[1].uavs[1].offset_m;
        let alone: Vec<Summary> = scenarios
            .iter()
            .map(|s| {
                let mut sim = Simulation::new(s.clone()).unwrap();
                sim.run(&mut NullRecorder, |_| true).unwrap()
            })
            .collect();
        assert_eq!(alone[1].status, crate::Outcome::Collision);
        assert_eq!(alone[0].status, crate::Outcome::Completed);
        let mut sims: Vec<Simulation> = scenarios
            .iter()
            .map(|s| Simulation::new(s.clone()).unwrap())
            .collect();
        assert_eq!(json(&run_together(&mut sims)), json(&alone));
    }

    #[test]
    fn different_airframes_do_not_share_blocks_and_still_run() {
        let mut heavy = trio(1, ControllerKind::FORMATION);
        heavy.disturbance.mass_scale = 1.1;
        let sims = vec![
            Simulation::new(trio(1, ControllerKind::FORMATION)).unwrap(),
            Simulation::new(heavy.clone()).unwrap(),
        ];
        assert!(!can_share_blocks(&sims));
        let mut sims = sims;
        let together = run_together(&mut sims);
        let mut alone = Simulation::new(heavy).unwrap();
        assert_eq!(
            json(&together[1..]),
            json(&[alone.run(&mut NullRecorder, |_| true).unwrap()])
        );
    }

    /// A recorder that keeps no rows lets the run skip building them
    /// (`Recorder::wants_rows`); the metrics are the same as a logged run's.
    #[test]
    fn a_run_without_rows_gives_the_summary_of_a_logged_run() {
        use crate::record::{MemoryRecorder, Recorder};
        assert!(!NullRecorder.wants_rows());
        assert!(MemoryRecorder::default().wants_rows());
        for kind in [ControllerKind::FORMATION, ControllerKind::PID] {
            let scenario = trio(4, kind);
            let mut memory = MemoryRecorder::default();
            let logged = Simulation::new(scenario.clone())
                .unwrap()
                .run(&mut memory, |_| true)
                .unwrap();
            assert!(!memory.rows.is_empty());
            let bare = Simulation::new(scenario)
                .unwrap()
                .run(&mut NullRecorder, |_| true)
                .unwrap();
            assert_eq!(json(&[logged]), json(&[bare]));
        }
    }
}
