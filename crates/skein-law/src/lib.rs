//! Skein's public controller API: one distributed formation law, as a real UAV
//! would run it (docs/controllers.md).
//!
//! A law implements [`Law`]. Each control step it is given an [`Observation`]:
//! its own measured position (noisy and late, as the scenario configures), its own
//! estimate of position and velocity, its time and step, its slot and the
//! leader's planned reference. Between steps it is handed the messages its
//! in-neighbours sent it ([`Law::receive`]). It returns a [`Step`]: a world-frame
//! acceleration command and, when it chooses, one message to broadcast. It has no
//! way to read another UAV's state or the engine: nothing it is given holds them.
//!
//! A law's message is a type of its own ([`LawMessage`]), serialised into at most
//! [`MAX_PAYLOAD_BYTES`] bytes. The simulator's network, the distributed runtime's
//! wire and the MAVLink bridge carry it as an [`Envelope`] (the header the engine
//! fills in, and the law's bytes), so loss, latency, attacks, the event log and the
//! radio energy treat every law's message alike.
//!
//! The engine holds every law, the built-in ones included, as a
//! [`Box<dyn FlownLaw>`](FlownLaw): [`Flown`] wraps a typed law, counts its
//! sequence numbers and decodes what it receives. Pure: no clocks, no I/O.

pub mod flown;
pub mod law;
pub mod message;

pub use flown::{Flown, FlownLaw, FlownStep};
pub use law::{no_shaping, Avoid, EventState, Law, Observation, Shaper, Step};
pub use message::{
    DecodeError, Envelope, Header, LawMessage, MessageKind, Outgoing, Payload, PayloadReader,
    PayloadWriter, Received, FRAME_OVERHEAD_BYTES, MAX_PAYLOAD_BYTES,
};
pub use skein_math::reference::ReferenceSample;
