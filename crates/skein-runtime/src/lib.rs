//! Skein's distributed runtime: every UAV its own process, running the same
//! controller code as the simulator ([`skein_sim::Simulation::member`]) in real
//! time, its messages on Zenoh as authenticated frames (docs/wire.md), and the
//! launcher that starts, supervises and collects a formation of them. The only
//! crate that depends on Zenoh. See docs/runtime.md.

pub mod agent;
pub mod cli;
pub mod clock;
pub mod keys;
pub mod launch;
pub mod merge;
pub mod network;
pub mod profile;
pub mod realtime;
pub mod refusal;
pub mod report;
pub mod stats;
mod sync;
pub mod vehicles;
