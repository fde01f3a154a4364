//! The control phase: messages delivered, positions sensed, one
//! [`FlownLaw::step`](skein_law::FlownLaw::step) per UAV (or its vehicle link's command), broadcasts sent, the
//! inner loops' setpoints set; then the judges run.

use super::autopilot::linked_command;
use super::member::Fleet;
use super::uav::{each_uav, Uav};
use super::{FormationRuntime, Simulation};
use crate::proximity::neighbour_lists;
use crate::record::EventRow;
use crate::vehicle_link::{ModeChange, VehicleMode};
use nalgebra::Vector3;
use skein_avoid::{AvoidanceMethod, Kinematics, ObstacleMap};
use skein_law::{FlownStep, Observation};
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
    /// Outer loop of every UAV at the current time.
    pub(super) fn control(&mut self) {
        let t = self.time_s();
        let leader = self.scenario.leader.sample(t);
        let leader_ahead = self.scenario.leader.sample(t + self.feedforward_lead_s);
        self.deliver_arrivals(t);
        // Each UAV's sensor draws from its own generator.
        let parallel = self.parallel();
        each_uav(&mut self.uavs, parallel, |a| {
            a.measured_position_m = a.disturbances.measure(a.airframe.position());
        });
        // None without avoidance (or alone): nothing sensed, nothing allocated.
        let sensing = self.sense_others();
        let sensed = |position: usize| -> &[usize] {
            sensing.as_ref().map_or(&[], |(_, lists)| &lists[position])
        };
        let shared = OuterContext {
            t_s: t,
            dt_s: self.clock.control_dt_s,
            leader,
            leader_ahead,
            map: &self.map,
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
        let dt = cx.dt_s;
        // One UAV's outer loop reads only its own UAV and the shared context, and
        // nothing it sends is delivered before the next control step; its inner
        // loops' side of the command touches only itself.
        // Before the law's step of a UAV in Auto (a vehicle link flies the
        // others): its slot, and what it senses of the others.
        let prepare = |a: &mut Uav, sensed_here: &[usize]| {
            let others: Vec<Kinematics> = match &sensing {
                Some((kin, _)) => sensed_here.iter().map(|&j| kin[j]).collect(),
                None => Vec::new(),
            };
            prepare_uav(&shared, a);
            others
        };
        if !parallel {
            // UAV by UAV: outer loop, what is judged and sent, the inner loops' side.
            // The step is used where it is made (neither it nor its envelope
            // copied out of the outer loop's frame).
            for (position, a) in self.uavs.iter_mut().enumerate() {
                let v = if a.link.mode == VehicleMode::Auto {
                    let others = prepare(a, sensed(position));
                    step_outer_loop(&shared, a, &others, |a, out| {
                        finish_control(&mut cx, &shared, position, a, Some(out))
                    })
                } else {
                    finish_control(&mut cx, &shared, position, a, None)
                };
                a.apply_command(dt, &v);
            }
        } else {
            // A large formation in three phases: 1. the outer loops in parallel;
            // 2. in UAV order, judges, broadcasts sent, vehicle links' commands;
            // 3. the inner loops' side in parallel. The same results as UAV by UAV.
            // The buffers are the last step's (no allocation per step).
            use rayon::prelude::*;
            let steps = &mut self.parallel_steps;
            (self.uavs.par_iter_mut().enumerate())
                .map(|(position, a)| {
                    (a.link.mode == VehicleMode::Auto).then(|| {
                        let others = prepare(a, sensed(position));
                        step_outer_loop(&shared, a, &others, |_, out| *out)
                    })
                })
                .collect_into_vec(&mut steps.outer);
            steps.velocities.clear();
            steps
                .velocities
                .extend((self.uavs.iter_mut().zip(&steps.outer).enumerate()).map(
                    |(position, (a, out))| {
                        finish_control(&mut cx, &shared, position, a, out.as_ref())
                    },
                ));
            (self.uavs.par_iter_mut().zip(&steps.velocities))
                .for_each(|(a, v)| a.apply_command(dt, v));
        }
        self.check_h1();
        self.check_reachability(t);
        self.check_law_faults(t);
    }

    /// A law that failed ends the run, naming the UAV and why.
    fn check_law_faults(&mut self, t_s: f64) {
        if self.status.is_some() {
            return;
        }
        let fault = |a: &Uav| a.outer.fault().map(|f| (a.id, f));
        let first = if self.parallel() {
            use rayon::prelude::*;
            self.uavs.par_iter().find_map_first(fault)
        } else {
            self.uavs.iter().find_map(fault)
        };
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

    /// What each avoider senses of the others: measured positions and velocities
    /// of the UAVs within its range (on-board relative sensing, not the network).
    /// None where nothing is sensed (no avoidance, or one UAV).
    fn sense_others(&self) -> Option<(Vec<Kinematics>, Vec<Vec<usize>>)> {
        let avoid = self.scenario.avoidance.config;
        if avoid.method == AvoidanceMethod::None || self.uavs.len() <= 1 {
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

/// The rest of one UAV's control step, given its outer loop's output (None: a
/// vehicle link flies it): what is judged and sent. Returns the velocity estimate
/// its inner loop is to use.
fn finish_control(
    cx: &mut ControlContext<'_>,
    shared: &OuterContext<'_>,
    position: usize,
    a: &mut Uav,
    out: Option<&FlownStep>,
) -> Vector3<f64> {
    let (t, dt) = (cx.t_s, cx.dt_s);
    match out {
        Some(out) => {
            let node = cx.fleet.node(position);
            record_outer_output(cx, a, node, out);
            if let Some(accel) = a.policy_accel_mps2 {
                a.command.accel_mps2 =
                    super::link::level_on_the_ground(accel, a.airframe.position().z);
            }
            out.velocity_estimate_mps
                .expect("filled in by step_outer_loop")
        }
        None => {
            // A vehicle link flies it: offboard setpoints, hold or land, on the
            // autopilot's navigation solution.
            prepare_uav(shared, a);
            let (accel, yaw) = linked_command(a, t, dt, cx.vertical_limit_mps2, cx.mode_changes);
            a.command.accel_mps2 = accel;
            a.command.yaw_rad = yaw;
            a.airframe.velocity()
        }
    }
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

/// What the engine makes of an outer loop's step: the judged metrics, and its
/// broadcast sent.
fn record_outer_output(cx: &mut ControlContext<'_>, a: &mut Uav, node: usize, out: &FlownStep) {
    let (t, dt) = (cx.t_s, cx.dt_s);
    if out.absent {
        a.metrics.on_absent(dt);
    } else {
        a.triggered_now = out.triggered;
        super::judge::judge_detection(a, cx.formation.as_deref(), node, t, dt);
    }
    if out.triggered {
        a.metrics.on_trigger(t);
    }
    if let (Some(msg), Some(f)) = (&out.broadcast, cx.formation.as_deref_mut()) {
        a.metrics.on_transmission();
        a.energy.add_sent(msg.air_bytes());
        cx.fleet.send(f, cx.pending_events, t, node, msg);
    }
}
