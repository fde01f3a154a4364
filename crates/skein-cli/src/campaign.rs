//! `skein sweep SCENARIO --seeds N [--vary NAME=LO:HI:COUNT]… [--shard K/N]`: a
//! Monte Carlo campaign over seeds and parameter values; `skein merge` combines the
//! shards of one campaign.
//!
//! Every seed redraws what the scenario leaves to chance (turbulence, noise, packet
//! loss, random attacks, the random obstacle field). The runs are the Cartesian
//! product of the parameter values and the seeds, in a fixed order; they go to all
//! cores (rayon) and are collected in that order, so the outputs do not depend on
//! the thread count. A shard K/N takes the runs whose index is K modulo N. Outputs:
//! `runs.csv` (one row per run), `aggregate.csv` / `aggregate.json` (per group of
//! parameter values: count, mean, standard deviation, 95th percentile and worst per
//! metric, success and collision counts) and `campaign.json` (what ran). The
//! aggregates are computed from the rows exactly as `runs.csv` stores them, so a
//! merge of shards reproduces the single run byte for byte.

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
const METRICS: [(&str, Worst); 13] = [
    ("simulated_s", Worst::Low),
    ("formation_error_max_m", Worst::High),
    ("formation_error_ss_max_m", Worst::High),
    ("formation_error_ss_rms_m", Worst::High),
    ("transmissions_per_uav_per_s", Worst::High),
    ("energy_per_uav_j", Worst::High),
    ("min_obstacle_clearance_m", Worst::Low),
    ("min_separation_m", Worst::Low),
    ("min_separation_gap_m", Worst::Low),
    ("stall_events", Worst::High),
    ("reform_time_s", Worst::High),
    ("cbf_infeasible_steps", Worst::High),
    ("goal_time_s", Worst::High),
];

/// A scenario parameter a campaign can vary, and how to set it.
struct Knob {
    name: &'static str,
    /// The scenario field it sets (documentation).
    #[allow(dead_code)]
    help: &'static str,
    set: fn(&mut Scenario, f64),
}

const KNOBS: [Knob; 16] = [
    Knob {
        name: "eta1",
        help: "controller.eta1",
        set: |s, v| {
            s.controller.formation.gains.eta1 = v;
            s.controller.formation.choose.eta1 = false;
        },
    },
    Knob {
        name: "xi1",
        help: "controller.xi1",
        set: |s, v| s.controller.formation.gains.xi1 = v,
    },
    Knob {
        name: "q_weight",
        help: "controller.q_weight",
        set: |s, v| {
            s.controller.formation.gains.q_weight = v;
            s.controller.formation.choose.q_weight = false;
        },
    },
    Knob {
        name: "observer_omega_rad_s",
        help: "controller.observer_omega_rad_s",
        set: |s, v| s.controller.formation.gains.observer_omega_radps = v,
    },
    Knob {
        name: "latency_ms",
        help: "network.latency_ms",
        set: |s, v| s.network.latency_s = v / 1000.0,
    },
    Knob {
        name: "loss",
        help: "network.loss",
        set: |s, v| s.network.loss = v,
    },
    Knob {
        name: "wind_x_mps",
        help: "disturbance.wind_mps[0]",
        set: |s, v| s.disturbance.wind_mps.x = v,
    },
    Knob {
        name: "mass_scale",
        help: "disturbance.mass_scale",
        set: |s, v| s.disturbance.mass_scale = v,
    },
    Knob {
        name: "wind_y_mps",
        help: "disturbance.wind_mps[1]",
        set: |s, v| s.disturbance.wind_mps.y = v,
    },
    Knob {
        name: "inertia_scale",
        help: "disturbance.inertia_scale",
        set: |s, v| s.disturbance.inertia_scale = v,
    },
    Knob {
        name: "position_noise_m",
        help: "disturbance.position_noise_m",
        set: |s, v| s.disturbance.position_noise_m = v,
    },
    Knob {
        name: "position_latency_ms",
        help: "disturbance.position_latency_ms",
        set: |s, v| s.disturbance.position_latency_ms = v,
    },
    Knob {
        name: "influence_range_m",
        help: "avoidance.influence_range_m",
        set: |s, v| s.avoidance.config.influence_range_m = v,
    },
    Knob {
        name: "safety_distance_m",
        help: "avoidance.safety_distance_m",
        set: |s, v| s.avoidance.config.safety_distance_m = v,
    },
    Knob {
        name: "repulsion_gain",
        help: "avoidance.repulsion_gain",
        set: |s, v| s.avoidance.config.repulsion_gain = v,
    },
    Knob {
        name: "cbf_rate_per_s",
        help: "avoidance.cbf_rate_per_s",
        set: |s, v| s.avoidance.config.cbf_rate_per_s = v,
    },
];

