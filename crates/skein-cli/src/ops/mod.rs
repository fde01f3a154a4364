//! The library layer under the commands (as cargo splits `ops/` from
//! `commands/`): what `skein run`, `skein paper`, `skein compare` and the Python
//! binding share, so that each does a run the same way and writes the same bytes.

pub mod pipeline;
pub mod run;

pub use pipeline::{execute, simulation, write_run, Finish, RunDir};
pub use run::{create_log, run_scenario, stop_flag, FileLog, Outputs};
