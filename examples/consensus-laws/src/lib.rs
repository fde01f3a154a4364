//! Two formation laws written only through Skein's public controller API
//! (`skein_law::Law`), registered by name as any user's law is
//! (docs/controllers.md):
//!
//! - `consensus2`: leader-following second-order consensus (Ren and Beard,
//!   *Distributed Consensus in Multi-vehicle Cooperative Control*, 2008, §4.2, in
//!   the error coordinates of each UAV's slot), broadcasting every control step;
//! - `consensus2-event`: the same law with event-triggered broadcasting: a UAV
//!   sends when what its neighbours predict of it has drifted from its estimate by
//!   more than a state-dependent threshold with a decaying offset (Seyboth,
//!   Dimarogonas and Johansson, *Automatica* 49(1), 2013, with the σ‖z‖ term of
//!   Dimarogonas, Frazzoli and Johansson, *IEEE TAC* 57(5), 2012), and never
//!   sooner than a minimum inter-event time.
//!
//! Each UAV knows only its own estimate, its slot, the leader's plan and what its
//! in-neighbours sent: its error to its slot and the rate of that error.

pub mod consensus;
pub mod event;

pub use consensus::{Consensus2, ConsensusParams, SlotError};
pub use event::{EventConsensus2, EventParams};

use skein_sim::laws::Registry;

/// The built-in laws and the two consensus laws.
pub fn registry() -> Registry {
    let mut r = Registry::builtin();
    r.register::<Consensus2>("consensus2")
        .register::<EventConsensus2>("consensus2-event");
    r
}
