//! The fixed-step, multi-rate engine. One tick is one plant step; the outer loop,
//! the attitude loop and the logger run every `plant_rate / rate` ticks.
//!
//! A tick is a pipeline of phases over state the caller can see, each in its own
//! module (docs: ARCHITECTURE.md):
//!
//! - `outer`: the control phase — deliver messages, sense, one
//!   [`FlownLaw::step`](skein_law::FlownLaw::step) per UAV, send;
//! - `judge`: what the UAVs do not see — the h1 oracle, the leader's
//!   reachability, detection judging and true geometry;
//! - `report`: metrics, the trajectory log and the [`Summary`];
//! - the plant phase, `uav::Uav::step_plant` on every UAV.
//!
//! `build` constructs all of it from a [`Scenario`]; `member` flies one UAV of
//! a distributed formation (its messages in and out through the caller) or a real
//! vehicle. The clock and the order of the phases are here.

mod autopilot;
#[cfg(test)]
mod autopilot_tests;
mod batch;
mod build;
mod judge;
mod link;
mod link_state;
mod member;
mod outer;
mod report;
mod uav;

pub use crate::status::{CollisionWith, DivergedBecause, Outcome, RunStatus};
pub use batch::run_together;
pub use build::inner_loop_lag_s;

use crate::metrics::Summary;
use crate::proximity::Broadphase;
use crate::record::{EventRow, Recorder};
use crate::scenario::Scenario;
use crate::vehicle_link::ModeChange;
use member::Fleet;
use nalgebra::Vector3;
use skein_avoid::ObstacleMap;
use skein_formation::Graph;
use skein_law::Envelope;
use skein_net::SimNetwork;
use skein_vehicle::batch::{BatchPlant, Kernel};
use uav::Uav;

/// A running simulation of one scenario.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Scenario,
    uavs: Vec<Uav>,
    clock: Clock,
    status: Option<RunStatus>,
    formation: Option<FormationRuntime>,
    /// How early the leader's acceleration is fed forward (inner-loop lag).
    feedforward_lead_s: f64,
    parallel_min_uavs: usize,
    /// The quadrotors' plant, stepped in blocks of `LANES` UAVs (None: no
    /// quadrotors, or the single-vehicle plant asked for).
    batch: Option<BatchPlant>,
    /// Step the quadrotors through the single-vehicle plant instead.
    single_plant: bool,
    /// UAVs the leader could not reach at some time (radio outages), in order seen.
    unreachable: Vec<u32>,
    warnings: Vec<String>,
    pending_events: Vec<EventRow>,
    /// The h1 check's snapshot of every UAV's event state, kept between control
    /// steps so that the check allocates nothing.
    h1_states: Vec<Option<skein_law::EventState>>,
    /// A large formation's control step: each UAV's outer-loop step and its
    /// inner loop's velocity estimate, kept between control steps so that the
    /// three phases reuse their buffers.
    /// A large formation's control step: its broadcasts (and its UAVs flown by a
    /// vehicle link, `None`) in UAV order, a buffer kept between steps.
    pending_sends: Vec<(usize, Option<skein_law::Envelope>)>,
    map: ObstacleMap,
    body_radius_m: f64,
    broadphase: Broadphase,
    /// More than one UAV or any obstacle: check true geometry every plant step.
    checks_geometry: bool,
    /// How far from its slot a simulated UAV may get before the run ends diverged.
    divergence: crate::status::DivergenceBound,
    goal_m: Vector3<f64>,
    /// Which UAVs are flown here and where their broadcasts go.
    fleet: Fleet,
    /// Flight-mode changes not yet taken by the caller.
    mode_changes: Vec<ModeChange>,
}

/// The tick counter and the rates of the loops, as dividers of the plant rate.
#[derive(Debug, Clone, Copy)]
struct Clock {
    tick: u64,
    total_ticks: u64,
    dt_s: f64,
    control_dt_s: f64,
    control_div: u64,
    inner_div: u64,
    log_div: u64,
}

impl Clock {
    fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt_s
    }

    /// This tick's plant step.
    fn plant_phase(&self) -> batch::PlantTick {
        batch::PlantTick {
            dt_s: self.dt_s,
            inner_tick: self.tick.is_multiple_of(self.inner_div),
            t_next_s: (self.tick + 1) as f64 * self.dt_s,
        }
    }
}

