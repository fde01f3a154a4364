//! The control phase: messages delivered, positions sensed, one
//! [`FlownLaw::step`](skein_law::FlownLaw::step) per UAV (or its vehicle link's command), broadcasts sent, the
//! inner loops' setpoints set; then the judges run.

use super::autopilot::linked_command;
use super::judge::{is_diverged, update_divergence_judging};
use super::member::Fleet;
use super::report::{observe_uav, ObserveContext};
use super::uav::{each_uav, Uav};
use super::{FormationRuntime, Simulation};
use crate::proximity::neighbour_lists;
use crate::record::EventRow;
use crate::vehicle_link::{ModeChange, VehicleMode};
use nalgebra::Vector3;
use skein_avoid::{AvoidanceMethod, Kinematics, ObstacleMap};
use skein_law::{Envelope, EventState, FlownStep, Observation};
use skein_traj::ReferenceSample;

/// What every UAV's outer loop reads at a control step (shared, read-only: the
/// outer loops of a large formation run in parallel on it).
struct OuterContext<'a> {
    t_s: f64,
    dt_s: f64,
    leader: ReferenceSample,
    leader_ahead: ReferenceSample,
    map: &'a ObstacleMap,
}

/// Everything one UAV's control step reads or writes besides the UAV itself and
/// its outer loop's step.
struct ControlContext<'a> {
    t_s: f64,
    dt_s: f64,
    vertical_limit_mps2: f64,
    formation: Option<&'a mut FormationRuntime>,
    fleet: &'a mut Fleet,
    pending_events: &'a mut Vec<EventRow>,
    mode_changes: &'a mut Vec<ModeChange>,
}

impl Simulation {
    /// Outer loop of every UAV at the current time. With `observe`, a large
    /// formation (one stepped in parallel) also takes the step's metric samples
    /// and judges divergence in the same pass over its UAVs, while each UAV's
    /// memory is in the cache, and true is returned: the caller then neither
    /// samples the metrics ([`Self::metrics_and_log`], no rows) nor runs
    /// [`Self::divergence_check`]. Same results as the separate passes: what a
    /// UAV's sample and its judges read and write is its own, and its own side
    /// of the step is done by then (tests
    /// `parallel_and_batched_stepping_give_the_same_run_as_sequential_single`,
    /// `a_large_formation_s_judges_in_its_control_pass_match_the_sequential_ones`).
    pub(super) fn control(&mut self, observe: bool) -> bool {
        let t = self.time_s();
        let leader = self.scenario.leader.sample(t);
        let leader_ahead = self.scenario.leader.sample(t + self.feedforward_lead_s);
        self.deliver_arrivals(t);
        // Each UAV's sensor draws from its own generator. A large formation
        // whose UAVs sense nothing of each other measures in its step's pass.
        let parallel = self.parallel();
        let measure_in_pass = parallel && !self.senses_others();
        if !measure_in_pass {
            each_uav(&mut self.uavs, parallel, measure);
        }
        let observing = (parallel && observe).then(|| {
            ObserveContext::at(
                &self.scenario,
                self.formation.as_ref(),
                self.goal_m,
                t,
                false,
            )
        });
        let inputs = StepInputs {
            shared: OuterContext {
                t_s: t,
                dt_s: self.clock.control_dt_s,
                leader,
                leader_ahead,
                map: &self.map,
            },
            // None without avoidance (or alone): nothing sensed, nothing allocated.
            sensing: self.sense_others(),
        };
        let mut cx = ControlContext {
            t_s: t,
            dt_s: self.clock.control_dt_s,
            vertical_limit_mps2: super::build::VERTICAL_ACCEL_LIMIT_G
                * self.scenario.sim.gravity_mps2,
            formation: self.formation.as_mut(),
            fleet: &mut self.fleet,
            pending_events: &mut self.pending_events,
            mode_changes: &mut self.mode_changes,
        };
        if !parallel {
            control_in_order(&mut self.uavs, &inputs, &mut cx);
            self.check_h1(false);
            self.check_reachability(t);
            if self.status.is_none() {
                let first_fault = self.uavs.iter().position(|a| a.outer.fault().is_some());
                self.check_law_faults(t, first_fault);
            }
            return false;
        }
        let pass = ParallelPass {
            inputs: &inputs,
            measure: measure_in_pass,
            observing: observing.as_ref(),
            divergence_bound_m: self.divergence.bound_m(),
        };
        let found = pass.run(
            &mut self.uavs,
            &mut self.h1_states,
            &mut self.pending_sends,
            &mut cx,
        );
        let observed = observing.is_some();
        self.check_h1(true);
        self.check_reachability(t);
        self.check_law_faults(t, found.first_fault);
        if let (Some(index), None) = (found.first_diverged, &self.status) {
            self.status = Some(self.diverged_status(index, t));
        }
        observed
    }