/// `NAME=LO:HI:COUNT`, evenly spaced, ends included.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    pub name: String,
    pub values: Vec<f64>,
}

impl std::str::FromStr for Vary {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let known = || KNOBS.iter().map(|k| k.name).collect::<Vec<_>>().join(", ");
        let (name, range) = s
            .split_once('=')
            .ok_or_else(|| format!("{s:?}: expected NAME=LO:HI:COUNT"))?;
        if !KNOBS.iter().any(|k| k.name == name) {
            return Err(format!("unknown parameter {name:?}; known: {}", known()));
        }
        let parts: Vec<&str> = range.split(':').collect();
        let bad = || format!("{s:?}: expected NAME=LO:HI:COUNT with numbers");
        let values = match parts.as_slice() {
            [v] => vec![v.parse::<f64>().map_err(|_| bad())?],
            [lo, hi, n] => {
                let (lo, hi): (f64, f64) = (
                    lo.parse().map_err(|_| bad())?,
                    hi.parse().map_err(|_| bad())?,
                );
                let n: usize = n.parse().map_err(|_| bad())?;
                if n == 0 || !lo.is_finite() || !hi.is_finite() {
                    return Err(bad());
                }
                if n == 1 {
                    vec![lo]
                } else {
                    (0..n)
                        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
                        .collect()
                }
            }
            _ => return Err(bad()),
        };
        Ok(Vary {
            name: name.to_string(),
            values,
        })
    }
}

/// `K/N`: this process runs shard K (0-based) of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected K/N"))?;
        let (index, count): (u64, u64) = (
            k.parse().map_err(|_| format!("{s:?}: K is not a number"))?,
            n.parse().map_err(|_| format!("{s:?}: N is not a number"))?,
        );
        if count == 0 || index >= count {
            return Err(format!("{s:?}: need 0 ≤ K < N"));
        }
        Ok(Shard { index, count })
    }
}

/// One finished run, as `runs.csv` stores it.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    index: u64,
    group: usize,
    seed: u64,
    status: String,
    success: Option<bool>,
    values: Vec<Option<f64>>,
    detail: String,
}

fn max_opt(it: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    it.flatten()
        .fold(None, |m, x| Some(m.map_or(x, |m: f64| m.max(x))))
}

