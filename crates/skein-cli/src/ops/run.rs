//! One scenario run into its directory with the command line's outputs: the
//! progress bar, a clean stop on Ctrl-C or SIGTERM, and (if asked) the MCAP log
//! beside the CSV files. What `skein run`, `skein paper` and `skein compare` do
//! for each run, over [`super::pipeline`].

use super::pipeline::{execute, simulation, Finish, RunDir};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use skein_mcap::{LogContext, McapLog};
use skein_sim::{Scenario, Simulation, Summary};
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// An MCAP log written to a file.
pub type FileLog = McapLog<BufWriter<File>>;

/// Opens `path` for an MCAP log of the run `cx` describes.
pub fn create_log(path: &Path, cx: &LogContext) -> Result<FileLog> {
    let file = File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
    McapLog::create(BufWriter::new(file), cx).with_context(|| format!("{}", path.display()))
}

/// The log ends with the summary (summary.json's text) at the run's end.
impl Finish for FileLog {
    fn finish(self, summary: &Summary) -> Result<()> {
        let text = skein_io::summary_text(summary)?;
        skein_mcap::McapLog::finish(self, &text, summary.simulated_s)?;
        Ok(())
    }
}

/// What a run shows and writes besides its CSV files and summary.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs {
    /// No progress bar.
    pub quiet: bool,
    /// Also DIR/run.mcap (a ROS 2 bag).
    pub mcap: bool,
}

/// Runs `scenario` (read from `origin`, whose text `scenario_text` is copied
/// into the directory) into `out`: scenario.toml, trajectory.csv, events.csv,
/// summary.json and, if asked, run.mcap. What `skein run`, `skein paper` and
/// `skein compare` each do per run. Returns the summary and the wall time.
pub fn run_scenario(
    scenario: Scenario,
    origin: &Path,
    scenario_text: &str,
    out: &Path,
    outputs: Outputs,
) -> Result<(Summary, f64)> {
    let dir = RunDir::create(out, scenario_text)?;
    let mcap = if outputs.mcap {
        let cx = LogContext::of(&scenario, scenario_text, env!("CARGO_PKG_VERSION"));
        Some(create_log(&out.join("run.mcap"), &cx)?)
    } else {
        None
    };
    let mut sim = simulation(scenario, origin)?;
    execute_in(&mut sim, &dir, outputs.quiet, mcap)
}

/// Runs `sim` to the end with a progress bar, streaming its outputs into `dir`
/// (and into `mcap`, when given) through [`execute`], which keeps what
/// was written when a write fails. Ctrl-C or SIGTERM ends the run cleanly.
/// Returns the summary and the wall time.
fn execute_in(
    sim: &mut Simulation,
    dir: &RunDir,
    quiet: bool,
    mcap: Option<FileLog>,
) -> Result<(Summary, f64)> {
    let duration = sim.scenario().duration_s;
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::hidden())
    } else {
        let bar = ProgressBar::new(1000);
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {percent:>3}% eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar.set_message(sim.scenario().name.clone());
        bar
    };
    let stop = stop_flag();
    let wall = Instant::now();
    let result = execute(sim, Some(dir), mcap, |t| {
        bar.set_position((1000.0 * t / duration) as u64);
        !stop.load(Ordering::SeqCst)
    });
    bar.finish_and_clear();
    Ok((result?, wall.elapsed().as_secs_f64()))
}

/// Set by Ctrl-C or SIGTERM: runs end cleanly, keeping the trajectory so far and
/// writing a summary. Installed once per process.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    Arc::clone(FLAG.get_or_init(|| {
        let stop = Arc::new(AtomicBool::new(false));
        let handler = Arc::clone(&stop);
        // Failing to install the handler only loses the clean stop.
        let _ = ctrlc::set_handler(move || handler.store(true, Ordering::SeqCst));
        stop
    }))
}
