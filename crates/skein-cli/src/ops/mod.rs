//! The library layer under the commands (as cargo splits `ops/` from
//! `commands/`): what `skein run`, `skein paper`, `skein compare` and the Python
//! binding share, so that each does a run the same way and writes the same bytes.

pub mod pipeline;

pub use pipeline::{execute, simulation, write_run, Finish, RunDir};