fn row_of(index: u64, group: usize, seed: u64, s: &Summary) -> Row {
    let av = s.avoidance.as_ref();
    let values = vec![
        Some(s.simulated_s),
        max_opt(s.uavs.iter().map(|u| Some(u.formation_error_max_m))),
        max_opt(s.uavs.iter().map(|u| u.formation_error_ss_max_m)),
        s.formation
            .as_ref()
            .and_then(|f| f.formation_error_ss_rms_m),
        s.formation.as_ref().map(|f| f.transmissions_per_uav_per_s),
        Some(s.uavs.iter().map(|u| u.energy_j).sum::<f64>() / s.uavs.len().max(1) as f64),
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
    Row {
        index,
        group,
        seed,
        status: s.status.to_string(),
        success: av.map(|a| a.success),
        values,
        detail: s
            .status_detail
            .clone()
            .unwrap_or_default()
            .replace(['"', ','], ";"),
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

/// What a campaign is: enough to rebuild its list of runs, and to check shards.
#[derive(Debug, Clone, PartialEq)]
struct Plan {
    scenario: String,
    first_seed: u64,
    seeds: u64,
    vary: Vec<Vary>,
    shard: Option<Shard>,
}

impl Plan {
    /// Parameter values of every group (the Cartesian product, first knob slowest).
    fn groups(&self) -> Vec<Vec<f64>> {
        let mut groups = vec![Vec::new()];
        for v in &self.vary {
            groups = groups
                .into_iter()
                .flat_map(|g| {
                    v.values.iter().map(move |x| {
                        let mut g = g.clone();
                        g.push(*x);
                        g
                    })
                })
                .collect();
        }
        groups
    }

    fn total_runs(&self) -> u64 {
        self.groups().len() as u64 * self.seeds
    }

    fn to_json(&self) -> serde_json::Value {
        json!({
            "scenario": self.scenario,
            "first_seed": self.first_seed,
            "seeds": self.seeds,
            "vary": self.vary.iter().map(|v| json!({"name": v.name, "values": v.values})).collect::<Vec<_>>(),
            "shard": self.shard.map(|s| json!({"index": s.index, "count": s.count})),
            "runs_total": self.total_runs(),
        })
    }

    fn from_json(v: &serde_json::Value) -> Option<Self> {
        Some(Plan {
            scenario: v["scenario"].as_str()?.to_string(),
            first_seed: v["first_seed"].as_u64()?,
            seeds: v["seeds"].as_u64()?,
            vary: v["vary"]
                .as_array()?
                .iter()
                .map(|x| {
                    Some(Vary {
                        name: x["name"].as_str()?.to_string(),
                        values: x["values"]
                            .as_array()?
                            .iter()
                            .filter_map(|f| f.as_f64())
                            .collect(),
                    })
                })
                .collect::<Option<Vec<_>>>()?,
            shard: v["shard"].as_object().and_then(|s| {
                Some(Shard {
                    index: s.get("index")?.as_u64()?,
                    count: s.get("count")?.as_u64()?,
                })
            }),
        })
    }
}

fn csv_text(plan: &Plan, rows: &[Row]) -> String {
    let mut csv = String::from("run,seed");
    for v in &plan.vary {
        let _ = write!(csv, ",{}", v.name);
    }
    csv.push_str(",status,success");
    for (name, _) in METRICS {
        let _ = write!(csv, ",{name}");
    }
    csv.push_str(",status_detail\n");
    let groups = plan.groups();
    for r in rows {
        let _ = write!(csv, "{},{}", r.index, r.seed);
        for x in &groups[r.group] {
            let _ = write!(csv, ",{x}");
        }
        let _ = write!(
            csv,
            ",{},{}",
            r.status,
            r.success.map_or(String::new(), |b| b.to_string())
        );
        for v in &r.values {
            let _ = write!(csv, ",{}", fmt_opt(*v));
        }
        let _ = writeln!(csv, ",{}", r.detail);
    }
    csv
}

/// Reads `runs.csv` back (the inverse of [`csv_text`]).
fn parse_rows(plan: &Plan, text: &str, path: &Path) -> Result<Vec<Row>> {
    let groups = plan.groups();
    let nv = plan.vary.len();
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let want = 4 + nv + METRICS.len() + 1;
        if c.len() != want {
            anyhow::bail!(
                "{}: line {}: {} fields, expected {want}",
                path.display(),
                n + 1,
                c.len()
            );
        }
        let bad = || anyhow::anyhow!("{}: line {}: malformed", path.display(), n + 1);
        let index: u64 = c[0].parse().map_err(|_| bad())?;
        let seed: u64 = c[1].parse().map_err(|_| bad())?;
        let group = (index / plan.seeds) as usize;
        if group >= groups.len() {
            return Err(bad());
        }
        let values = c[4 + nv..4 + nv + METRICS.len()]
            .iter()
            .map(|v| {
                if v.is_empty() {
                    Ok(None)
                } else {
                    v.parse::<f64>().map(Some)
                }
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| bad())?;
        rows.push(Row {
            index,
            group,
            seed,
            status: c[2 + nv].to_string(),
            success: match c[3 + nv] {
                "" => None,
                "true" => Some(true),
                "false" => Some(false),
                _ => return Err(bad()),
            },
            values,
            detail: c[c.len() - 1].to_string(),
        });
    }
    Ok(rows)
}

fn aggregate(plan: &Plan, rows: &[Row]) -> (serde_json::Value, String) {
    let groups = plan.groups();
    let mut out_groups = Vec::new();
    let mut agg_csv = String::from("group");
    for v in &plan.vary {
        let _ = write!(agg_csv, ",{}", v.name);
    }
    agg_csv.push_str(",metric,count,mean,std,p95,worst\n");
    for (g, params) in groups.iter().enumerate() {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.group == g).collect();
        let completed = mine.iter().filter(|r| r.status == "completed").count();
        let collisions = mine.iter().filter(|r| r.status == "collision").count();
        let judged: Vec<bool> = mine.iter().filter_map(|r| r.success).collect();
        let successes = judged.iter().filter(|&&b| b).count();
        let mut metrics = serde_json::Map::new();
        for (k, (name, worst)) in METRICS.iter().enumerate() {
            let values: Vec<f64> = mine.iter().filter_map(|r| r.values[k]).collect();
            let st = stats(values, *worst);
            let f = |key: &str| st.get(key).map_or(String::new(), |v| v.to_string());
            let _ = write!(agg_csv, "{g}");
            for x in params {
                let _ = write!(agg_csv, ",{x}");
            }
            let _ = writeln!(
                agg_csv,
                ",{name},{},{},{},{},{}",
                f("count"),
                f("mean"),
                f("std"),
                f("p95"),
                f("worst")
            );
            metrics.insert((*name).to_string(), st);
        }
        let mut statuses = serde_json::Map::new();
        for r in &mine {
            let c = statuses
                .get(&r.status)
                .and_then(|v| v.as_u64())
                .unwrap_or(0);
            statuses.insert(r.status.clone(), json!(c + 1));
        }
        out_groups.push(json!({
            "group": g,
            "params": plan.vary.iter().zip(params).map(|(v, x)| (v.name.clone(), json!(x))).collect::<serde_json::Map<_, _>>(),
            "runs": mine.len(),
            "completed": completed,
            "collisions": collisions,
            "success_judged": judged.len(),
            "successes": successes,
            "success_rate": (!judged.is_empty()).then(|| successes as f64 / judged.len() as f64),
            "statuses": statuses,
            "metrics": metrics,
        }));
    }
    let total = |k: &str| {
        out_groups
            .iter()
            .map(|g| g[k].as_u64().unwrap_or(0))
            .sum::<u64>()
    };
    let judged = total("success_judged");
    let successes = total("successes");
    let doc = json!({
        "scenario": plan.scenario,
        "first_seed": plan.first_seed,
        "seeds": plan.seeds,
        "runs": rows.len(),
        "completed": total("completed"),
        "collisions": total("collisions"),
        "success_judged": judged,
        "successes": successes,
        "success_rate": (judged > 0).then(|| successes as f64 / judged as f64),
        // With one group (nothing varied) its metrics are also given at the top.
        "metrics": if out_groups.len() == 1 { out_groups[0]["metrics"].clone() } else { serde_json::Value::Null },
        "groups": out_groups,
    });
    (doc, agg_csv)
}

fn write_outputs(out: &Path, plan: &Plan, rows: &[Row]) -> Result<serde_json::Value> {
    atomic_write(&out.join("runs.csv"), &csv_text(plan, rows))?;
    let (doc, agg_csv) = aggregate(plan, rows);
    atomic_write(
        &out.join("aggregate.json"),
        &(serde_json::to_string_pretty(&doc)? + "\n"),
    )?;
    atomic_write(&out.join("aggregate.csv"), &agg_csv)?;
    atomic_write(
        &out.join("campaign.json"),
        &(serde_json::to_string_pretty(&plan.to_json())? + "\n"),
    )?;
    Ok(doc)
}

fn print_table(doc: &serde_json::Value) {
    for g in doc["groups"].as_array().into_iter().flatten() {
        if let Some(p) = g["params"].as_object().filter(|p| !p.is_empty()) {
            let desc: Vec<String> = p.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            println!(
                "\n{}: {} runs, success {}",
                desc.join(", "),
                g["runs"],
                g["success_rate"]
            );
        }
        println!("| metric | runs | mean | std | p95 | worst |");
        println!("|---|---|---|---|---|---|");
        for (name, _) in METRICS {
            let st = &g["metrics"][name];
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
    }
}

/// Runs the campaign (or this process's shard of it).
#[allow(clippy::too_many_arguments)]
pub fn campaign(
    path: &Path,
    base: &Scenario,
    first: u64,
    count: u64,
    vary: Vec<Vary>,
    shard: Option<Shard>,
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<ExitCode> {
    if count == 0 {
        anyhow::bail!("--seeds must be at least 1");
    }
    // Fail on a bad scenario before spending any time.
    Simulation::new(base.clone())
        .map_err(|e| anyhow::anyhow!("{}: field `{}`: {}", path.display(), e.field, e.message))?;
    let plan = Plan {
        scenario: base.name.clone(),
        first_seed: first,
        seeds: count,
        vary,
        shard,
    };
    let groups = plan.groups();
    let out = out.unwrap_or_else(|| {
        let tag = shard.map_or(String::new(), |s| format!("-shard{}of{}", s.index, s.count));
        PathBuf::from("out").join(format!("{}-campaign{tag}", base.name))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mine: Vec<u64> = (0..plan.total_runs())
        .filter(|i| shard.is_none_or(|s| i % s.count == s.index))
        .collect();
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(mine.len() as u64), ProgressDrawTarget::hidden())
    } else {
        let bar = ProgressBar::new(mine.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar.set_message(base.name.clone());
        bar
    };
    let started = std::time::Instant::now();
    let rows: Vec<Result<Row>> = mine
        .par_iter()
        .map(|&index| {
            let group = (index / count) as usize;
            let seed = first + index % count;
            let mut s = base.clone();
            s.seed = seed;
            for (v, x) in plan.vary.iter().zip(&groups[group]) {
                let knob = KNOBS
                    .iter()
                    .find(|k| k.name == v.name)
                    .expect("checked when parsed");
                (knob.set)(&mut s, *x);
            }
            let mut sim = Simulation::new(s).map_err(|e| {
                anyhow::anyhow!(
                    "run {index} (seed {seed}): field `{}`: {}",
                    e.field,
                    e.message
                )
            })?;
            let Ok(summary) = sim.run(&mut NullRecorder, |_| true);
            bar.inc(1);
            Ok(row_of(index, group, seed, &summary))
        })
        .collect();
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    // Values go through their CSV text once, so that these aggregates are exactly
    // those a merge of shards computes from the files.
    let rows: Vec<Row> = rows.into_iter().collect::<Result<_>>()?;
    let rows = parse_rows(&plan, &csv_text(&plan, &rows), &out.join("runs.csv"))?;
    let doc = write_outputs(&out, &plan, &rows)?;
    println!(
        "{}: {} runs{} in {wall_s:.1} s on {} threads ({:.1} runs/s): {} completed, {} collisions{}",
        base.name,
        rows.len(),
        shard.map_or(String::new(), |s| format!(" (shard {}/{})", s.index, s.count)),
        rayon::current_num_threads(),
        rows.len() as f64 / wall_s.max(1e-9),
        doc["completed"],
        doc["collisions"],
        match doc["success_rate"].as_f64() {
            Some(r) => format!(", success {}/{} ({:.1} %)", doc["successes"], doc["success_judged"], 100.0 * r),
            None => String::new(),
        }
    );
    print_table(&doc);
    println!(
        "wrote {}, aggregate.csv, aggregate.json and campaign.json",
        out.join("runs.csv").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `skein merge OUT SHARD_DIR…`: the shards of one campaign, combined into the
/// outputs the unsharded campaign writes.
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<ExitCode> {
    let mut plan: Option<Plan> = None;
    let mut shard_count: Option<u64> = None;
    let mut seen: Vec<u64> = Vec::new();
    let mut rows: Vec<Row> = Vec::new();
    for dir in shards {
        let cpath = dir.join("campaign.json");
        let text = std::fs::read_to_string(&cpath)
            .with_context(|| format!("{}: cannot read", cpath.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not JSON", cpath.display()))?;
        let p = Plan::from_json(&v)
            .ok_or_else(|| anyhow::anyhow!("{}: not a campaign description", cpath.display()))?;
        let s = p
            .shard
            .ok_or_else(|| anyhow::anyhow!("{}: not a shard (no --shard)", dir.display()))?;
        let unsharded = Plan {
            shard: None,
            ..p.clone()
        };
        match &plan {
            None => plan = Some(unsharded.clone()),
            Some(q) if *q != unsharded => {
                anyhow::bail!("{}: a shard of a different campaign", dir.display())
            }
            Some(_) => {}
        }
        if seen.contains(&s.index) {
            anyhow::bail!("{}: shard {} given twice", dir.display(), s.index);
        }
        seen.push(s.index);
        let rpath = dir.join("runs.csv");
        let text = std::fs::read_to_string(&rpath)
            .with_context(|| format!("{}: cannot read", rpath.display()))?;
        rows.extend(parse_rows(&unsharded, &text, &rpath)?);
        let expected = (0..unsharded.total_runs())
            .filter(|i| i % s.count == s.index)
            .count();
        let got = rows.iter().filter(|r| r.index % s.count == s.index).count();
        if got != expected {
            anyhow::bail!(
                "{}: {got} runs, the shard has {expected} (incomplete?)",
                rpath.display()
            );
        }
        if *shard_count.get_or_insert(s.count) != s.count {
            anyhow::bail!("{}: a different number of shards", cpath.display());
        }
    }
    let plan = plan.ok_or_else(|| anyhow::anyhow!("no shard directories given"))?;
    let n = shard_count.unwrap_or(0);
    if seen.len() as u64 != n {
        let mut missing: Vec<u64> = (0..n).filter(|k| !seen.contains(k)).collect();
        missing.sort_unstable();
        anyhow::bail!("shards missing: {missing:?} of {n}");
    }
    rows.sort_by_key(|r| r.index);
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let doc = write_outputs(out, &plan, &rows)?;
    println!(
        "merged {} shards of {}: {} runs, {} completed, {} collisions",
        shards.len(),
        plan.scenario,
        rows.len(),
        doc["completed"],
        doc["collisions"]
    );
    print_table(&doc);
    println!(
        "wrote {}/runs.csv, aggregate.csv, aggregate.json and campaign.json",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
