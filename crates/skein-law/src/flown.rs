//! A law as the engine holds it: [`FlownLaw`], object safe, its messages as
//! [`Envelope`]s. [`Flown`] makes one of any [`Law`]: it fills in the header of
//! what the law sends (sender, sequence number from 1, time) and decodes what it
//! receives into the law's own message type.

use crate::law::{Avoid, EventState, Law, Observation, Shaper};
use crate::message::{DecodeError, Envelope, Header, Received};
use nalgebra::Vector3;

/// What a flown law returns from one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlownStep {
    pub accel_cmd_mps2: Vector3<f64>,
    /// `None`: the observation's estimate.
    pub velocity_estimate_mps: Option<Vector3<f64>>,
    pub triggered: bool,
    pub broadcast: Option<Envelope>,
    pub absent: bool,
}

/// One UAV's law as the simulator, the distributed runtime and the MAVLink bridge
/// fly it, whatever its type.
pub trait FlownLaw: Send + Sync {
    /// One control step; the command is shaped by `shape` (by the law, or else here
    /// towards the slot).
    fn step(&mut self, obs: &Observation<'_>, shape: &mut Shaper<'_>) -> FlownStep;
    /// A delivered message; an error (and nothing handed to the law) when its
    /// payload is not one of the law's messages.
    fn receive(&mut self, msg: &Envelope) -> Result<(), DecodeError>;
    /// See [`Law::OWN_ESTIMATOR`].
    fn own_estimator(&self) -> bool;
    fn velocity_estimate(&self) -> Option<Vector3<f64>>;
    fn is_denied(&self) -> bool;
    fn has_lost_leader(&self) -> bool;
    fn event_state(&self) -> Option<EventState>;
    /// The newest message taken from each in-neighbour, as envelopes.
    fn latest_received(&self) -> Vec<Envelope>;
    /// Why the law cannot go on: a message it asked to send did not fit (it was
    /// not sent), or the law's own [`Law::fault`]. The engine ends the run.
    fn fault(&self) -> Option<String>;
    fn clone_box(&self) -> Box<dyn FlownLaw>;
}

impl Clone for Box<dyn FlownLaw> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

impl std::fmt::Debug for dyn FlownLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlownLaw")
            .field("denied", &self.is_denied())
            .finish_non_exhaustive()
    }
}

/// A typed [`Law`] made a [`FlownLaw`].
#[derive(Debug, Clone)]
pub struct Flown<L> {
    law: L,
    uav_id: u32,
    seq: u64,
    fault: Option<DecodeError>,
}

impl<L: Law> Flown<L> {
    /// `law`, flying UAV `uav_id`.
    pub fn new(law: L, uav_id: u32) -> Self {
        Self {
            law,
            uav_id,
            seq: 0,
            fault: None,
        }
    }

    /// The law inside.
    pub fn law(&self) -> &L {
        &self.law
    }

    /// `law` boxed, as the engine holds it.
    pub fn boxed(law: L, uav_id: u32) -> Box<dyn FlownLaw> {
        Box::new(Self::new(law, uav_id))
    }
}

impl<L: Law> FlownLaw for Flown<L> {
    fn step(&mut self, obs: &Observation<'_>, shape: &mut Shaper<'_>) -> FlownStep {
        let mut avoid = Avoid::new(shape);
        let step = self.law.step(obs, &mut avoid);
        let accel = if avoid.used() || step.absent {
            step.accel_cmd_mps2
        } else {
            avoid.shape(&obs.slot.position_m, &step.accel_cmd_mps2)
        };
        // Built where it is returned, the envelope sealed into it only on a
        // trigger: an untriggered step copies no message-sized value.
        let mut flown = FlownStep {
            accel_cmd_mps2: accel,
            velocity_estimate_mps: step.velocity_estimate_mps,
            triggered: step.triggered,
            broadcast: None,
            absent: step.absent,
        };
        if let Some(out) = step.broadcast {
            let header = Header {
                sender: self.uav_id,
                seq: self.seq + 1,
                stamp_s: obs.t_s,
                kind: out.kind,
            };
            match Envelope::seal(header, &out.message) {
                Ok(e) => {
                    self.seq += 1;
                    flown.broadcast = Some(e);
                }
                Err(e) => self.fault = Some(e),
            }
        }
        flown
    }

    fn receive(&mut self, msg: &Envelope) -> Result<(), DecodeError> {
        let message = msg.open::<L::Message>()?;
        self.law.receive(&Received {
            header: msg.header,
            message,
        });
        Ok(())
    }

