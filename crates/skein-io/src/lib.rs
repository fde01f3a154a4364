//! The file edge of Skein: scenario files in (TOML, `schema = 1`, validated with
//! errors that name the file and the field), run outputs out (a streamed
//! `trajectory.csv`, an atomically written `summary.json`).

pub mod input;
pub mod output;
pub mod scenario_file;

pub use input::{read_events, read_trajectory};
pub use output::{
    summary_text, trajectory_values, write_summary_atomic, CsvTrajectoryWriter, EVENT_COLUMNS,
    TRAJECTORY_COLUMNS, TRAJECTORY_COLUMN_COUNT,
};
pub use scenario_file::{load_scenario, parse_scenario, parse_scenario_table};

/// `println!` for what a command reports on the terminal: when the reader has
/// gone away (`skein sweep … | head`), the rest of the report is dropped and the
/// command goes on to write its files, instead of panicking on the broken pipe.
#[macro_export]
macro_rules! say {
    () => {
        $crate::say!("")
    };
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

use std::path::PathBuf;

/// Errors at the file edge. Every variant names the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
