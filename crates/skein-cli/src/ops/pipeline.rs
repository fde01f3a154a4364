//! One run, start to end: the run directory made and the scenario copied
//! ([`RunDir`]), the recorders (a [`skein_sim::Tee`] of the CSV writer and
//! whatever else the caller records into), the run, the writers finished and
//! summary.json written, also when the run stops on an error: what was written is
//! kept and the summary says why it stopped ([`execute`]).

use anyhow::Result;
use skein_io::{write_summary_atomic, CsvTrajectoryWriter, IoError};
use skein_sim::{
    MemoryRecorder, NullRecorder, Outcome, Recorder, Scenario, ScenarioError, Simulation, Summary,
    Tee,
};
use std::path::{Path, PathBuf};

/// A run directory: made, with the scenario's text copied into scenario.toml.
#[derive(Debug, Clone)]
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// Makes `path` (and its parents) and writes `scenario_text` into
    /// `path/scenario.toml`.
    pub fn create(path: &Path, scenario_text: &str) -> Result<Self, IoError> {
        std::fs::create_dir_all(path).map_err(|source| IoError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        let copy = path.join("scenario.toml");
        std::fs::write(&copy, scenario_text)
            .map_err(|source| IoError::Write { path: copy, source })?;
        Ok(Self {
            path: path.to_path_buf(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The streaming writer of trajectory.csv and events.csv.
    pub fn csv(&self) -> Result<CsvTrajectoryWriter, IoError> {
        CsvTrajectoryWriter::create_with_events(
            &self.path.join("trajectory.csv"),
            &self.path.join("events.csv"),
        )
    }

    pub fn summary_path(&self) -> PathBuf {
        self.path.join("summary.json")
    }
}

/// A recorder that has something to finish when the run ends (flush a file,
/// close a log with the summary). Called once, with the final summary, also for
/// an aborted run.
pub trait Finish: Recorder {
    fn finish(self, summary: &Summary) -> Result<()>;
}

impl Finish for CsvTrajectoryWriter {
    fn finish(self, _summary: &Summary) -> Result<()> {
        CsvTrajectoryWriter::finish(self)?;
        Ok(())
    }
}

impl Finish for &mut MemoryRecorder {
    fn finish(self, _summary: &Summary) -> Result<()> {
        Ok(())
    }
}

impl Finish for NullRecorder {
    fn finish(self, _summary: &Summary) -> Result<()> {
        Ok(())
    }
}

impl<R: Finish> Finish for Option<R> {
    fn finish(self, summary: &Summary) -> Result<()> {
        self.map_or(Ok(()), |r| r.finish(summary))
    }
}

impl<A: Finish, B: Finish> Finish for Tee<A, B> {
    /// Both are finished, the second also when the first fails; the first error wins.
    fn finish(self, summary: &Summary) -> Result<()> {
        let first = self.0.finish(summary);
        let second = self.1.finish(summary);
        first.and(second)
    }
}

/// The engine for `scenario`; a refusal names the file (`origin`) and the field.
pub fn simulation(scenario: Scenario, origin: &Path) -> Result<Simulation, IoError> {
    Simulation::new(scenario).map_err(|e| refusal(origin, e))
}

/// The engine's refusal of the scenario from `origin` as the file edge's error.
pub fn refusal(origin: &Path, e: ScenarioError) -> IoError {
    IoError::Invalid {
        path: origin.to_path_buf(),
        field: e.field,
        message: e.message,
    }
}

/// Runs `sim` to its end (or until `keep_going` says stop), recording into
/// `recorder` and, with `dir`, into its trajectory.csv and events.csv; then
/// finishes the recorders and writes `dir/summary.json`. When a recorder fails the
/// run stops there: the writers are finished with what they have, the summary
/// (status `aborted`, the error in `status_detail`) is written, and the error is
/// returned.
pub fn execute<R>(
    sim: &mut Simulation,
    dir: Option<&RunDir>,
    recorder: R,
    keep_going: impl FnMut(f64) -> bool,
) -> Result<Summary>
where
    R: Finish,
    R::Error: std::error::Error + Send + Sync + 'static,
{
    let csv = dir.map(RunDir::csv).transpose()?;
    let mut recorders = Tee(csv, recorder);
    match sim.run(&mut recorders, keep_going) {
        Ok(summary) => {
            recorders.finish(&summary)?;
            if let Some(dir) = dir {
                write_summary_atomic(&dir.summary_path(), &summary)?;
            }
            Ok(summary)
        }
        Err(e) => {
            let mut summary = sim.summary();
            summary.status = Outcome::Aborted;
            summary.status_detail = Some(e.to_string());
            // The run's own error is the one to report; the writers keep what they can.
            let _ = recorders.finish(&summary);
            if let Some(dir) = dir {
                write_summary_atomic(&dir.summary_path(), &summary)?;
            }
            Err(anyhow::Error::new(e))
        }
    }
}

/// Writes a finished run kept in memory as the run directory `skein run` writes
/// (scenario.toml, trajectory.csv, events.csv, summary.json), byte for byte the
/// same as if it had been streamed.
pub fn write_run(
    out: &Path,
    scenario_text: &str,
    memory: &MemoryRecorder,
    summary: &Summary,
) -> Result<()> {
    let dir = RunDir::create(out, scenario_text)?;
    let mut csv = dir.csv()?;
    for row in &memory.rows {
        csv.record(row)?;
    }
    for event in &memory.events {
        csv.event(event)?;
    }
    CsvTrajectoryWriter::finish(csv)?;
    write_summary_atomic(&dir.summary_path(), summary)?;
    Ok(())
}
