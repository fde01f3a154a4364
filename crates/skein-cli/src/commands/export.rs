//! `skein export DIR --mcap [FILE]`: finished runs as MCAP files with ROS 2
//! messages (docs/logs.md): a `skein run` directory, a `skein launch` directory
//! (each UAV's topics from its own agent's log), or a directory of runs (`skein
//! compare`'s, or any folder of run directories: one file per run).

use crate::ops::create_log;
use anyhow::{bail, Context, Result};
use skein_mcap::LogContext;
use skein_sim::{EventRow, Recorder, TrajectoryRow};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A run directory (skein run, skein launch) or a directory of run directories.
    pub dir: PathBuf,
    /// Write MCAP: to FILE (a single run), by default DIR/run.mcap for each run.
    #[arg(long, value_name = "FILE", num_args = 0..=1)]
    pub mcap: Option<Option<PathBuf>>,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        let Some(file) = self.mcap else {
            bail!("say which format: --mcap [FILE] (the only one so far)");
        };
        for done in export(&self.dir, file.as_deref())? {
            skein_io::say!(
                "wrote {} ({} messages, {:.1} MB)",
                done.path.display(),
                done.messages,
                done.bytes as f64 / 1e6
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// One file written.
#[derive(Debug, Clone)]
pub struct Exported {
    pub path: PathBuf,
    pub messages: u64,
    pub bytes: u64,
}

fn is_run(dir: &Path) -> bool {
    dir.join("scenario.toml").is_file()
        && (dir.join("trajectory.csv").is_file() || dir.join("agents").is_dir())
}

/// Exports `dir`: one run into `file` (default DIR/run.mcap), or each run
/// directory inside it into its own run.mcap.
pub fn export(dir: &Path, file: Option<&Path>) -> Result<Vec<Exported>> {
    if is_run(dir) {
        let path = file.map_or_else(|| dir.join("run.mcap"), Path::to_path_buf);
        return Ok(vec![export_run(dir, &path)?]);
    }
    if file.is_some() {
        bail!(
            "{}: not a run directory (no scenario.toml with trajectory.csv or agents/); \
             a directory of runs gets one run.mcap per run, so give no FILE",
            dir.display()
        );
    }
    let mut runs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_run(p))
        .collect();
    runs.sort();
    if runs.is_empty() {
        bail!(
            "{}: no run directory in it (a run has scenario.toml and trajectory.csv)",
            dir.display()
        );
    }
    runs.iter()
        .map(|r| export_run(r, &r.join("run.mcap")))
        .collect()
}

/// What one run directory holds, in the order a run records it.
struct RunLog {
    rows: Vec<TrajectoryRow>,
    events: Vec<EventRow>,
}

/// A `skein run` directory's rows, or a `skein launch` directory's, each UAV's
/// rows and sends from its own agent's files.
fn read_run(dir: &Path, uav_ids: &[u32]) -> Result<RunLog> {
    let agents = dir.join("agents");
    if !agents.is_dir() {
        let events = dir.join("events.csv");
        return Ok(RunLog {
            rows: skein_io::read_trajectory(&dir.join("trajectory.csv"))?,
            events: if events.exists() {
                skein_io::read_events(&events)?
            } else {
                Vec::new()
            },
        });
    }
    let (mut rows, mut events) = (Vec::new(), Vec::new());
    for &id in uav_ids {
        let own = agents.join(format!("uav-{id}"));
        let traj = own.join("trajectory.csv");
        if !traj.exists() {
            // An agent that never started: its UAV has no topics.
            continue;
        }
        rows.extend(
            skein_io::read_trajectory(&traj)?
                .into_iter()
                .filter(|r| r.uav == id),
        );
        let ev = own.join("events.csv");
        if ev.exists() {
            events.extend(
                skein_io::read_events(&ev)?
                    .into_iter()
                    .filter(|e| e.sender == id),
            );
        }
    }
    // Sorted stably: time, then UAV; each agent's own order kept.
    rows.sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.uav.cmp(&b.uav)));
    events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(RunLog { rows, events })
}

/// One run directory into `path`.
pub fn export_run(dir: &Path, path: &Path) -> Result<Exported> {
    let scenario_path = dir.join("scenario.toml");
    let text = std::fs::read_to_string(&scenario_path)
        .with_context(|| format!("{}: cannot read", scenario_path.display()))?;
    let mut scenario = skein_io::parse_scenario(&text, &scenario_path)?;
    let summary_path = dir.join("summary.json");
    let summary = std::fs::read_to_string(&summary_path).ok();
    let summary_doc: Option<serde_json::Value> = summary
        .as_deref()
        .and_then(|s| serde_json::from_str(s).ok());
    if let Some(seed) = summary_doc.as_ref().and_then(|d| d["seed"].as_u64()) {
        scenario.seed = seed;
    }
    let ids: Vec<u32> = scenario.uavs.iter().map(|u| u.id).collect();
    let log = read_run(dir, &ids)?;
    let cx = LogContext::of(&scenario, &text, env!("CARGO_PKG_VERSION"));
    let mut out = create_log(path, &cx)?;
    let mut events = log.events.iter().peekable();
    for row in &log.rows {
        // A tick's transmissions come before its logged rows, as in a run.
        while let Some(e) = events.next_if(|e| e.t_s <= row.t_s) {
            out.event(e)?;
        }
        out.record(row)?;
    }
    for e in events {
        out.event(e)?;
    }
    let t_end = summary_doc
        .as_ref()
        .and_then(|d| d["simulated_s"].as_f64())
        .or(log.rows.last().map(|r| r.t_s))
        .unwrap_or(0.0);
    let summary_text = summary.unwrap_or_else(|| {
        format!(
            "{{\"status\": \"unknown\", \"detail\": \"{} has no summary.json\"}}",
            dir.display()
        )
    });
    let messages = out
        .finish(&summary_text, t_end)
        .with_context(|| format!("{}", path.display()))?;
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(Exported {
        path: path.to_path_buf(),
        messages,
        bytes,
    })
}