/// What the engine keeps for the formation controller: the graph, the simulated
/// network and what the h1 check and the summary need of the design.
#[derive(Debug, Clone)]
struct FormationRuntime {
    graph: Graph,
    network: SimNetwork<Envelope>,
    xi1: f64,
    floor: f64,
    trigger: crate::named::FlownTrigger,
    eta1_min: Option<f64>,
    q_weight: f64,
    eta1: f64,
    chosen_gains: Vec<crate::named::ChosenGain>,
    observer_input: crate::scenario::ObserverInput,
    inner_bandwidth_radps: Option<f64>,
    separation_ratio: Option<f64>,
    min_damping: Option<f64>,
    min_damping_full_loop: Option<f64>,
    hold_lead: f64,
}

impl Simulation {
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The UAVs of this simulation, in scenario order.
    pub fn uav_ids(&self) -> Vec<u32> {
        self.uavs.iter().map(|a| a.id).collect()
    }

    /// Whether this formation is large enough to step its UAVs in parallel.
    fn parallel(&self) -> bool {
        self.uavs.len() >= self.parallel_min_uavs
    }

    /// Formations of at least `n` UAVs step their plants in parallel (default 256);
    /// `usize::MAX` keeps every run sequential. Results do not depend on it.
    pub fn with_parallel_threshold(mut self, n: usize) -> Self {
        self.parallel_min_uavs = n.max(1);
        self
    }

    /// Steps the quadrotors one by one through the single-vehicle plant instead of
    /// in blocks (the reference the batched plant is held to; results are the same).
    pub fn with_single_plant(mut self) -> Self {
        self.set_single_plant(true);
        self
    }

    /// [`Self::with_single_plant`] on a running simulation, and back (results do
    /// not depend on it).
    pub fn set_single_plant(&mut self, single: bool) {
        self.single_plant = single;
    }

    /// Which SIMD kernel steps the plants (None: the single-vehicle plant).
    pub fn plant_kernel(&self) -> Option<Kernel> {
        self.batched_plant().map(BatchPlant::kernel)
    }

    /// The batched plant, when the quadrotors are stepped through it.
    fn batched_plant(&self) -> Option<&BatchPlant> {
        batch::in_use(&self.batch, self.single_plant)
    }

    pub fn time_s(&self) -> f64 {
        self.clock.time_s()
    }

    /// What the build found that did not stop the run (summary.json `warnings`).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub fn total_ticks(&self) -> u64 {
        self.clock.total_ticks
    }

    pub fn status(&self) -> Option<&RunStatus> {
        self.status.as_ref()
    }

    pub fn is_finished(&self) -> bool {
        self.status.is_some()
    }

    /// Stops the run here; the summary then says `interrupted`.
    pub fn interrupt(&mut self) {
        let t_s = self.time_s();
        self.status.get_or_insert(RunStatus::Interrupted { t_s });
    }

    /// Runs one plant tick (with whatever loops are due) and returns whether the run
    /// goes on.
    pub fn step<R: Recorder>(&mut self, recorder: &mut R) -> Result<bool, R::Error> {
        if !self.before_plants(recorder)? {
            return Ok(false);
        }
        let failure = self.step_plants(self.clock.plant_phase());
        self.after_plants(failure, recorder)
    }

    /// The tick up to the plant phase: the control phase and its log when due.
    /// False when the run is over (the final sample taken at t = duration).
    fn before_plants<R: Recorder>(&mut self, recorder: &mut R) -> Result<bool, R::Error> {
        if self.is_finished() {
            return Ok(false);
        }
        let tick = self.clock.tick;
        if tick >= self.clock.total_ticks {
            // Final sample at t = duration.
            self.control(false);
            self.flush_events(recorder)?;
            self.metrics_and_log(recorder, true)?;
            self.status = Some(RunStatus::Completed);
            return Ok(false);
        }
        if tick.is_multiple_of(self.clock.control_div) {
            let log = tick.is_multiple_of(self.clock.log_div);
            // Without rows to keep, a large formation samples its metrics and
            // judges divergence inside the control step's pass.
            let observed = self.control(!(log && recorder.wants_rows()));
            self.flush_events(recorder)?;
            if !observed {
                self.metrics_and_log(recorder, log)?;
                if self.status.is_none() {
                    self.status = self.divergence_check(self.time_s());
                }
            }
        }
        Ok(true)
    }

    /// The tick after the plant phase (whose first failure is `failure`): true
    /// geometry judged, the clock advanced, the state that ended the run logged.
    fn after_plants<R: Recorder>(
        &mut self,
        failure: Option<RunStatus>,
        recorder: &mut R,
    ) -> Result<bool, R::Error> {
        let t_next = self.clock.plant_phase().t_next_s;
        if let Some(status) = failure {
            self.status.get_or_insert(status);
        }
        if self.checks_geometry && self.status.is_none() {
            if let Some(status) = self.geometry_check(t_next) {
                self.status = Some(status);
            }
        }
        self.clock.tick += 1;
        if self.is_finished() {
            // Log the state that ended the run.
            self.metrics_and_log(recorder, true)?;
            return Ok(false);
        }
        Ok(true)
    }

    /// Runs to the end. `progress` is called with the simulated time now and then;
    /// returning `false` from it interrupts the run (status `interrupted`).
    pub fn run<R: Recorder>(
        &mut self,
        recorder: &mut R,
        mut progress: impl FnMut(f64) -> bool,
    ) -> Result<Summary, R::Error> {
        let report_every =
            (self.scenario.sim.plant_rate_hz as u64 / PROGRESS_CALLS_PER_SIMULATED_S).max(1);
        while self.step(recorder)? {
            if self.clock.tick.is_multiple_of(report_every) && !progress(self.time_s()) {
                self.interrupt();
                break;
            }
        }
        progress(self.time_s());
        Ok(self.summary())
    }

    fn flush_events<R: Recorder>(&mut self, recorder: &mut R) -> Result<(), R::Error> {
        for e in self.pending_events.drain(..) {
            recorder.event(&e)?;
        }
        Ok(())
    }
}

