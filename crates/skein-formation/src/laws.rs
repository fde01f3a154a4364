//! The paper's distributed formation agent as a [`Law`]: the same interface the
//! PID, the leader–follower baseline and a user's law implement. Apart from the
//! agent itself so that the agent's state machine and the interface stay
//! separate.

use crate::agent::FormationAgent;
use crate::message::StateMessage;
use crate::outer::landing_command;
use nalgebra::Vector3;
use skein_law::{Avoid, EventState, Law, Observation, Outgoing, Received, Step};
use skein_traj::ReferenceSample;

impl Law for FormationAgent {
    type Message = StateMessage;
    const OWN_ESTIMATOR: bool = true;

    fn step(&mut self, input: &Observation<'_>, avoid: &mut Avoid<'_, '_>) -> Step<StateMessage> {
        if let Some(spot) = input.landing_spot_m {
            // Departed: land where it left, then wait on the ground.
            let accel = landing_command(
                &input.measured_position_m,
                &FormationAgent::velocity_estimate(self),
                &spot,
            );
            let est = self.track_only(&input.measured_position_m, &accel);
            return Step {
                velocity_estimate_mps: Some(est.velocity_mps),
                absent: true,
                ..Step::command(accel)
            };
        }
        // The pre-planned leader acceleration is fed forward early by the inner
        // loop's lag, so the realised acceleration is on time.
        let leader_ff = ReferenceSample {
            accel_mps2: input.leader_accel_ahead_mps2,
            ..*input.leader
        };
        let slot = input.slot.position_m;
        let out = self.step_shaped(
            input.t_s,
            &input.measured_position_m,
            &leader_ff,
            &mut |nominal, _est| avoid.shape(&slot, nominal),
        );
        // Built where it is returned, the message moved into it only when there
        // is one (a step without one copies no message).
        let mut step = Step {
            accel_cmd_mps2: out.accel_cmd_mps2,
            velocity_estimate_mps: Some(FormationAgent::velocity_estimate(self)),
            triggered: out.triggered,
            broadcast: None,
            absent: false,
        };
        if let Some(m) = out.broadcast {
            step.broadcast = Some(Outgoing {
                kind: m.kind,
                message: m,
            });
        }
        step
    }

    fn receive(&mut self, msg: &Received<StateMessage>) {
        FormationAgent::receive(self, &msg.message);
    }

    fn latest_received(&self) -> Vec<Received<StateMessage>> {
        (FormationAgent::latest_received(self).into_iter())
            .map(|message| Received {
                header: message.header(),
                message,
            })
            .collect()
    }

    fn velocity_estimate(&self) -> Option<Vector3<f64>> {
        Some(FormationAgent::velocity_estimate(self))
    }

    fn is_denied(&self) -> bool {
        FormationAgent::is_denied(self)
    }

    fn has_lost_leader(&self) -> bool {
        FormationAgent::has_lost_leader(self)
    }

    fn event_state(&self) -> Option<EventState> {
        Some(EventState {
            delta_hat: self.delta_hat(),
            held_z: self.held_z(),
        })
    }
}
