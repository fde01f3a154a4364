//! `skein sweep SCENARIO --seeds N`: a Monte Carlo campaign over seeds.
//!
//! Every seed redraws what the scenario leaves to chance (turbulence, noise, packet
//! loss, random attacks, the random obstacle field); the runs go to all cores
//! (rayon) and are collected in seed order, so the outputs do not depend on the
//! thread count. Outputs: `runs.csv` (one row per seed) and `aggregate.csv` /
//! `aggregate.json` (count, mean, standard deviation, 95th percentile and worst per
//! metric, plus success and collision counts).

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;
use skein_sim::{NullRecorder, Scenario, Simulation, Summary};
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Which end of a metric is the bad one.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Worst {
    High,
    Low,
}

/// The per-run metrics, in `runs.csv` column order.
const METRICS: [(&str, Worst); 11] = [
    ("simulated_s", Worst::Low),
    ("formation_error_max_m", Worst::High),
    ("formation_error_ss_max_m", Worst::High),
    ("transmissions_per_uav_per_s", Worst::High),
    ("min_obstacle_clearance_m", Worst::Low),
    ("min_separation_m", Worst::Low),
    ("min_separation_gap_m", Worst::Low),
    ("stall_events", Worst::High),
    ("reform_time_s", Worst::High),
    ("cbf_infeasible_steps", Worst::High),
    ("goal_time_s", Worst::High),
];

/// One finished run.
struct Run {
    seed: u64,
    status: &'static str,
    detail: Option<String>,
    success: Option<bool>,
    values: Vec<Option<f64>>,
}

fn max_opt(it: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    it.flatten()
        .fold(None, |m, x| Some(m.map_or(x, |m: f64| m.max(x))))
}

fn row_of(seed: u64, s: &Summary) -> Run {
    let av = s.avoidance.as_ref();
    let values = vec![
        Some(s.simulated_s),
        max_opt(s.uavs.iter().map(|u| Some(u.formation_error_max_m))),
        max_opt(s.uavs.iter().map(|u| u.formation_error_ss_max_m)),
        s.formation.as_ref().map(|f| f.transmissions_per_uav_per_s),
        av.and_then(|a| a.min_obstacle_clearance_m),
        av.and_then(|a| a.min_separation_m),
        av.and_then(|a| a.min_separation_gap_m),
        av.map(|a| a.stall_events as f64),
        av.and_then(|a| a.reform_time_s),
        av.map(|_| {
            s.uavs
                .iter()
                .map(|u| u.cbf_infeasible_steps.unwrap_or(0) as f64)
                .sum()
        }),
        max_opt(s.uavs.iter().map(|u| u.goal_time_s)),
    ];
    Run {
        seed,
        status: s.status,
        detail: s.status_detail.clone(),
        success: av.map(|a| a.success),
        values,
    }
}

/// Mean, standard deviation, 95th percentile (nearest rank) and worst.
fn stats(mut v: Vec<f64>, worst: Worst) -> serde_json::Value {
    if v.is_empty() {
        return json!({ "count": 0 });
    }
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let rank = |q: f64| v[((q * n).ceil() as usize).clamp(1, v.len()) - 1];
    let (p95, worst_value) = match worst {
        Worst::High => (rank(0.95), v[v.len() - 1]),
        Worst::Low => (rank(0.05), v[0]),
    };
    json!({
        "count": v.len(),
        "mean": mean,
        "std": var.sqrt(),
        // For metrics where low is bad, the 5th percentile.
        "p95": p95,
        "worst": worst_value,
    })
}

