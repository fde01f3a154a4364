//! The outer loop of one UAV as one interface: what it is given each control step
//! ([`OuterInput`]), what it returns ([`OuterOutput`]) and the [`OuterLoop`] trait
//! the conventional position controller ([`PidLoop`]), the leader–follower baseline
//! ([`LeaderFollowerLoop`](crate::leader_follower::LeaderFollowerLoop)) and the
//! distributed formation agent ([`FormationAgent`](crate::agent::FormationAgent),
//! its implementation in [`crate::laws`]) implement. The simulator, the
//! distributed runtime and the MAVLink bridge call [`OuterLoop::step`] without
//! knowing which law flies the UAV. Pure: no clocks, no I/O.

use crate::message::StateMessage;
use nalgebra::{Vector3, Vector6};
use skein_traj::ReferenceSample;
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::position::PositionPid;

/// What an outer loop is given at one control step.
#[derive(Debug, Clone, Copy)]
pub struct OuterInput<'a> {
    pub t_s: f64,
    pub dt_s: f64,
    /// The position measurement as the controller gets it (noisy, maybe delayed).
    pub measured_position_m: Vector3<f64>,
    /// This UAV's own slot: the leader's pre-planned state moved by its offset.
    pub slot: &'a ReferenceSample,
    /// The leader's pre-planned state now.
    pub leader: &'a ReferenceSample,
    /// The leader's planned acceleration one inner-loop lag ahead, for the
    /// feed-forward (so that the realised acceleration is on time).
    pub leader_accel_ahead_mps2: Vector3<f64>,
    /// Scripted departure under way: land at this spot and stay out of the
    /// formation. Only the formation agent departs; the other laws fly on.
    pub landing_spot_m: Option<Vector3<f64>>,
}

/// What an outer loop returns from one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OuterOutput {
    /// The world-frame acceleration command for the inner loop.
    pub accel_cmd_mps2: Vector3<f64>,
    /// The velocity the inner loop's drag feed-forward and mass estimate use.
    pub velocity_estimate_mps: Vector3<f64>,
    /// Whether the law updated its held control (a trigger instant).
    pub triggered: bool,
    /// The message to broadcast to this UAV's receivers, if any.
    pub broadcast: Option<StateMessage>,
    /// The UAV is out of the formation this step (a departure).
    pub absent: bool,
}

/// The command shaper an outer loop passes its nominal command through before it
/// applies it (collision avoidance): `shape(target_m, nominal_mps2)` returns the
/// command to fly. The identity when the UAV has no avoider.
pub type Shaper<'s> = dyn FnMut(&Vector3<f64>, &Vector3<f64>) -> Vector3<f64> + 's;

/// The shaper of a UAV without an avoider.
pub fn no_shaping(_target_m: &Vector3<f64>, nominal_mps2: &Vector3<f64>) -> Vector3<f64> {
    *nominal_mps2
}

/// What the engine's h1 oracle reads of an event-triggered law: its current δ̂ and
/// the z it holds since its last trigger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventState {
    pub delta_hat: Vector6<f64>,
    pub held_z: Vector6<f64>,
}

/// One UAV's outer loop.
pub trait OuterLoop {
    /// One control step: the command for the inner loop, and what to send.
    fn step(&mut self, input: &OuterInput<'_>, shape: &mut Shaper<'_>) -> OuterOutput;

    /// A message delivered from an in-neighbour (ignored by laws that do not listen).
    fn receive(&mut self, _msg: &StateMessage) {}

    /// The law's own velocity estimate, for a real vehicle's link (`None`: the law
    /// keeps none worth sending; the vehicle's navigation solution is used).
    fn velocity_estimate(&self) -> Option<Vector3<f64>> {
        None
    }

    /// Eq 11's τ as the UAV sees it: whether it considers itself cut off.
    fn is_denied(&self) -> bool {
        false
    }

    /// Whether the UAV has lost its way to the leader and holds its position.
    fn has_lost_leader(&self) -> bool {
        false
    }

    /// The event-triggering state, for laws that trigger on h1.
    fn event_state(&self) -> Option<EventState> {
        None
    }

    /// The newest message received from each in-neighbour, in the order of its
    /// neighbour list (empty for laws that do not listen).
    fn latest_received(&self) -> Vec<StateMessage> {
        Vec::new()
    }
}

/// The conventional position controller: an extended-state observer on the measured
/// position and a cascaded PID on its estimate, tracking the UAV's slot.
#[derive(Debug, Clone)]
pub struct PidLoop {
    pub pid: PositionPid,
    pub observer: ExtendedStateObserver,
}

impl PidLoop {
    pub fn new(pid: PositionPid, observer: ExtendedStateObserver) -> Self {
        Self { pid, observer }
    }
}

impl OuterLoop for PidLoop {
    fn step(&mut self, input: &OuterInput<'_>, shape: &mut Shaper<'_>) -> OuterOutput {
        let est = self.observer.correct(&input.measured_position_m);
        let nominal = self
            .pid
            .update(input.dt_s, &est.position_m, &est.velocity_mps, input.slot);
        let accel = shape(&input.slot.position_m, &nominal);
        self.observer.predict(&accel);
        OuterOutput {
            accel_cmd_mps2: accel,
            velocity_estimate_mps: est.velocity_mps,
            triggered: false,
            broadcast: None,
            absent: false,
        }
    }
}

