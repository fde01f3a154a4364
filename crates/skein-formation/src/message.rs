//! What a UAV of the paper's law sends its neighbours: what a receiver needs to
//! rebuild its consensus error (control notes: estimate, held control, timestamp,
//! sequence). As a [`LawMessage`] its payload is 19 little-endian f64 (152 bytes:
//! δ̂, z, held feedback, output error, next due; docs/wire.md); sender, sequence,
//! time and kind travel in the header.

pub use skein_law::MessageKind;
use skein_law::{DecodeError, Header, LawMessage, PayloadReader, PayloadWriter};

/// One broadcast from UAV `sender`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateMessage {
    pub sender: u32,
    /// Increases by one per message of this sender; receivers drop older ones.
    pub seq: u64,
    /// Sender's time at which the contents hold.
    pub stamp_s: f64,
    pub kind: MessageKind,
    /// δ̂ = X̂ − X_0 − q: estimated formation error, position then velocity.
    pub delta_hat: [f64; 6],
    /// The sender's consensus error z at its last trigger (for the paper's Eq 27).
    pub z: [f64; 6],
    /// The sender's held feedback acceleration η1 K1 z(t_k) (world frame).
    pub feedback_mps2: [f64; 3],
    /// Ỹ = Y − C X̂, the sender's output error.
    pub output_error_m: [f64; 3],
    /// The sender promises its next message by this time (its trigger schedule or
    /// heartbeat); a receiver that has heard nothing well after it is cut off.
    pub next_due_s: f64,
}

impl LawMessage for StateMessage {
    fn encode(&self, w: &mut PayloadWriter) {
        w.f64s(&self.delta_hat)
            .f64s(&self.z)
            .f64s(&self.feedback_mps2)
            .f64s(&self.output_error_m)
            .f64(self.next_due_s);
    }

    fn decode(header: &Header, r: &mut PayloadReader<'_>) -> Result<Self, DecodeError> {
        Ok(StateMessage {
            sender: header.sender,
            seq: header.seq,
            stamp_s: header.stamp_s,
            kind: header.kind,
            delta_hat: r.f64s()?,
            z: r.f64s()?,
            feedback_mps2: r.f64s()?,
            output_error_m: r.f64s()?,
            next_due_s: r.f64()?,
        })
    }
}

impl StateMessage {
    /// The header this message travels under.
    pub fn header(&self) -> Header {
        Header {
            sender: self.sender,
            seq: self.seq,
            stamp_s: self.stamp_s,
            kind: self.kind,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_law::Envelope;

    #[test]
    fn the_paper_message_is_152_bytes_and_round_trips_exactly() {
        let m = StateMessage {
            sender: 2,
            seq: 9,
            stamp_s: 0.25,
            kind: MessageKind::Monitor,
            delta_hat: [0.1, -0.2, 0.3, 1e-300, -4.0, 5.5],
            z: [1.0; 6],
            feedback_mps2: [0.5, 0.25, -0.125],
            output_error_m: [3.0, 2.0, 1.0],
            next_due_s: 0.35,
        };
        let e = Envelope::seal(m.header(), &m).unwrap();
        assert_eq!(e.payload.len(), 152);
        assert_eq!(e.air_bytes(), 214);
        assert_eq!(e.open::<StateMessage>().unwrap(), m);
    }
}
