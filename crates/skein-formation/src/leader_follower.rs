//! The conventional leader–follower scheme, the "traditional" baseline of §3.2.3:
//! every follower tracks its own slot moved by the deviation of the UAV it follows
//! from that UAV's slot, with a position PID on an extended-state observer; a UAV
//! that somebody follows sends its state every control step. Pure.

use crate::message::{MessageKind, StateMessage};
use crate::outer::PidLoop;
use nalgebra::Vector3;
use skein_law::{Avoid, Law, Observation, Outgoing, Received, Step};
use skein_traj::ReferenceSample;

/// One UAV's leader–follower law.
#[derive(Debug, Clone)]
pub struct LeaderFollowerLoop {
    position: PidLoop,
    id: u32,
    /// The UAV followed (`None`: the leader's pre-planned state).
    parent_id: Option<u32>,
    /// The newest message of the parent.
    latest: Option<StateMessage>,
    seq: u64,
    /// Someone follows this UAV: it sends its state every control step.
    sends: bool,
}

impl LeaderFollowerLoop {
    /// UAV `id` following `parent_id` (or the leader's plan), sending its state
    /// every control step when `sends`.
    pub fn new(position: PidLoop, id: u32, parent_id: Option<u32>, sends: bool) -> Self {
        Self {
            position,
            id,
            parent_id,
            latest: None,
            seq: 0,
            sends,
        }
    }

    /// The UAV this one follows (`None`: the leader's plan).
    pub fn parent_id(&self) -> Option<u32> {
        self.parent_id
    }

    /// The own slot moved by the parent's deviation from its slot, extrapolated over
    /// the message's age; the slot itself without a parent or before its first
    /// message.
    pub fn reference(&self, slot: &ReferenceSample, t_s: f64) -> ReferenceSample {
        match (self.parent_id.is_some(), self.latest.as_ref()) {
            (true, Some(m)) => {
                let age = (t_s - m.stamp_s).max(0.0);
                let dp = Vector3::new(m.delta_hat[0], m.delta_hat[1], m.delta_hat[2]);
                let dv = Vector3::new(m.delta_hat[3], m.delta_hat[4], m.delta_hat[5]);
                ReferenceSample {
                    position_m: slot.position_m + dp + dv * age,
                    velocity_mps: slot.velocity_mps + dv,
                    ..*slot
                }
            }
            _ => *slot,
        }
    }

    /// The state message of this UAV at `t_s`: its estimated deviation from its slot
    /// (position, and velocity against the leader's), due again in one step.
    fn message(
        &mut self,
        input: &Observation<'_>,
        position_m: &Vector3<f64>,
        velocity_mps: &Vector3<f64>,
    ) -> StateMessage {
        self.seq += 1;
        let dp = position_m - input.slot.position_m;
        let dv = velocity_mps - input.leader.velocity_mps;
        StateMessage {
            sender: self.id,
            seq: self.seq,
            stamp_s: input.t_s,
            kind: MessageKind::Trigger,
            delta_hat: [dp.x, dp.y, dp.z, dv.x, dv.y, dv.z],
            z: [0.0; 6],
            feedback_mps2: [0.0; 3],
            output_error_m: [0.0; 3],
            next_due_s: input.t_s + input.dt_s,
        }
    }
}

impl Law for LeaderFollowerLoop {
    type Message = StateMessage;
    const OWN_ESTIMATOR: bool = true;

    fn step(&mut self, input: &Observation<'_>, avoid: &mut Avoid<'_, '_>) -> Step<StateMessage> {
        let est = self.position.observer.correct(&input.measured_position_m);
        let reference = self.reference(input.slot, input.t_s);
        let nominal =
            self.position
                .pid
                .update(input.dt_s, &est.position_m, &est.velocity_mps, &reference);
        let accel = avoid.shape(&reference.position_m, &nominal);
        self.position.observer.predict(&accel);
        let broadcast = self
            .sends
            .then(|| self.message(input, &est.position_m, &est.velocity_mps));
        Step {
            accel_cmd_mps2: accel,
            velocity_estimate_mps: Some(est.velocity_mps),
            // Every message is a trigger instant of this scheme.
            triggered: broadcast.is_some(),
            broadcast: broadcast.map(|m| Outgoing {
                kind: m.kind,
                message: m,
            }),
            absent: false,
        }
    }

    /// Keeps the parent's newest message; others, and stale ones, are ignored.
    fn receive(&mut self, msg: &Received<StateMessage>) {
        let msg = &msg.message;
        if self.parent_id == Some(msg.sender) && self.latest.is_none_or(|l| msg.seq > l.seq) {
            self.latest = Some(*msg);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_law::no_shaping;
    use skein_vehicle::estimator::ExtendedStateObserver;
    use skein_vehicle::position::{PositionPid, PositionPidGains};

    fn law(parent: Option<u32>, sends: bool) -> LeaderFollowerLoop {
        let observer = ExtendedStateObserver::new(0.01, 20.0, Vector3::zeros()).unwrap();
        let pid = PositionPid::new(PositionPidGains::for_inner_bandwidth(20.0), 8.0, 8.0);
        LeaderFollowerLoop::new(PidLoop::new(pid, observer), 2, parent, sends)
    }

    fn message(sender: u32, seq: u64, dp_x_m: f64) -> Received<StateMessage> {
        let message = StateMessage {
            sender,
            seq,
            stamp_s: 0.0,
            kind: MessageKind::Trigger,
            delta_hat: [dp_x_m, 0.0, 0.0, 0.0, 0.0, 0.0],
            z: [0.0; 6],
            feedback_mps2: [0.0; 3],
            output_error_m: [0.0; 3],
            next_due_s: 0.01,
        };
        Received {
            header: message.header(),
            message,
        }
    }

    #[test]
    fn a_follower_moves_its_slot_by_its_parents_newest_deviation_only() {
        let mut lf = law(Some(1), false);
        let slot = ReferenceSample::default();
        assert_eq!(lf.reference(&slot, 0.0).position_m, Vector3::zeros());
        lf.receive(&message(1, 2, 0.5));
        lf.receive(&message(1, 1, 9.0)); // older: dropped
        lf.receive(&message(3, 5, 9.0)); // not the parent: dropped
        assert_eq!(lf.reference(&slot, 0.0).position_m.x, 0.5);
    }

    #[test]
    fn a_uav_somebody_follows_sends_its_deviation_every_step() {
        let mut lf = law(None, true);
        let slot = ReferenceSample::default();
        let input = Observation {
            uav_id: 2,
            t_s: 1.0,
            dt_s: 0.01,
            measured_position_m: Vector3::zeros(),
            position_estimate_m: Vector3::zeros(),
            velocity_estimate_mps: Vector3::zeros(),
            disturbance_estimate_mps2: Vector3::zeros(),
            slot: &slot,
            leader: &slot,
            leader_accel_ahead_mps2: Vector3::zeros(),
            landing_spot_m: None,
        };
        let first = lf.step(&input, &mut Avoid::new(&mut no_shaping));
        let second = lf.step(&input, &mut Avoid::new(&mut no_shaping));
        let (a, b) = (
            first.broadcast.unwrap().message,
            second.broadcast.unwrap().message,
        );
        assert!(first.triggered && a.sender == 2 && b.seq == a.seq + 1);
        assert_eq!(a.next_due_s, 1.01);
        assert!(law(None, false)
            .step(&input, &mut Avoid::new(&mut no_shaping))
            .broadcast
            .is_none());
    }
}