/// Descent to `spot_m` for a departing or landing UAV: a position hold in x and y
/// and a descent at no more than [`LANDING_MAX_DESCENT_MPS`], within
/// [`LANDING_MAX_ACCEL_MPS2`] (a gentle manoeuvre any preset can fly).
pub fn landing_command(
    measured_m: &Vector3<f64>,
    velocity_mps: &Vector3<f64>,
    spot_m: &Vector3<f64>,
) -> Vector3<f64> {
    let e = spot_m - measured_m;
    let v_target = Vector3::new(
        LANDING_POSITION_GAIN_PER_S * e.x,
        LANDING_POSITION_GAIN_PER_S * e.y,
        (LANDING_POSITION_GAIN_PER_S * e.z)
            .clamp(-LANDING_MAX_DESCENT_MPS, LANDING_MAX_DESCENT_MPS),
    );
    skein_vehicle::position::saturate_accel(
        (v_target - velocity_mps) * LANDING_VELOCITY_GAIN_PER_S,
        LANDING_MAX_ACCEL_MPS2,
        LANDING_MAX_ACCEL_MPS2,
    )
}

/// Landing: position error to velocity target (1/s), one time constant of 1 s, well
/// inside every preset's inner-loop bandwidth.
pub const LANDING_POSITION_GAIN_PER_S: f64 = 1.0;
/// Landing: velocity error to acceleration (1/s); twice the position gain gives a
/// critically damped cascade (ζ ≈ 0.7 with the inner lag).
pub const LANDING_VELOCITY_GAIN_PER_S: f64 = 2.0;
/// Landing: the fastest climb or descent (m/s); slow enough to touch down below
/// every preset's gear rating.
pub const LANDING_MAX_DESCENT_MPS: f64 = 1.0;
/// Landing: the largest acceleration per axis group (m/s²), within every preset's
/// envelope.
pub const LANDING_MAX_ACCEL_MPS2: f64 = 3.0;

#[cfg(test)]
mod tests {
    use super::*;
    use skein_vehicle::position::PositionPidGains;

    fn pid_loop(start_m: Vector3<f64>) -> PidLoop {
        let observer = ExtendedStateObserver::new(0.01, 20.0, start_m).unwrap();
        PidLoop::new(
            PositionPid::new(PositionPidGains::for_inner_bandwidth(20.0), 8.0, 8.0),
            observer,
        )
    }

    fn input<'a>(slot: &'a ReferenceSample, measured_m: Vector3<f64>) -> OuterInput<'a> {
        OuterInput {
            t_s: 0.0,
            dt_s: 0.01,
            measured_position_m: measured_m,
            slot,
            leader: slot,
            leader_accel_ahead_mps2: Vector3::zeros(),
            landing_spot_m: None,
        }
    }

    #[test]
    fn the_pid_loop_pulls_towards_its_slot_and_sends_nothing() {
        let slot = ReferenceSample {
            position_m: Vector3::new(1.0, 0.0, 2.0),
            ..ReferenceSample::default()
        };
        let mut law = pid_loop(Vector3::new(0.0, 0.0, 2.0));
        let out = law.step(&input(&slot, Vector3::new(0.0, 0.0, 2.0)), &mut no_shaping);
        assert!(out.accel_cmd_mps2.x > 0.0, "{out:?}");
        assert!(out.broadcast.is_none() && !out.triggered && !out.absent);
        assert!(law.velocity_estimate().is_none() && !law.is_denied());
    }

    #[test]
    fn the_shaper_decides_what_the_pid_loop_flies_and_sees_the_slot() {
        let slot = ReferenceSample {
            position_m: Vector3::new(1.0, 2.0, 3.0),
            ..ReferenceSample::default()
        };
        let mut law = pid_loop(Vector3::new(0.0, 0.0, 3.0));
        let mut seen = None;
        let out = law.step(
            &input(&slot, Vector3::new(0.0, 0.0, 3.0)),
            &mut |target, _nominal| {
                seen = Some(*target);
                Vector3::new(0.0, 0.0, -1.0)
            },
        );
        assert_eq!(seen, Some(slot.position_m));
        assert_eq!(out.accel_cmd_mps2, Vector3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn landing_descends_no_faster_than_its_limit_and_holds_x_and_y() {
        let high = Vector3::new(0.0, 0.0, 10.0);
        let spot = Vector3::zeros();
        // Already descending at the limit: no more downward push.
        let a = landing_command(
            &high,
            &Vector3::new(0.0, 0.0, -LANDING_MAX_DESCENT_MPS),
            &spot,
        );
        assert!(a.norm() < 1e-12, "{a}");
        // Off the spot in x: pushed back, within the envelope.
        let a = landing_command(&Vector3::new(5.0, 0.0, 0.0), &Vector3::zeros(), &spot);
        assert!(a.x < 0.0 && a.x >= -LANDING_MAX_ACCEL_MPS2, "{a}");
    }
}