fn atomic_write(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// Runs seeds `first..first + count` of the scenario.
pub fn campaign(
    path: &Path,
    base: &Scenario,
    first: u64,
    count: u64,
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<ExitCode> {
    if count == 0 {
        anyhow::bail!("--seeds must be at least 1");
    }
    // Fail on a bad scenario before spending any time.
    Simulation::new(base.clone())
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-campaign", base.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(count), ProgressDrawTarget::hidden())
    } else {
        let bar = ProgressBar::new(count);
        bar.set_style(
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar.set_message(base.name.clone());
        bar
    };
    let started = std::time::Instant::now();
    let runs: Vec<Result<Run>> = (first..first + count)
        .into_par_iter()
        .map(|seed| {
            let mut s = base.clone();
            s.seed = seed;
            let mut sim = Simulation::new(s)
                .map_err(|e| anyhow::anyhow!("seed {seed}: field `{}`: {}", e.field, e.message))?;
            let Ok(summary) = sim.run(&mut NullRecorder, |_| true);
            bar.inc(1);
            Ok(row_of(seed, &summary))
        })
        .collect();
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let runs: Vec<Run> = runs.into_iter().collect::<Result<_>>()?;

    let mut csv = String::from("seed,status,success");
    for (name, _) in METRICS {
        let _ = write!(csv, ",{name}");
    }
    csv.push_str(",status_detail\n");
    for r in &runs {
        let _ = write!(
            csv,
            "{},{},{}",
            r.seed,
            r.status,
            r.success.map_or(String::new(), |b| b.to_string())
        );
        for v in &r.values {
            let _ = write!(csv, ",{}", fmt_opt(*v));
        }
        let detail = r.detail.clone().unwrap_or_default().replace('"', "'");
        let _ = writeln!(csv, ",\"{detail}\"");
    }
    atomic_write(&out.join("runs.csv"), &csv)?;

    let completed = runs.iter().filter(|r| r.status == "completed").count();
    let collisions = runs.iter().filter(|r| r.status == "collision").count();
    let judged: Vec<bool> = runs.iter().filter_map(|r| r.success).collect();
    let successes = judged.iter().filter(|&&b| b).count();
    let mut metrics = serde_json::Map::new();
    let mut agg_csv = String::from("metric,count,mean,std,p95,worst\n");
    for (k, (name, worst)) in METRICS.iter().enumerate() {
        let values: Vec<f64> = runs.iter().filter_map(|r| r.values[k]).collect();
        let st = stats(values, *worst);
        let g = |f: &str| st.get(f).map_or(String::new(), |v| v.to_string());
        let _ = writeln!(
            agg_csv,
            "{name},{},{},{},{},{}",
            g("count"),
            g("mean"),
            g("std"),
            g("p95"),
            g("worst")
        );
        metrics.insert((*name).to_string(), st);
    }
    let aggregate = json!({
        "scenario": base.name,
        "first_seed": first,
        "runs": runs.len(),
        "completed": completed,
        "collisions": collisions,
        "success_judged": judged.len(),
        "successes": successes,
        "success_rate": (!judged.is_empty()).then(|| successes as f64 / judged.len() as f64),
        "statuses": runs.iter().fold(serde_json::Map::new(), |mut m, r| {
            let c = m.get(r.status).and_then(|v| v.as_u64()).unwrap_or(0);
            m.insert(r.status.to_string(), json!(c + 1));
            m
        }),
        "metrics": metrics,
    });
    atomic_write(
        &out.join("aggregate.json"),
        &(serde_json::to_string_pretty(&aggregate)? + "\n"),
    )?;
    atomic_write(&out.join("aggregate.csv"), &agg_csv)?;
    println!(
        "{}: {} runs (seeds {first}–{}) in {wall_s:.1} s on {} threads: {completed} completed, {collisions} collisions{}",
        base.name,
        runs.len(),
        first + count - 1,
        rayon::current_num_threads(),
        if judged.is_empty() {
            String::new()
        } else {
            format!(
                ", success {successes}/{} ({:.1} %)",
                judged.len(),
                100.0 * successes as f64 / judged.len() as f64
            )
        }
    );
    println!("| metric | runs | mean | std | p95 | worst |");
    println!("|---|---|---|---|---|---|");
    for (name, _) in METRICS {
        let st = &aggregate["metrics"][name];
        if st["count"].as_u64().unwrap_or(0) == 0 {
            continue;
        }
        let f = |k: &str| st[k].as_f64().map_or("—".into(), |x| format!("{x:.4}"));
        println!(
            "| {name} | {} | {} | {} | {} | {} |",
            st["count"],
            f("mean"),
            f("std"),
            f("p95"),
            f("worst")
        );
    }
    println!(
        "wrote {}, aggregate.csv and aggregate.json",
        out.join("runs.csv").display()
    );
    Ok(ExitCode::SUCCESS)
}
