//! The `skein` command line over the process's law registry: every command is a
//! module of [`crate::commands`]; this module only parses the command line and
//! dispatches. The shipped `skein` is [`main_with`] of the built-in laws; a crate
//! with laws of its own gives its users a `skein` with every command working on
//! them the same way (docs/controllers.md).

use crate::commands::{
    bench, campaign, compare, design, export, plots, run, runtime, sweep, validate, vehicles,
};
use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "skein", version, about = "Cooperative formation flight of UAVs: simulate, validate and benchmark scenarios", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario to completion and write trajectory.csv and summary.json.
    Run(run::Args),
    /// Draw the figures of a finished run (or of a `skein compare` directory) as
    /// SVG and PNG into DIR/figures.
    Plot(plots::DirArgs),
    /// Write DIR/report.html: one self-contained page with the figures, the
    /// summary tables and the scenario.
    Report(plots::DirArgs),
    /// Run every paper scenario and write the figure for each of the paper's Figs
    /// 2–9 (DIR/figures) and one report (DIR/report.html).
    Paper(plots::PaperArgs),
    /// Check a scenario file without running it.
    Validate(validate::Args),
    /// Measure plant-only and full-stack agent steps per second in one run.
    Bench(bench::Args),
    /// Print the formation design of a scenario (Riccati solution, gains, checks) as JSON.
    Design(design::Args),
    /// With --seeds N: a Monte Carlo campaign of the scenario over N seeds on all
    /// cores (runs.csv, aggregate.csv, aggregate.json). Without it: the tolerance
    /// map, the largest periodic-attack duty each denial estimator tolerates, by
    /// simulation and exactly (Floquet) on the double-integrator model
    /// (tolerance.csv).
    Sweep(sweep::Args),
    /// Combine the shards of one campaign (`skein sweep … --shard K/N`) into the
    /// outputs of the unsharded campaign.
    Merge(campaign::MergeArgs),
    /// Run one scenario under several controllers (same seed and disturbances) and
    /// tabulate energy and its parts, formation error and messages (compare.csv,
    /// compare.md, compare.json, one output directory per controller).
    Compare(compare::Args),
    /// List the vehicle presets with every constant, its unit and its source.
    Vehicles(vehicles::Args),
    /// Write finished runs (skein run, skein compare, skein launch directories) as
    /// MCAP files with ROS 2 messages, for Foxglove, PlotJuggler, Rerun and ros2
    /// bag (docs/logs.md).
    Export(export::Args),
    /// One UAV as its own real-time process over Zenoh (`skein agent SCENARIO --uav
    /// ID --key FILE ...`; provided by the skein-runtime executable, docs/runtime.md).
    #[command(disable_help_flag = true)]
    Agent(runtime::Args),
    /// Every UAV of a scenario as its own agent process on this machine (`skein
    /// launch SCENARIO ...`; provided by the skein-runtime executable).
    #[command(disable_help_flag = true)]
    Launch(runtime::Args),
    /// A scenario's UAVs as simulated MAVLink vehicles in real time (`skein serve
    /// SCENARIO --base-port P --mode auto|hold`; provided by skein-runtime).
    #[command(disable_help_flag = true)]
    Serve(runtime::Args),
}

/// The `skein` executable flying the laws of `registry`: it becomes the
/// process's registry (the scenario parser, the engine, every command and the
/// runtime executable it forwards to read it), then the command line is parsed
/// and run. Errors exit 2.
pub fn main_with(registry: skein_sim::laws::Registry) -> ExitCode {
    skein_sim::laws::install(registry);
    let result = match Cli::parse().command {
        Command::Run(a) => a.exec(),
        Command::Plot(a) => plots::plot(&a.dir),
        Command::Report(a) => plots::report(&a.dir),
        Command::Paper(a) => a.exec(),
        Command::Validate(a) => a.exec(),
        Command::Bench(a) => a.exec(),
        Command::Design(a) => a.exec(),
        Command::Sweep(a) => a.exec(),
        Command::Merge(a) => a.exec(),
        Command::Compare(a) => a.exec(),
        Command::Vehicles(a) => a.exec(),
        Command::Export(a) => a.exec(),
        Command::Agent(a) => runtime::forward("agent", &a.args),
        Command::Launch(a) => runtime::forward("launch", &a.args),
        Command::Serve(a) => runtime::forward("serve", &a.args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("skein: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
