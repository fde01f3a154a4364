//! `skein`: run, validate and benchmark formation-flight scenarios.

mod bench;
mod campaign;
mod compare;
mod plots;
mod sweep;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use skein_io::{load_scenario, write_summary_atomic, CsvTrajectoryWriter};
use skein_sim::Outcome;
use skein_sim::{Simulation, Summary};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "skein", version, about = "Cooperative formation flight of UAVs: simulate, validate and benchmark scenarios", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario to completion and write trajectory.csv and summary.json.
    Run {
        /// Scenario file (TOML, schema = 1).
        scenario: PathBuf,
        /// Output directory [default: out/<scenario name>].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// No progress bar and no printed summary.
        #[arg(long, short)]
        quiet: bool,
        /// Draw the figures (DIR/figures) and write DIR/report.html at the end.
        #[arg(long)]
        plots: bool,
        /// Run in real time with every UAV a MAVLink system on
        /// udpin:127.0.0.1:PORT+i (default PORT 14540), for ground stations and
        /// scripts to watch and take over (`skein serve`; docs/mavlink.md).
        #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "14540",
              conflicts_with_all = ["seed", "plots"])]
        mavlink: Option<u16>,
    },
    /// Draw the figures of a finished run (or of a `skein compare` directory) as
    /// SVG and PNG into DIR/figures.
    Plot { dir: PathBuf },
    /// Write DIR/report.html: one self-contained page with the figures, the
    /// summary tables and the scenario.
    Report { dir: PathBuf },
    /// Run every paper scenario and write the figure for each of the paper's Figs
    /// 2–9 (DIR/figures) and one report (DIR/report.html).
    Paper {
        /// Output directory.
        #[arg(long, default_value = "out/paper")]
        out: PathBuf,
        /// Where the shipped scenarios are.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
        #[arg(long, short)]
        quiet: bool,
    },
    /// Check a scenario file without running it.
    Validate {
        /// Scenario file (TOML, schema = 1).
        scenario: PathBuf,
    },
    /// Measure plant-only and full-stack agent steps per second in one run.
    Bench {
        /// Seconds to spend on each measurement.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// Scenario for the full-stack measurement [default: the built-in single-waypoints].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Scale test instead: formations of these sizes (comma-separated) on a sparse
        /// random graph, formation controller, hover.
        #[arg(long, value_delimiter = ',')]
        uavs: Option<Vec<usize>>,
        /// Plant for the scale test: quadrotor or double-integrator.
        #[arg(long, default_value = "quadrotor")]
        plant: String,
    },
    /// Print the formation design of a scenario (Riccati solution, gains, checks) as JSON.
    Design {
        /// Scenario file (TOML, schema = 1).
        scenario: PathBuf,
    },
    /// With --seeds N: a Monte Carlo campaign of the scenario over N seeds on all
    /// cores (runs.csv, aggregate.csv, aggregate.json). Without it: the tolerance
    /// map, the largest periodic-attack duty each denial estimator tolerates, by
    /// simulation and exactly (Floquet) on the double-integrator model
    /// (tolerance.csv).
    Sweep {
        /// A scenario file; for the tolerance map, a formation scenario whose
        /// [attack] section is replaced by periodic attacks.
        scenario: PathBuf,
        /// Tolerance map: attack periods in seconds (comma-separated).
        #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
        periods: Vec<f64>,
        /// Campaign: run this many seeds.
        #[arg(long)]
        seeds: Option<u64>,
        /// Campaign: first seed.
        #[arg(long, default_value_t = 1)]
        first_seed: u64,
        /// Campaign: vary a parameter, NAME=LO:HI:COUNT (evenly spaced, ends
        /// included) or NAME=VALUE; repeat for a grid. Names: eta1, xi1, q_weight,
        /// observer_omega_rad_s, latency_ms, loss, wind_x_mps, wind_y_mps, mass_scale,
        /// inertia_scale, position_noise_m,
        /// influence_range_m, safety_distance_m, repulsion_gain, cbf_rate_per_s.
        #[arg(long)]
        vary: Vec<campaign::Vary>,
        /// Campaign: run only shard K of N (0-based, runs whose index is K mod N);
        /// combine the shards with `skein merge`.
        #[arg(long)]
        shard: Option<campaign::Shard>,
        /// Output directory [default: out/<scenario name>-sweep or -campaign].
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Combine the shards of one campaign (`skein sweep … --shard K/N`) into the
    /// outputs of the unsharded campaign.
    Merge {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// The shards' output directories.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Run one scenario under several controllers (same seed and disturbances) and
    /// tabulate energy and its parts, formation error and messages (compare.csv,
    /// compare.md, compare.json, one output directory per controller).
    Compare {
        scenario: PathBuf,
        /// Comma-separated: self, self-paper, event, periodic, continuous,
        /// leader-follower, pid.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "self,continuous,leader-follower"
        )]
        controllers: Vec<String>,
        /// Output directory [default: out/<scenario name>-compare].
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        quiet: bool,
    },
    /// List the vehicle presets with every constant, its unit and its source.
    Vehicles,
    /// One UAV as its own real-time process over Zenoh (`skein agent SCENARIO --uav
    /// ID --key FILE ...`; provided by the skein-runtime executable, docs/runtime.md).
    #[command(disable_help_flag = true)]
    Agent {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Every UAV of a scenario as its own agent process on this machine (`skein
    /// launch SCENARIO ...`; provided by the skein-runtime executable).
    #[command(disable_help_flag = true)]
    Launch {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// A scenario's UAVs as simulated MAVLink vehicles in real time (`skein serve
    /// SCENARIO --base-port P --mode auto|hold`; provided by skein-runtime).
    #[command(disable_help_flag = true)]
    Serve {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            scenario,
            out,
            seed,
            quiet,
            plots,
            mavlink: None,
        } => run(&scenario, out, seed, quiet, plots),
        Command::Run {
            scenario,
            out,
            mavlink: Some(port),
            ..
        } => {
            let mut args = vec![
                scenario.display().to_string(),
                "--base-port".into(),
                port.to_string(),
                "--mode".into(),
                "auto".into(),
            ];
            if let Some(out) = out {
                args.extend(["--out".into(), out.display().to_string()]);
            }
            runtime("serve", &args)
        }
        Command::Plot { dir } => plots::plot(&dir),
        Command::Report { dir } => plots::report(&dir),
        Command::Paper {
            out,
            scenarios,
            quiet,
        } => plots::paper(&scenarios, &out, quiet),
        Command::Validate { scenario } => validate(&scenario),
        Command::Bench {
            seconds,
            scenario,
            uavs: None,
            ..
        } => bench::bench(seconds, scenario.as_deref()),
        Command::Bench {
            seconds,
            uavs: Some(sizes),
            plant,
            ..
        } => bench::scale(seconds, &sizes, &plant),
        Command::Design { scenario } => design(&scenario),
        Command::Sweep {
            scenario,
            periods,
            seeds: Some(count),
            first_seed,
            vary,
            shard,
            out,
            quiet,
        } => {
            let _ = periods;
            load_scenario(&scenario)
                .map_err(anyhow::Error::from)
                .and_then(|base| {
                    campaign::campaign(&scenario, &base, first_seed, count, vary, shard, out, quiet)
                })
        }
        Command::Merge { out, shards } => campaign::merge(&out, &shards),
        Command::Sweep {
            scenario,
            periods,
            seeds: None,
            out,
            ..
        } => sweep::sweep(&scenario, &periods, out),
        Command::Compare {
            scenario,
            controllers,
            out,
            quiet,
        } => compare::compare(&scenario, &controllers, out, quiet),
        Command::Vehicles => {
            vehicles();
            Ok(ExitCode::SUCCESS)
        }
        Command::Agent { args } => runtime("agent", &args),
        Command::Launch { args } => runtime("launch", &args),
        Command::Serve { args } => runtime("serve", &args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("skein: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// `skein agent` and `skein launch` run the skein-runtime executable, which holds
/// the Zenoh dependency so that this one builds without it (ARCHITECTURE.md). It is
/// looked for next to this executable, then on the PATH.
fn runtime(command: &str, args: &[String]) -> Result<ExitCode> {
    let name = format!("skein-runtime{}", std::env::consts::EXE_SUFFIX);
    let beside = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(&name)))
        .filter(|p| p.is_file());
    let exe = beside.unwrap_or_else(|| PathBuf::from(&name));
    let status = std::process::Command::new(&exe)
        .arg(command)
        .args(args)
        .status()
        .map_err(|e| {
            anyhow::anyhow!(
                "`skein {command}` needs the skein-runtime executable ({e}); build it with \
                 `cargo build --release -p skein-runtime` (it lands next to `skein`) or install \
                 it with `cargo install --path crates/skein-runtime`"
            )
        })?;
    Ok(match status.code() {
        Some(c) => ExitCode::from(u8::try_from(c).unwrap_or(2)),
        None => ExitCode::from(2),
    })
}

fn design(path: &Path) -> Result<ExitCode> {
    let scenario = load_scenario(path)?;
    let graph = scenario
        .graph()
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    let d = scenario
        .formation_design()
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    // The vehicle's inner loop against the consensus loop's fastest mode
    // (docs/robustness.md); a design below the margin is refused as `skein run`
    // would refuse it, after its numbers are printed.
    let inner_bw = skein_vehicle::inner::inner_loop_bandwidth_radps(&scenario.vehicle);
    let outer_fastest = d.fastest_mode_radps;
    let refused = scenario.validate().err();
    let f = &scenario.controller.formation;
    let chosen = f.choose.names();
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    let json = serde_json::json!({
        "scenario": scenario.name,
        "uavs": graph.ids(),
        "links": graph.link_count(),
        "P": rows(&d.p),
        "K1": rows(&d.k1),
        "H": rows(&d.h),
        "eig_M": d.eig_m.iter().map(|l| serde_json::json!({"re": l.re, "im": l.im})).collect::<Vec<_>>(),
        "eta1": d.gains.eta1,
        "q_weight": d.gains.q_weight,
        "chosen_gains": chosen,
        "observer_input": f.observer_input.name(),
        "eta1_min": d.eta1_min,
        "gain_condition_holds": d.gain_condition_holds(),
        "norm_A_minus_HC": d.norm_a_minus_hc,
        "norm_BBtP": d.norm_bbt_p,
        "norm_H": d.norm_h,
        "tau2_s": d.tau2_s,
        "closed_loop_max_real_eig": d.closed_loop_max_real_eig,
        "riccati_residual": d.riccati_residual,
        "inner_bandwidth_radps": inner_bw,
        "consensus_fastest_mode_radps": d.fastest_mode_radps,
        "observer_omega_rad_s": d.gains.observer_omega_radps,
        "outer_fastest_mode_radps": outer_fastest,
        "separation_ratio": outer_fastest.map(|o| inner_bw / o),
        "min_damping": scenario.actuation_lag().and_then(|lag| d.min_damping_with_lag(&lag)),
        "min_damping_margin": skein_formation::design::MIN_DAMPING,
        "observer_separation_margin": skein_formation::design::OBSERVER_SEPARATION_MARGIN,
        "inner_to_observer_ratio": inner_bw / d.gains.observer_omega_radps,
        "refused": refused.as_ref().map(|e| format!("field `{}`: {}", e.field, e.message)),
    });
    println!("{}", serde_json::to_string_pretty(&json)?);
    if let Some(e) = refused {
        eprintln!("{}: field `{}`: {}", path.display(), e.field, e.message);
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

fn validate(path: &Path) -> Result<ExitCode> {
    let scenario = load_scenario(path)?;
    // Building the engine checks what only the models can check.
    Simulation::new(scenario.clone())
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    println!(
        "{}: ok — \"{}\", {} UAV(s), {} s on the {} plant, vehicle {}",
        path.display(),
        scenario.name,
        scenario.uavs.len(),
        scenario.duration_s,
        scenario.sim.plant.name(),
        scenario.vehicle_preset.name()
    );
    Ok(ExitCode::SUCCESS)
}

fn run(
    path: &Path,
    out: Option<PathBuf>,
    seed: Option<u64>,
    quiet: bool,
    plots: bool,
) -> Result<ExitCode> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut scenario = skein_io::parse_scenario(&text, path)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create output directory", out.display()))?;
    std::fs::write(out.join("scenario.toml"), &text)
        .with_context(|| format!("{}: cannot write scenario copy", out.display()))?;
    let sim = Simulation::new(scenario)
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    let (summary, elapsed) = execute(sim, &out, quiet)?;
    if !quiet {
        print_summary(&summary, elapsed, &out);
    }
    if plots {
        plots::report(&out)?;
    }
    Ok(if summary.status == Outcome::Completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Runs `sim` to the end with a progress bar, streaming trajectory.csv and events.csv
/// into `out` and writing summary.json there (also when a write fails or the run is
/// interrupted by Ctrl-C or SIGTERM). Returns the summary and the wall time.
pub(crate) fn execute(mut sim: Simulation, out: &Path, quiet: bool) -> Result<(Summary, f64)> {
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
    let summary_path = out.join("summary.json");
    let mut writer = CsvTrajectoryWriter::create_with_events(
        &out.join("trajectory.csv"),
        &out.join("events.csv"),
    )?;
    let stop = stop_flag();
    let wall = Instant::now();
    let result = sim.run(&mut writer, |t| {
        bar.set_position((1000.0 * t / duration) as u64);
        !stop.load(Ordering::SeqCst)
    });
    bar.finish_and_clear();
    let elapsed = wall.elapsed().as_secs_f64();
    let summary = match result {
        Ok(summary) => {
            writer.finish()?;
            summary
        }
        Err(e) => {
            // Keep what was written and say why the run stopped.
            let mut summary = sim.summary();
            summary.status = Outcome::Aborted;
            summary.status_detail = Some(e.to_string());
            let _ = writer.finish();
            write_summary_atomic(&summary_path, &summary)?;
            return Err(e.into());
        }
    };
    write_summary_atomic(&summary_path, &summary)?;
    Ok((summary, elapsed))
}

/// Set by Ctrl-C or SIGTERM: runs end cleanly, keeping the trajectory so far and
/// writing a summary. Installed once per process.
pub(crate) fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    Arc::clone(FLAG.get_or_init(|| {
        let stop = Arc::new(AtomicBool::new(false));
        let handler = Arc::clone(&stop);
        // Failing to install the handler only loses the clean stop.
        let _ = ctrlc::set_handler(move || handler.store(true, Ordering::SeqCst));
        stop
    }))
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.3} {unit}"))
}

fn print_summary(s: &Summary, wall_s: f64, out: &Path) {
    println!(
        "{} (seed {}): {} — {:.1} s simulated in {:.2} s on the {} plant, vehicle {}",
        s.scenario, s.seed, s.status, s.simulated_s, wall_s, s.plant, s.vehicle
    );
    if let Some(detail) = &s.status_detail {
        println!("  {detail}");
    }
    for u in &s.uavs {
        println!(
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
        println!(
            "  formation ({} trigger): steady-state max {}, rms {}; {} messages ({:.1} per UAV per second)",
            f.trigger,
            fmt_opt(f.formation_error_ss_max_m, "m"),
            fmt_opt(f.formation_error_ss_rms_m, "m"),
            f.transmissions_total,
            f.transmissions_per_uav_per_s
        );
    }
    for w in &s.warnings {
        println!("  warning: {w}");
    }
    println!(
        "  wrote {}/trajectory.csv, events.csv and summary.json",
        out.display()
    );
}

fn vehicles() {
    for preset in skein_vehicle::Preset::ALL {
        let params = preset.params();
        println!("{} — {}", preset.name(), preset.description());
        println!("  reference: {}", preset.reference());
        let values = params.numeric_fields();
        for src in preset.sources() {
            let value = if src.field == "frame" {
                params.frame.name().to_string()
            } else {
                values
                    .iter()
                    .find(|(n, _)| *n == src.field)
                    .map_or_else(String::new, |(_, v)| format!("{v}"))
            };
            println!(
                "  {:<28} {:>12} {:<13} {}",
                src.field, value, src.unit, src.source
            );
        }
        let e = skein_vehicle::energy::EnergyParams::for_preset(preset);
        let values = [
            ("motor_efficiency", e.motor_efficiency),
            ("esc_efficiency", e.esc_efficiency),
            ("avionics_power_w", e.avionics_power_w),
            ("radio_tx_j_per_message", e.radio_tx_j_per_message),
            ("radio_rx_j_per_message", e.radio_rx_j_per_message),
            ("battery_capacity_wh", e.battery_capacity_wh),
            ("published_hover_power_w", e.published_hover_power_w),
        ];
        println!("  energy (docs/energy.md):");
        for src in skein_vehicle::energy::EnergyParams::sources(preset) {
            let value =
                values
                    .iter()
                    .find(|(n, _)| *n == src.field)
                    .map_or_else(String::new, |(_, v)| {
                        format!("{v:.6}")
                            .trim_end_matches('0')
                            .trim_end_matches('.')
                            .to_string()
                    });
            println!(
                "  {:<28} {:>12} {:<13} {}",
                src.field, value, src.unit, src.source
            );
        }
        let g = skein_math::STANDARD_GRAVITY_MPS2;
        println!(
            "  model hover power: {:.0} W electrical ({:.0} W at the rotor shafts); published for the class: {:.0} W",
            e.hover_power_w(&params, g),
            4.0 * params.torque_coeff_nm_per_radps2 * params.hover_rotor_speed_radps(g).powi(3),
            e.published_hover_power_w
        );
        println!();
    }
}