    /// A law that failed ends the run, naming the UAV and why: the first one,
    /// at index `first` (None: no law failed).
    fn check_law_faults(&mut self, t_s: f64, first: Option<usize>) {
        if self.status.is_some() {
            return;
        }
        let first = first.and_then(|i| {
            let a = &self.uavs[i];
            a.outer.fault().map(|f| (a.id, f))
        });
        if let Some((uav, reason)) = first {
            self.status = Some(crate::status::RunStatus::LawFailed { uav, t_s, reason });
        }
    }

    /// Messages the simulated network delivers now, to the UAVs flown here.
    fn deliver_arrivals(&mut self, t_s: f64) {
        let Some(f) = self.formation.as_mut() else {
            return;
        };
        for (to, msg) in f.network.arrivals(t_s) {
            let Some(position) = self.fleet.position_of(to) else {
                continue;
            };
            let a = &mut self.uavs[position];
            a.energy.add_received(msg.air_bytes());
            // A payload that is not the law's message is dropped (and counted).
            if a.outer.receive(&msg).is_err() {
                a.metrics.on_undecodable();
            }
        }
    }

    /// Whether a UAV's avoider senses the others (avoidance on, more than one).
    fn senses_others(&self) -> bool {
        self.scenario.avoidance.config.method != AvoidanceMethod::None && self.uavs.len() > 1
    }

    /// What each avoider senses of the others: measured positions and velocities
    /// of the UAVs within its range (on-board relative sensing, not the network).
    /// None where nothing is sensed (no avoidance, or one UAV).
    fn sense_others(&self) -> Option<(Vec<Kinematics>, Vec<Vec<usize>>)> {
        if !self.senses_others() {
            return None;
        }
        let kin: Vec<Kinematics> = self
            .uavs
            .iter()
            .map(|a| Kinematics {
                position_m: a.measured_position_m,
                velocity_mps: a.airframe.velocity(),
            })
            .collect();
        let vmax = kin
            .iter()
            .map(|k| k.velocity_mps.norm())
            .fold(0.0, f64::max);
        // As far as any avoider looks for another UAV.
        // Two UAVs head-on at the fastest speed seen close at twice it, and both brake.
        let range = self.uavs[0]
            .avoider
            .as_ref()
            .map_or(0.0, |av| av.reach_m(2.0 * vmax, HEAD_ON_BRAKERS));
        let positions: Vec<Vector3<f64>> = kin.iter().map(|k| k.position_m).collect();
        let lists = neighbour_lists(&positions, 2.0 * self.body_radius_m + range);
        Some((kin, lists))
    }
}

/// A UAV's position measurement, from its own generator.
#[inline]
fn measure(a: &mut Uav) {
    a.measured_position_m = a.disturbances.measure(a.airframe.position());
}

/// What every UAV's step reads besides its own: the shared context, and what
/// each UAV senses of the others.
struct StepInputs<'a> {
    shared: OuterContext<'a>,
    sensing: Option<(Vec<Kinematics>, Vec<Vec<usize>>)>,
}

