//! The built-in laws as the engine holds them: [`AnyOuterLoop`], a closed set
//! dispatched in one place, and the distributed formation agent's
//! [`OuterLoop`] implementation. Apart from `outer` (the trait and its types, a
//! leaf every law uses) so that no law and the interface use each other.

use crate::agent::FormationAgent;
use crate::leader_follower::LeaderFollowerLoop;
use crate::message::StateMessage;
use crate::outer::{
    landing_command, EventState, OuterInput, OuterLoop, OuterOutput, PidLoop, Shaper,
};
use nalgebra::Vector3;
use skein_traj::ReferenceSample;

/// The outer loops the engine builds from a scenario, one value per UAV: a closed
/// set dispatched in one place, so that the engine needs no boxing and stays
/// `Clone` (a new law is a new type implementing [`OuterLoop`] and a variant here).
// One per UAV and never moved in the hot loop: the size difference between the
// variants costs nothing, boxing would cost a pointer chase per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyOuterLoop {
    Pid(PidLoop),
    LeaderFollower(LeaderFollowerLoop),
    Formation(FormationAgent),
}

/// Static dispatch to the variant's own implementation (inlined where the
/// compiler sees fit; one match per call).
macro_rules! dispatch {
    ($self:expr, $l:ident => $e:expr) => {
        match $self {
            AnyOuterLoop::Pid($l) => $e,
            AnyOuterLoop::LeaderFollower($l) => $e,
            AnyOuterLoop::Formation($l) => $e,
        }
    };
}

impl OuterLoop for AnyOuterLoop {
    #[inline]
    fn step(&mut self, input: &OuterInput<'_>, shape: &mut Shaper<'_>) -> OuterOutput {
        dispatch!(self, l => OuterLoop::step(l, input, shape))
    }
    #[inline]
    fn receive(&mut self, msg: &StateMessage) {
        dispatch!(self, l => OuterLoop::receive(l, msg))
    }
    #[inline]
    fn velocity_estimate(&self) -> Option<Vector3<f64>> {
        dispatch!(self, l => OuterLoop::velocity_estimate(l))
    }
    #[inline]
    fn is_denied(&self) -> bool {
        dispatch!(self, l => OuterLoop::is_denied(l))
    }
    #[inline]
    fn has_lost_leader(&self) -> bool {
        dispatch!(self, l => OuterLoop::has_lost_leader(l))
    }
    #[inline]
    fn event_state(&self) -> Option<EventState> {
        dispatch!(self, l => OuterLoop::event_state(l))
    }
    fn latest_received(&self) -> Vec<StateMessage> {
        dispatch!(self, l => OuterLoop::latest_received(l))
    }
}

impl OuterLoop for FormationAgent {
    fn step(&mut self, input: &OuterInput<'_>, shape: &mut Shaper<'_>) -> OuterOutput {
        if let Some(spot) = input.landing_spot_m {
            // Departed: land where it left, then wait on the ground.
            let accel = landing_command(
                &input.measured_position_m,
                &FormationAgent::velocity_estimate(self),
                &spot,
            );
            let est = self.track_only(&input.measured_position_m, &accel);
            return OuterOutput {
                accel_cmd_mps2: accel,
                velocity_estimate_mps: est.velocity_mps,
                triggered: false,
                broadcast: None,
                absent: true,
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
            &mut |nominal, _est| shape(&slot, nominal),
        );
        OuterOutput {
            accel_cmd_mps2: out.accel_cmd_mps2,
            velocity_estimate_mps: FormationAgent::velocity_estimate(self),
            triggered: out.triggered,
            broadcast: out.broadcast,
            absent: false,
        }
    }

    fn receive(&mut self, msg: &StateMessage) {
        FormationAgent::receive(self, msg);
    }

    fn latest_received(&self) -> Vec<StateMessage> {
        FormationAgent::latest_received(self)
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
