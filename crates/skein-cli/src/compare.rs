//! `skein compare SCENARIO --controllers A,B,…`: the same scenario, seed and
//! disturbances under several controllers, side by side: energy per UAV and its
//! parts, formation error, messages and inter-event times (compare.csv,
//! compare.md, compare.json), and each run's own outputs in a subdirectory.

use anyhow::{Context, Result};
use serde_json::json;
use skein_formation::{SelfTriggerRule, TriggerMode};
use skein_sim::Outcome;
use skein_sim::{ControllerKind, Scenario, Simulation, Summary};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The controllers `skein compare` knows, with what each one is.
pub const CONTROLLERS: [(&str, &str); 7] = [
    (
        "self",
        "the paper's formation law, Skein's predictive self-trigger",
    ),
    (
        "self-paper",
        "the paper's formation law, the paper's self-trigger (Eqs 25–28)",
    ),
    (
        "event",
        "the paper's formation law, event trigger (Eqs 19–20), monitoring every step",
    ),
    (
        "periodic",
        "the paper's formation law, periodic messages at periodic_rate_hz",
    ),
    (
        "continuous",
        "the paper's formation law with continuous communication (every control step)",
    ),
    (
        "leader-follower",
        "conventional leader–follower: PID following the parent's state, sent every control step",
    ),
    (
        "pid",
        "each UAV's PID on the pre-planned reference, no communication",
    ),
];

/// The scenario under controller `label`.
pub fn with_controller(base: &Scenario, label: &str) -> Result<Scenario> {
    let mut s = base.clone();
    let f = &mut s.controller.formation;
    let periodic = match base.controller.formation.trigger.mode {
        TriggerMode::Periodic { rate_hz } => rate_hz,
        _ => 100.0,
    };
    match label {
        "self" => {
            s.controller.kind = ControllerKind::Formation;
            f.trigger.mode = TriggerMode::SelfTriggered(SelfTriggerRule::Predictive);
        }
        "self-paper" => {
            s.controller.kind = ControllerKind::Formation;
            f.trigger.mode = TriggerMode::SelfTriggered(SelfTriggerRule::Paper);
        }
        "event" => {
            s.controller.kind = ControllerKind::Formation;
            f.trigger.mode = TriggerMode::Event { use_h2: false };
        }
        "periodic" => {
            s.controller.kind = ControllerKind::Formation;
            f.trigger.mode = TriggerMode::Periodic { rate_hz: periodic };
        }
        "continuous" => {
            s.controller.kind = ControllerKind::Formation;
            f.trigger.mode = TriggerMode::Continuous;
        }
        "leader-follower" => s.controller.kind = ControllerKind::LeaderFollower,
        "pid" => s.controller.kind = ControllerKind::PositionPid,
        other => anyhow::bail!(
            "--controllers: unknown controller {other:?}; known: {}",
            CONTROLLERS
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
    Ok(s)
}

/// One row of the table: a UAV (or `all`) under one controller.
fn rows(label: &str, s: &Summary) -> Vec<serde_json::Value> {
    let mut out: Vec<serde_json::Value> = s
        .uavs
        .iter()
        .map(|u| {
            json!({
                "controller": label,
                "uav": u.id.to_string(),
                "status": s.status,
                "energy_j": u.energy_j,
                "energy_rotor_shaft_j": u.energy_rotor_shaft_j,
                "energy_drive_loss_j": u.energy_drive_loss_j,
                "energy_avionics_j": u.energy_avionics_j,
                "energy_radio_tx_j": u.energy_radio_tx_j,
                "energy_radio_rx_j": u.energy_radio_rx_j,
                "mean_power_w": u.mean_power_w,
                "formation_error_ss_max_m": u.formation_error_ss_max_m,
                "formation_error_ss_rms_m": u.formation_error_ss_rms_m,
                "formation_error_max_m": u.formation_error_max_m,
                "transmissions": u.transmissions.unwrap_or(0),
                "messages_per_s": u.transmissions.unwrap_or(0) as f64 / s.simulated_s.max(1e-9),
                "triggers": u.triggers,
                "min_inter_event_s": u.min_inter_event_s,
                "mean_inter_event_s": u.mean_inter_event_s,
            })
        })
        .collect();
    let sum = |f: &dyn Fn(&skein_sim::UavSummary) -> f64| s.uavs.iter().map(f).sum::<f64>();
    let max = |f: &dyn Fn(&skein_sim::UavSummary) -> Option<f64>| {
        s.uavs
            .iter()
            .filter_map(f)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    out.push(json!({
        "controller": label,
        "uav": "all",
        "status": s.status,
        "energy_j": sum(&|u| u.energy_j),
        "energy_rotor_shaft_j": sum(&|u| u.energy_rotor_shaft_j),
        "energy_drive_loss_j": sum(&|u| u.energy_drive_loss_j),
        "energy_avionics_j": sum(&|u| u.energy_avionics_j),
        "energy_radio_tx_j": sum(&|u| u.energy_radio_tx_j),
        "energy_radio_rx_j": sum(&|u| u.energy_radio_rx_j),
        "mean_power_w": sum(&|u| u.mean_power_w),
        "formation_error_ss_max_m": max(&|u| u.formation_error_ss_max_m),
        "formation_error_ss_rms_m": s.formation.as_ref().and_then(|f| f.formation_error_ss_rms_m),
        "formation_error_max_m": max(&|u| Some(u.formation_error_max_m)),
        "transmissions": sum(&|u| u.transmissions.unwrap_or(0) as f64) as u64,
        "messages_per_s": sum(&|u| u.transmissions.unwrap_or(0) as f64) / s.simulated_s.max(1e-9),
        "triggers": s.uavs.iter().map(|u| u.triggers.unwrap_or(0)).sum::<u64>(),
        "min_inter_event_s": s.uavs.iter().filter_map(|u| u.min_inter_event_s).fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x)))),
        "mean_inter_event_s": serde_json::Value::Null,
    }));
    out
}