impl StepInputs<'_> {
    /// Before the law's step of a UAV in Auto (a vehicle link flies the
    /// others): its slot, and what it senses of the others.
    fn prepare(&self, a: &mut Uav, position: usize) -> Vec<Kinematics> {
        let others: Vec<Kinematics> = match &self.sensing {
            Some((kin, lists)) => lists[position].iter().map(|&j| kin[j]).collect(),
            None => Vec::new(),
        };
        prepare_uav(&self.shared, a);
        others
    }
}

/// UAV by UAV: outer loop, its own side (judged, the inner loops' command), its
/// broadcast sent. The step is used where it is made (neither it nor its
/// envelope copied out of the outer loop's frame). One UAV's outer loop reads
/// only its own UAV and the shared context, and nothing it sends is delivered
/// before the next control step; its inner loops' side of the command touches
/// only itself. (One caller; inlined there, as it was before it was split
/// out: 0.4 % of a campaign's instructions.)
#[inline(always)]
fn control_in_order(uavs: &mut [Uav], inputs: &StepInputs<'_>, cx: &mut ControlContext<'_>) {
    for (position, a) in uavs.iter_mut().enumerate() {
        if a.link.mode != VehicleMode::Auto {
            fly_linked(cx, &inputs.shared, a);
            continue;
        }
        let others = inputs.prepare(a, position);
        let node = cx.fleet.node(position);
        step_outer_loop(&inputs.shared, a, &others, |a, out| {
            finish_own(&cx.own(), node, a, out);
            if let Some(msg) = &out.broadcast {
                send_broadcast(cx, node, msg);
            }
        });
    }
}

/// A large formation's control step in two phases: 1. each UAV's outer loop, its
/// own side and its judges, in parallel; 2. in UAV order, the broadcasts sent
/// and the vehicle links' commands (and those UAVs' judges). Each UAV's own side
/// touches only itself and what no send changes (the attack's schedule, the
/// radios' silences), so the results are those of UAV by UAV. The buffers are
/// the last step's (no allocation per step).
struct ParallelPass<'a> {
    inputs: &'a StepInputs<'a>,
    /// Each UAV's position measurement taken in the pass (nothing sensed of
    /// the others needs them all first).
    measure: bool,
    /// The metric sample taken in the pass, and divergence judged.
    observing: Option<&'a ObserveContext<'a>>,
    divergence_bound_m: f64,
}

/// The first UAV (by index) whose law failed, and the first that diverged.
struct Found {
    first_fault: Option<usize>,
    first_diverged: Option<usize>,
}