    fn own_estimator(&self) -> bool {
        L::OWN_ESTIMATOR
    }

    fn velocity_estimate(&self) -> Option<Vector3<f64>> {
        self.law.velocity_estimate()
    }

    fn is_denied(&self) -> bool {
        self.law.is_denied()
    }

    fn has_lost_leader(&self) -> bool {
        self.law.has_lost_leader()
    }

    fn event_state(&self) -> Option<EventState> {
        self.law.event_state()
    }

    fn latest_received(&self) -> Vec<Envelope> {
        (self.law.latest_received().iter())
            .filter_map(|r| Envelope::seal(r.header, &r.message).ok())
            .collect()
    }

    fn fault(&self) -> Option<String> {
        match self.fault {
            Some(e) => Some(format!("its message: {e}")),
            None => self.law.fault(),
        }
    }

    fn clone_box(&self) -> Box<dyn FlownLaw> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::{no_shaping, Step};
    use crate::message::MessageKind;
    use skein_math::reference::ReferenceSample;

    /// Sends its measured x every step and remembers the last x it heard.
    #[derive(Debug, Clone, Default)]
    struct Echo {
        heard: Option<(u32, f64)>,
    }

    impl Law for Echo {
        type Message = [f64; 1];
        fn step(&mut self, obs: &Observation<'_>, _avoid: &mut Avoid<'_, '_>) -> Step<[f64; 1]> {
            Step::command(Vector3::new(1.0, 0.0, 0.0)).broadcasting([obs.measured_position_m.x])
        }
        fn receive(&mut self, msg: &Received<[f64; 1]>) {
            self.heard = Some((msg.header.sender, msg.message[0]));
        }
    }

    fn obs(slot: &ReferenceSample, t_s: f64) -> Observation<'_> {
        Observation {
            uav_id: 4,
            t_s,
            dt_s: 0.01,
            measured_position_m: Vector3::new(2.5, 0.0, 1.0),
            position_estimate_m: Vector3::new(2.5, 0.0, 1.0),
            velocity_estimate_mps: Vector3::zeros(),
            disturbance_estimate_mps2: Vector3::zeros(),
            slot,
            leader: slot,
            leader_accel_ahead_mps2: Vector3::zeros(),
            landing_spot_m: None,
        }
    }

    #[test]
    fn the_header_is_filled_in_and_the_message_reaches_the_receiver_typed() {
        let slot = ReferenceSample::default();
        let mut a = Flown::boxed(Echo::default(), 4);
        let s1 = a.step(&obs(&slot, 0.0), &mut no_shaping);
        let s2 = a.step(&obs(&slot, 0.01), &mut no_shaping);
        let (m1, m2) = (s1.broadcast.unwrap(), s2.broadcast.unwrap());
        assert_eq!((m1.header.sender, m1.header.seq), (4, 1));
        assert_eq!((m2.header.seq, m2.header.stamp_s), (2, 0.01));
        assert_eq!(m1.header.kind, MessageKind::Trigger);
        assert_eq!(m1.air_bytes(), 62 + 8);
        let mut b = Flown::new(Echo::default(), 5);
        b.receive(&m2).unwrap();
        assert_eq!(b.law().heard, Some((4, 2.5)));
    }

    #[test]
    fn a_law_that_does_not_shape_is_shaped_towards_its_slot() {
        let slot = ReferenceSample {
            position_m: Vector3::new(9.0, 0.0, 0.0),
            ..Default::default()
        };
        let mut a = Flown::new(Echo::default(), 4);
        let mut seen = None;
        let s = a.step(&obs(&slot, 0.0), &mut |target, nominal| {
            seen = Some((*target, *nominal));
            Vector3::zeros()
        });
        assert_eq!(seen, Some((slot.position_m, Vector3::new(1.0, 0.0, 0.0))));
        assert_eq!(s.accel_cmd_mps2, Vector3::zeros());
    }

    #[test]
    fn a_foreign_payload_is_refused_and_the_law_sees_nothing() {
        let mut b = Flown::new(Echo::default(), 5);
        let wrong = Envelope::seal(
            Header {
                sender: 4,
                seq: 1,
                stamp_s: 0.0,
                kind: MessageKind::Trigger,
            },
            &[1.0f64, 2.0],
        )
        .unwrap();
        assert!(b.receive(&wrong).is_err());
        assert_eq!(b.law().heard, None);
    }
}
