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
use skein_law::{Envelope, FlownStep, Observation};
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
            // UAV by UAV: outer loop, its own side (judged, the inner loops'
            // command), its broadcast sent. The step is used where it is made
            // (neither it nor its envelope copied out of the outer loop's frame).
            for (position, a) in self.uavs.iter_mut().enumerate() {
                if a.link.mode != VehicleMode::Auto {
                    fly_linked(&mut cx, &shared, a);
                    continue;
                }
                let others = prepare(a, sensed(position));
                let node = cx.fleet.node(position);
                step_outer_loop(&shared, a, &others, |a, out| {
                    finish_own(&cx.own(), node, a, out);
                    if let Some(msg) = &out.broadcast {
                        send_broadcast(&mut cx, node, msg);
                    }
                });
            }
        } else {
            // A large formation in two phases: 1. each UAV's outer loop and its
            // own side, in parallel; 2. in UAV order, the broadcasts sent and the
            // vehicle links' commands. Each UAV's own side touches only itself and
            // what no send changes (the attack's schedule, the radios' silences),
            // so the results are those of UAV by UAV. The buffer is the last
            // step's (no allocation per step).
            use rayon::prelude::*;
            let pending = &mut self.pending_sends;
            let (own, fleet) = (cx.own(), &*cx.fleet);
            pending.clear();
            pending.par_extend((self.uavs.par_iter_mut().enumerate()).filter_map(
                |(position, a)| {
                    if a.link.mode != VehicleMode::Auto {
                        return Some((position, None));
                    }
                    let others = prepare(a, sensed(position));
                    let node = fleet.node(position);
                    step_outer_loop(&shared, a, &others, |a, out| {
                        finish_own(&own, node, a, out);
                        out.broadcast.map(|msg| (position, Some(msg)))
                    })
                },
            ));
            for (position, msg) in pending.iter() {
                match msg {
                    Some(msg) => {
                        let node = cx.fleet.node(*position);
                        send_broadcast(&mut cx, node, msg);
                    }
                    None => fly_linked(&mut cx, &shared, &mut self.uavs[*position]),
                }
            }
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