impl ParallelPass<'_> {
    fn run(
        &self,
        uavs: &mut [Uav],
        h1_states: &mut Vec<Option<EventState>>,
        pending: &mut Vec<(usize, Option<Envelope>)>,
        cx: &mut ControlContext<'_>,
    ) -> Found {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
        // Each UAV's judges after its own side (and after its vehicle link's
        // command): its law's event state for the h1 check, its law's fault,
        // and with `observing` its metric sample and divergence. The first
        // UAV of a fault or a divergence is the least index found.
        let (first_fault, first_diverged) =
            (AtomicUsize::new(usize::MAX), AtomicUsize::new(usize::MAX));
        let settle = |position: usize, a: &mut Uav, h1: &mut Option<EventState>| {
            *h1 = a.outer.event_state();
            if a.outer.fault().is_some() {
                first_fault.fetch_min(position, Relaxed);
            }
            if let Some(ocx) = self.observing {
                observe_uav(ocx, a);
                update_divergence_judging(a);
                if is_diverged(a, self.divergence_bound_m) {
                    first_diverged.fetch_min(position, Relaxed);
                }
            }
        };
        let shared = &self.inputs.shared;
        let (own, fleet) = (cx.own(), &*cx.fleet);
        // One UAV's phase 1: Some for what phase 2 does for it.
        let step = |position: usize, a: &mut Uav, h1: &mut Option<EventState>| {
            if self.measure {
                measure(a);
            }
            if a.link.mode != VehicleMode::Auto {
                return Some((position, None));
            }
            let others = self.inputs.prepare(a, position);
            let node = fleet.node(position);
            step_outer_loop(shared, a, &others, |a, out| {
                finish_own(&own, node, a, out);
                settle(position, a, h1);
                out.broadcast.map(|msg| (position, Some(msg)))
            })
        };
        h1_states.resize(uavs.len(), None);
        pending.clear();
        // In runs of UAVs, each asking for the next one's memory first.
        pending.par_extend(
            (uavs.par_chunks_mut(PASS_RUN))
                .zip(h1_states.par_chunks_mut(PASS_RUN))
                .enumerate()
                .flat_map_iter(|(run, (uavs, h1))| {
                    let mut k = 0;
                    std::iter::from_fn(move || {
                        while k < uavs.len() {
                            if let Some(next) = uavs.get(k + 1) {
                                next.prefetch_control_step();
                            }
                            let done = step(run * PASS_RUN + k, &mut uavs[k], &mut h1[k]);
                            k += 1;
                            if done.is_some() {
                                return done;
                            }
                        }
                        None
                    })
                }),
        );
        for (position, msg) in pending.iter() {
            match msg {
                Some(msg) => {
                    let node = cx.fleet.node(*position);
                    send_broadcast(cx, node, msg);
                }
                None => {
                    let a = &mut uavs[*position];
                    fly_linked(cx, shared, a);
                    settle(*position, a, &mut h1_states[*position]);
                }
            }
        }
        let found = |first: AtomicUsize| Some(first.into_inner()).filter(|&i| i != usize::MAX);
        Found {
            first_fault: found(first_fault),
            first_diverged: found(first_diverged),
        }
    }
}

/// A large formation's control pass takes its UAVs in runs of this many, in
/// order within a run (each UAV's memory asked for while the one before it
/// computes); the runs go to the threads.
const PASS_RUN: usize = 64;

/// A head-on pair: both vehicles brake for each other.
const HEAD_ON_BRAKERS: f64 = 2.0;

/// The start of one UAV's control step: its slot now.
fn prepare_uav(cx: &OuterContext<'_>, a: &mut Uav) {
    a.reference = ReferenceSample {
        position_m: cx.leader.position_m + a.offset_m,
        ..cx.leader
    };
    a.triggered_now = false;
    a.command.yaw_rad = a.reference.yaw_rad;
}

/// What one UAV's own side of a control step reads besides the UAV: nothing a
/// send changes (see [`send_broadcast`]), so that the own sides of a large
/// formation run in parallel.
struct OwnContext<'a> {
    t_s: f64,
    dt_s: f64,
    formation: Option<&'a FormationRuntime>,
}

impl ControlContext<'_> {
    fn own(&self) -> OwnContext<'_> {
        OwnContext {
            t_s: self.t_s,
            dt_s: self.dt_s,
            formation: self.formation.as_deref(),
        }
    }
}

/// The rest of one UAV's control step, given its outer loop's output, except
/// its broadcast: what is judged, and the inner loops' side of the command with
/// the velocity estimate the law used.
fn finish_own(cx: &OwnContext<'_>, node: usize, a: &mut Uav, out: &FlownStep) {
    let (t, dt) = (cx.t_s, cx.dt_s);
    if out.absent {
        a.metrics.on_absent(dt);
    } else {
        a.triggered_now = out.triggered;
        super::judge::judge_detection(a, cx.formation, node, t, dt);
    }
    if out.triggered {
        a.metrics.on_trigger(t);
    }
    if let (Some(msg), Some(_)) = (&out.broadcast, cx.formation) {
        a.metrics.on_transmission();
        a.energy.add_sent(msg.air_bytes());
    }
    if let Some(accel) = a.policy_accel_mps2 {
        a.command.accel_mps2 = super::link::level_on_the_ground(accel, a.airframe.position().z);
    }
    let v = out
        .velocity_estimate_mps
        .expect("filled in by step_outer_loop");
    a.apply_command(dt, &v);
}

