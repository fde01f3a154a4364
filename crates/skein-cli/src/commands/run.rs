//! `skein run`: one scenario to completion, its outputs streamed to a directory.

use crate::ops::Outputs;
use anyhow::{Context, Result};
use skein_sim::{Outcome, Summary};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The default port of `skein run --mavlink` (PX4 SITL's first offboard port).
pub const DEFAULT_MAVLINK_PORT: u16 = 14540;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML, schema = 1).
    pub scenario: PathBuf,
    /// Output directory [default: out/<scenario name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// No progress bar and no printed summary.
    #[arg(long, short)]
    pub quiet: bool,
    /// Draw the figures (DIR/figures) and write DIR/report.html at the end.
    #[arg(long)]
    pub plots: bool,
    /// Run in real time with every UAV a MAVLink system on
    /// udpin:127.0.0.1:PORT+i (default PORT 14540), for ground stations and
    /// scripts to watch and take over (`skein serve`; docs/mavlink.md).
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "14540",
          conflicts_with_all = ["seed", "plots", "mcap"])]
    pub mavlink: Option<u16>,
    /// Also write DIR/run.mcap: the run as a ROS 2 bag in MCAP (docs/logs.md).
    #[arg(long)]
    pub mcap: bool,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        if let Some(port) = self.mavlink {
            let mut args = vec![
                self.scenario.display().to_string(),
                "--base-port".into(),
                port.to_string(),
                "--mode".into(),
                "auto".into(),
            ];
            if let Some(out) = self.out {
                args.extend(["--out".into(), out.display().to_string()]);
            }
            return super::runtime::forward("serve", &args);
        }
        let (summary, elapsed, out) = run_file_with(
            &self.scenario,
            self.out,
            self.seed,
            Outputs {
                quiet: self.quiet,
                mcap: self.mcap,
            },
        )?;
        if !self.quiet {
            print_summary(&summary, elapsed, &out);
        }
        if self.plots {
            super::plots::report(&out)?;
        }
        Ok(exit_code(&summary))
    }
}

/// Exit status 0 for a completed run, 1 otherwise: a run that ended early, or
/// one that avoided obstacles and ended short of its goal (`completed`, with
/// `avoidance.reached_goal` false: a stall it did not escape).
pub fn exit_code(summary: &Summary) -> ExitCode {
    let short_of_goal = (summary.avoidance.as_ref()).is_some_and(|a| !a.reached_goal);
    if summary.status == Outcome::Completed && !short_of_goal {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// Runs the scenario file at `path` (with `seed` in place of its own, if given)
/// into `out` (default out/<name>): the file copied, trajectory.csv, events.csv
/// and summary.json. Returns the summary, the wall time and the directory.
pub fn run_file(
    path: &Path,
    out: Option<PathBuf>,
    seed: Option<u64>,
    quiet: bool,
) -> Result<(Summary, f64, PathBuf)> {
    run_file_with(path, out, seed, Outputs { quiet, mcap: false })
}

/// [`run_file`] with the choice of outputs.
pub fn run_file_with(
    path: &Path,
    out: Option<PathBuf>,
    seed: Option<u64>,
    outputs: Outputs,
) -> Result<(Summary, f64, PathBuf)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut scenario = skein_io::parse_scenario(&text, path)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    let (summary, elapsed) = crate::ops::run_scenario(scenario, path, &text, &out, outputs)?;
    Ok((summary, elapsed, out))
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.3} {unit}"))
}

pub fn print_summary(s: &Summary, wall_s: f64, out: &Path) {
    skein_io::say!(
        "{} (seed {}): {} — {:.1} s simulated in {:.2} s on the {} plant, vehicle {}",
        s.scenario,
        s.seed,
        s.status,
        s.simulated_s,
        wall_s,
        s.plant.name(),
        s.vehicle.name()
    );
    if let Some(detail) = &s.status_detail {
        skein_io::say!("  {detail}");
    }
    for u in &s.uavs {
        skein_io::say!(
            "  UAV {}: steady-state error (t ≥ {} s) max {}, rms {}; {}; yaw converged at {}\n         Fig 6 step test: roll/pitch settle {}, yaw settle {}; attitude tracking error (t ≥ {} s) max {}",
            u.id,
            s.settle_s,
            fmt_opt(u.formation_error_ss_max_m, "m"),
            fmt_opt(u.formation_error_ss_rms_m, "m"),
            if u.converged {
                format!("converged at {}", fmt_opt(u.convergence_time_s, "s"))
            } else {
                "did not converge".to_string()
            },
            fmt_opt(u.yaw_convergence_time_s, "s"),
            fmt_opt(u.roll_pitch_settle_s, "s"),
            fmt_opt(u.yaw_settle_s, "s"),
            s.settle_s,
            fmt_opt(u.attitude_error_ss_max_deg, "°"),
        );
    }
    if let Some(f) = &s.formation {
        skein_io::say!(
            "  formation ({} trigger): steady-state max {}, rms {}; {} messages ({:.1} per UAV per second)",
            f.trigger,
            fmt_opt(f.formation_error_ss_max_m, "m"),
            fmt_opt(f.formation_error_ss_rms_m, "m"),
            f.transmissions_total,
            f.transmissions_per_uav_per_s
        );
    }
    for w in &s.warnings {
        skein_io::say!("  warning: {w}");
    }
    skein_io::say!(
        "  wrote {}/trajectory.csv, events.csv and summary.json",
        out.display()
    );
}