const COLUMNS: [&str; 18] = [
    "controller",
    "uav",
    "status",
    "energy_j",
    "energy_rotor_shaft_j",
    "energy_drive_loss_j",
    "energy_avionics_j",
    "energy_radio_tx_j",
    "energy_radio_rx_j",
    "mean_power_w",
    "formation_error_ss_max_m",
    "formation_error_ss_rms_m",
    "formation_error_max_m",
    "transmissions",
    "messages_per_s",
    "triggers",
    "min_inter_event_s",
    "mean_inter_event_s",
];

fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn md_num(v: &serde_json::Value, digits: usize) -> String {
    v.as_f64()
        .map_or_else(|| "—".to_string(), |x| format!("{x:.digits$}"))
}

pub fn compare(
    path: &Path,
    controllers: &[String],
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<ExitCode> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let base = skein_io::parse_scenario(&text, path)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-compare", base.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    // Every controller name is checked before anything runs.
    let scenarios: Vec<Scenario> = controllers
        .iter()
        .map(|label| with_controller(&base, label))
        .collect::<Result<_>>()?;
    let mut table: Vec<serde_json::Value> = Vec::new();
    let mut all_completed = true;
    for (label, scenario) in controllers.iter().zip(scenarios) {
        let dir = out.join(label);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        std::fs::write(
            dir.join("scenario.toml"),
            format!("# skein compare ran this file with controller \"{label}\"\n{text}"),
        )
        .with_context(|| format!("{}: cannot write", dir.display()))?;
        let sim = Simulation::new(scenario).map_err(|e| {
            anyhow::anyhow!(
                "{} (controller {label}): field `{}`: {}",
                path.display(),
                e.field,
                e.message
            )
        })?;
        let (summary, wall_s) = crate::execute(sim, &dir, quiet)?;
        all_completed &= summary.status == Outcome::Completed;
        if !quiet {
            eprintln!(
                "{label}: {} in {wall_s:.1} s ({})",
                summary.status,
                dir.display()
            );
        }
        table.extend(rows(label, &summary));
    }

    let mut csv = COLUMNS.join(",") + "\n";
    for r in &table {
        let line: Vec<String> = COLUMNS.iter().map(|c| cell(&r[*c])).collect();
        let _ = writeln!(csv, "{}", line.join(","));
    }
    std::fs::write(out.join("compare.csv"), csv).context("cannot write compare.csv")?;

    let reference = table
        .iter()
        .find(|r| r["uav"] == "all")
        .and_then(|r| r["energy_j"].as_f64());
    let mut md = format!(
        "Scenario `{}` (seed {}), {} s, {} plant, vehicle {}.\n\n| controller | UAV | energy [J] | rotor shafts [J] | drive losses [J] | avionics [J] | radio tx / rx [J] | mean power [W] | energy vs {} | steady-state error max / rms [m] | messages / s | mean inter-event [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        base.name,
        base.seed,
        base.duration_s,
        base.sim.plant.name(),
        base.vehicle_preset.name(),
        controllers.first().map_or("", |s| s.as_str()),
    );
    for r in &table {
        let ratio = match (r["uav"] == "all", reference, r["energy_j"].as_f64()) {
            (true, Some(r0), Some(e)) => format!("{:+.2} %", 100.0 * (e / r0 - 1.0)),
            _ => String::new(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} | {ratio} | {} / {} | {} | {} |",
            cell(&r["controller"]),
            cell(&r["uav"]),
            md_num(&r["energy_j"], 0),
            md_num(&r["energy_rotor_shaft_j"], 0),
            md_num(&r["energy_drive_loss_j"], 0),
            md_num(&r["energy_avionics_j"], 0),
            md_num(&r["energy_radio_tx_j"], 2),
            md_num(&r["energy_radio_rx_j"], 2),
            md_num(&r["mean_power_w"], 1),
            md_num(&r["formation_error_ss_max_m"], 3),
            md_num(&r["formation_error_ss_rms_m"], 3),
            md_num(&r["messages_per_s"], 1),
            md_num(&r["mean_inter_event_s"], 3),
        );
    }
    std::fs::write(out.join("compare.md"), &md).context("cannot write compare.md")?;
    let doc = json!({
        "scenario": base.name,
        "seed": base.seed,
        "controllers": controllers,
        "descriptions": controllers.iter().map(|c| {
            CONTROLLERS.iter().find(|(n, _)| n == c).map_or("", |(_, d)| *d)
        }).collect::<Vec<_>>(),
        "rows": table,
    });
    std::fs::write(
        out.join("compare.json"),
        serde_json::to_string_pretty(&doc)? + "\n",
    )
    .context("cannot write compare.json")?;
    if !quiet {
        println!("{md}");
        println!(
            "wrote {}/compare.csv, compare.md, compare.json and one directory per controller",
            out.display()
        );
    }
    Ok(if all_completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