/// A broadcast of the UAV at `node` sent on the formation's network (none
/// without a formation). Sends go in UAV order: the network's random draws are
/// taken in it.
fn send_broadcast(cx: &mut ControlContext<'_>, node: usize, msg: &Envelope) {
    if let Some(f) = cx.formation.as_deref_mut() {
        cx.fleet.send(f, cx.pending_events, cx.t_s, node, msg);
    }
}

/// The control step of a UAV a vehicle link flies: offboard setpoints, hold or
/// land, on the autopilot's navigation solution; then the inner loops' side.
fn fly_linked(cx: &mut ControlContext<'_>, shared: &OuterContext<'_>, a: &mut Uav) {
    let (t, dt) = (cx.t_s, cx.dt_s);
    prepare_uav(shared, a);
    let (accel, yaw) = linked_command(a, t, dt, cx.vertical_limit_mps2, cx.mode_changes);
    a.command.accel_mps2 = accel;
    a.command.yaw_rad = yaw;
    let v = a.airframe.velocity();
    a.apply_command(dt, &v);
}

/// The scenario's outer loop of `a`, its command shaped by its avoider, the step
/// handed to `then` (with the UAV) in this frame: a step is a few hundred bytes
/// with its envelope, and returning it would copy it. The avoider
/// flies on the vehicle's navigation solution (the measured position; the velocity
/// an autopilot's estimator provides, here the true one), not on the outer loop's
/// observer, whose model lags the realised acceleration in hard manoeuvres.
fn step_outer_loop<R>(
    cx: &OuterContext<'_>,
    a: &mut Uav,
    others: &[Kinematics],
    then: impl FnOnce(&mut Uav, &FlownStep) -> R,
) -> R {
    let (t, dt) = (cx.t_s, cx.dt_s);
    let nav = Kinematics {
        position_m: a.measured_position_m,
        velocity_mps: a.airframe.velocity(),
    };
    // The UAV's own estimate, for a law without an observer of its own.
    let (position_estimate_m, velocity_estimate_mps, disturbance_estimate_mps2) =
        match a.estimate.as_mut() {
            Some(own) => {
                let e = own.observer.correct(&a.measured_position_m);
                (e.position_m, e.velocity_mps, e.disturbance_mps2)
            }
            None => (
                a.measured_position_m,
                a.outer.velocity_estimate().unwrap_or_else(Vector3::zeros),
                Vector3::zeros(),
            ),
        };
    let input = Observation {
        uav_id: a.id,
        t_s: t,
        dt_s: dt,
        measured_position_m: a.measured_position_m,
        position_estimate_m,
        velocity_estimate_mps,
        disturbance_estimate_mps2,
        slot: &a.reference,
        leader: &cx.leader,
        leader_accel_ahead_mps2: cx.leader_ahead.accel_mps2,
        landing_spot_m: a.departure.landing_spot(t, a.airframe.position()),
    };
    let (avoider, track, map) = (&mut a.avoider, &mut a.track, cx.map);
    let mut shape = |target_m: &Vector3<f64>, nominal_mps2: &Vector3<f64>| match avoider {
        Some(av) => {
            let r = av.command(t, &nav, target_m, nominal_mps2, others, map);
            track.on_step(t, dt, &r);
            r.accel_mps2
        }
        None => *nominal_mps2,
    };
    let mut out = a.outer.step(&input, &mut shape);
    if let Some(own) = a.estimate.as_mut() {
        own.predict(&out.accel_cmd_mps2);
    }
    out.velocity_estimate_mps = Some(out.velocity_estimate_mps.unwrap_or(velocity_estimate_mps));
    a.command.accel_mps2 = out.accel_cmd_mps2;
    then(a, &out)
}