/// How often per simulated second [`Simulation::run`] calls its progress callback.
const PROGRESS_CALLS_PER_SIMULATED_S: u64 = 20;

/// A test formation: iris UAVs at 2 m on the y axis at `ys_m` (UAV 1 hears the
/// leader), holding those offsets around a leader hovering at `leader_z_m`, flown
/// by `kind`, 2 s, seed 7, no links.
#[cfg(test)]
pub(crate) fn hover_line(
    kind: crate::scenario::ControllerKind,
    ys_m: &[f64],
    leader_z_m: f64,
) -> Scenario {
    use crate::scenario::{ControllerSpec, SimConfig, UavSpec};
    use skein_vehicle::Preset;
    let vehicle = Preset::Iris.params();
    let mut controller = ControllerSpec::default_for(&vehicle);
    controller.kind = kind;
    let uavs = (ys_m.iter().enumerate())
        .map(|(k, &y_m)| UavSpec {
            id: k as u32 + 1,
            start_m: Vector3::new(0.0, y_m, 2.0),
            offset_m: Vector3::new(0.0, y_m, 0.0),
            start_yaw_rad: 0.0,
            leader_gain: if k == 0 { 1.0 } else { 0.0 },
        })
        .collect();
    Scenario {
        name: "engine-test".into(),
        duration_s: 2.0,
        seed: 7,
        sim: SimConfig::default(),
        vehicle_preset: Preset::Iris,
        controller,
        vehicle,
        leader: skein_traj::Trajectory::hover(Vector3::new(0.0, 0.0, leader_z_m), 0.0),
        uavs,
        disturbance: Default::default(),
        network: Default::default(),
        attack: Default::default(),
        avoidance: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{MemoryRecorder, NullRecorder};
    use crate::scenario::ControllerKind;

    /// A hovering pair on a two-way link, flown by `kind`.
    fn pair(kind: ControllerKind) -> Scenario {
        let mut scenario = hover_line(kind, &[-1.0, 1.0], 2.0);
        scenario.network.links = vec![[1, 2], [2, 1]];
        scenario
    }

    /// The step test is kept per thread by its inputs: a vehicle built after
    /// another gets its own, and one built again gets the one it had.
    #[test]
    fn a_kept_step_test_serves_only_the_vehicle_it_was_run_for() {
        use skein_vehicle::inner::{attitude_step_response, ROLL_PITCH_STEP};
        let settle = |scenario: &Scenario| {
            let sim = Simulation::new(scenario.clone()).unwrap();
            sim.summary().uavs[0].roll_pitch_settle_s
        };
        let direct = |scenario: &Scenario| {
            let s = &scenario.sim;
            attitude_step_response(
                &scenario.vehicle,
                &scenario.true_vehicle(),
                s.gravity_mps2,
                ROLL_PITCH_STEP,
                s.plant_rate_hz,
                s.inner_rate_hz,
            )
            .unwrap()
            .settle_s
        };
        let iris = pair(ControllerKind::FORMATION);
        let mut heavier = iris.clone();
        heavier.disturbance.mass_scale = 1.3;
        let first = settle(&iris);
        assert_eq!(settle(&heavier), direct(&heavier));
        assert_eq!(settle(&iris), first);
        assert_eq!(first, direct(&iris));
        assert_ne!(
            direct(&heavier),
            direct(&iris),
            "the case must tell them apart"
        );
    }

    #[test]
    fn a_tick_runs_the_control_phase_then_the_plant_phase() {
        let mut sim = Simulation::new(pair(ControllerKind::FORMATION)).unwrap();
        let mut rec = MemoryRecorder::default();
        assert!(sim.step(&mut rec).unwrap());
        // The control phase logged both UAVs at t = 0 and the first triggers went out.
        assert_eq!(rec.rows.len(), 2);
        assert_eq!(rec.rows[0].t_s, 0.0);
        assert_eq!(rec.events.len(), 2);
        assert!(rec
            .events
            .iter()
            .all(|e| e.kind == crate::MessageKind::Trigger));
        // The plant phase advanced the clock by one plant step.
        assert_eq!(sim.time_s(), sim.clock.dt_s);
    }

    #[test]
    fn every_outer_loop_runs_through_the_same_phases_to_completion() {
        for kind in [
            ControllerKind::PID,
            ControllerKind::LEADER_FOLLOWER,
            ControllerKind::FORMATION,
        ] {
            let mut sim = Simulation::new(pair(kind)).unwrap();
            let summary = sim.run(&mut NullRecorder, |_| true).unwrap();
            assert_eq!(summary.status, Outcome::Completed, "{kind:?}");
            assert_eq!(summary.plant_steps, sim.total_ticks());
            let sends = summary.formation.map_or(0, |f| f.transmissions_total);
            match kind {
                ControllerKind::PID => assert_eq!(sends, 0),
                // UAV 2 follows UAV 1, which sends every control step.
                ControllerKind::LEADER_FOLLOWER => assert!(sends > 100, "{sends}"),
                ControllerKind::FORMATION => assert!(sends > 0, "{sends}"),
                other => unreachable!("{other}"),
            }
        }
    }

    #[test]
    fn a_member_sends_into_its_outbox_and_judges_nothing_it_cannot_see() {
        let mut sim = Simulation::member(pair(ControllerKind::FORMATION), 2).unwrap();
        assert_eq!(sim.member_uav(), Some(2));
        assert_eq!(
            (sim.member_sources(), sim.member_receivers()),
            (vec![1], vec![1])
        );
        sim.step(&mut NullRecorder).unwrap();
        let out = sim.take_outbox();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.sender, 2);
        assert!(sim.take_outbox().is_empty(), "taken once");
        // The whole-formation simulation has no outbox.
        let mut whole = Simulation::new(pair(ControllerKind::FORMATION)).unwrap();
        whole.step(&mut NullRecorder).unwrap();
        assert!(whole.take_outbox().is_empty() && whole.member_uav().is_none());
    }

    #[test]
    fn an_interrupted_run_says_so_and_keeps_its_time() {
        let mut sim = Simulation::new(pair(ControllerKind::PID)).unwrap();
        let summary = sim.run(&mut NullRecorder, |t| t < 0.5).unwrap();
        assert_eq!(summary.status, Outcome::Interrupted);
        assert!(summary.simulated_s >= 0.5 && summary.simulated_s < 1.0);
    }

    /// Of a large formation's too-close starts (found on a grid) the error names
    /// the pair an every-pair scan meets first: the smallest later index, then
    /// the smallest earlier one.
    #[test]
    fn too_close_starts_in_a_large_formation_name_the_first_pair() {
        let mut ys: Vec<f64> = (0..100).map(|k| 2.0 * k as f64).collect();
        ys[70] = ys[20] + 0.1;
        ys[50] = ys[90] + 0.1;
        ys[95] = ys[10] + 0.05;
        let e = Simulation::new(hover_line(ControllerKind::PID, &ys, 2.0))
            .expect_err("refused")
            .to_string();
        assert!(e.contains("uav[70].start_m"), "{e}");
        assert!(
            e.contains("UAV 71 starts 0.100 m from UAV 21 (uav[20])"),
            "{e}"
        );
        // Far enough apart, the same formation flies.
        ys[70] = 1000.0;
        ys[50] = 1010.0;
        ys[95] = 1020.0;
        assert!(Simulation::new(hover_line(ControllerKind::PID, &ys, 2.0)).is_ok());
    }
}
