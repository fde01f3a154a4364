//! The rows of a campaign: one table of metrics (name, which end is bad, how it is
//! read from a summary) from which `runs.csv`'s columns, each run's row and the
//! aggregates are all made; `runs.csv` written and read with the `csv` crate.

use super::Plan;
use anyhow::Result;
use serde_json::json;
use skein_sim::{Outcome, Summary};
use std::fmt::Write as _;
use std::path::Path;

/// Which end of a metric is the bad one.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Worst {
    High,
    Low,
}

/// A per-run metric: its `runs.csv` column, its bad end, and its value in a
/// summary (`None`: not measured in this run).
pub(super) struct Metric {
    pub(super) name: &'static str,
    pub(super) worst: Worst,
    pub(super) of: fn(&Summary) -> Option<f64>,
}

fn max_opt(it: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    it.flatten()
        .fold(None, |m, x| Some(m.map_or(x, |m: f64| m.max(x))))
}

/// The per-run metrics, in `runs.csv` column order.
pub(super) const METRICS: [Metric; 13] = [
    Metric {
        name: "simulated_s",
        worst: Worst::Low,
        of: |s| Some(s.simulated_s),
    },
    Metric {
        name: "formation_error_max_m",
        worst: Worst::High,
        of: |s| max_opt(s.uavs.iter().map(|u| Some(u.formation_error_max_m))),
    },
    Metric {
        name: "formation_error_ss_max_m",
        worst: Worst::High,
        of: |s| max_opt(s.uavs.iter().map(|u| u.formation_error_ss_max_m)),
    },
    Metric {
        name: "formation_error_ss_rms_m",
        worst: Worst::High,
        of: |s| {
            s.formation
                .as_ref()
                .and_then(|f| f.formation_error_ss_rms_m)
        },
    },
    Metric {
        name: "transmissions_per_uav_per_s",
        worst: Worst::High,
        of: |s| s.formation.as_ref().map(|f| f.transmissions_per_uav_per_s),
    },
    Metric {
        name: "energy_per_uav_j",
        worst: Worst::High,
        of: |s| Some(s.uavs.iter().map(|u| u.energy_j).sum::<f64>() / s.uavs.len().max(1) as f64),
    },
    Metric {
        name: "min_obstacle_clearance_m",
        worst: Worst::Low,
        of: |s| {
            s.avoidance
                .as_ref()
                .and_then(|a| a.min_obstacle_clearance_m)
        },
    },
    Metric {
        name: "min_separation_m",
        worst: Worst::Low,
        of: |s| s.avoidance.as_ref().and_then(|a| a.min_separation_m),
    },
    Metric {
        name: "min_separation_gap_m",
        worst: Worst::Low,
        of: |s| s.avoidance.as_ref().and_then(|a| a.min_separation_gap_m),
    },
    Metric {
        name: "stall_events",
        worst: Worst::High,
        of: |s| s.avoidance.as_ref().map(|a| a.stall_events as f64),
    },
    Metric {
        name: "reform_time_s",
        worst: Worst::High,
        of: |s| s.avoidance.as_ref().and_then(|a| a.reform_time_s),
    },
    Metric {
        name: "cbf_infeasible_steps",
        worst: Worst::High,
        of: |s| {
            s.avoidance.as_ref().map(|_| {
                s.uavs
                    .iter()
                    .map(|u| u.cbf_infeasible_steps.unwrap_or(0) as f64)
                    .sum()
            })
        },
    },
    Metric {
        name: "goal_time_s",
        worst: Worst::High,
        of: |s| max_opt(s.uavs.iter().map(|u| u.goal_time_s)),
    },
];

/// One finished run, as `runs.csv` stores it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Row {
    pub(super) index: u64,
    pub(super) group: usize,
    pub(super) seed: u64,
    pub(super) status: Outcome,
    pub(super) success: Option<bool>,
    /// One value per [`METRICS`] entry.
    pub(super) values: Vec<Option<f64>>,
    pub(super) detail: String,
}

impl Row {
    pub(super) fn of(index: u64, group: usize, seed: u64, s: &Summary) -> Row {
        Row {
            index,
            group,
            seed,
            status: s.status,
            success: s.avoidance.as_ref().map(|a| a.success),
            values: METRICS.iter().map(|m| (m.of)(s)).collect(),
            detail: s
                .status_detail
                .clone()
                .unwrap_or_default()
                .replace(['"', ','], ";"),
        }
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// `runs.csv`: run, seed, the varied parameters, status, success, the metrics,
/// status_detail.
pub(super) fn csv_text(plan: &Plan, rows: &[Row]) -> Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["run".to_string(), "seed".to_string()];
    header.extend(plan.vary.iter().map(|v| v.name.clone()));
    header.extend(["status".to_string(), "success".to_string()]);
    header.extend(METRICS.iter().map(|m| m.name.to_string()));
    header.push("status_detail".into());
    w.write_record(&header)?;
    let groups = plan.groups();
    for r in rows {
        let mut rec = vec![r.index.to_string(), r.seed.to_string()];
        rec.extend(groups[r.group].iter().map(|x| x.to_string()));
        rec.push(r.status.name().to_string());
        rec.push(r.success.map_or(String::new(), |b| b.to_string()));
        rec.extend(r.values.iter().map(|v| fmt_opt(*v)));
        rec.push(r.detail.clone());
        w.write_record(&rec)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}

/// Reads `runs.csv` back (the inverse of [`csv_text`]).
pub(super) fn parse_rows(plan: &Plan, text: &str, path: &Path) -> Result<Vec<Row>> {
    let groups = plan.groups();
    let nv = plan.vary.len();
    let want = 4 + nv + METRICS.len() + 1;
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for (n, record) in reader.records().enumerate() {
        let line = n + 2;
        let c = record.map_err(|e| anyhow::anyhow!("{}: line {line}: {e}", path.display()))?;
        if c.len() != want {
            anyhow::bail!(
                "{}: line {line}: {} fields, expected {want}",
                path.display(),
                c.len()
            );
        }
        let bad = || anyhow::anyhow!("{}: line {line}: malformed", path.display());
        let index: u64 = c[0].parse().map_err(|_| bad())?;
        let seed: u64 = c[1].parse().map_err(|_| bad())?;
        let group = (index / plan.seeds) as usize;
        if group >= groups.len() {
            return Err(bad());
        }
        let values = (4 + nv..4 + nv + METRICS.len())
            .map(|k| match &c[k] {
                "" => Ok(None),
                v => v.parse::<f64>().map(Some),
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| bad())?;
        rows.push(Row {
            index,
            group,
            seed,
            status: Outcome::from_name(&c[2 + nv]).ok_or_else(bad)?,
            success: match &c[3 + nv] {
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

/// Mean, standard deviation, 95th percentile (nearest rank) and worst.
pub(super) fn stats(mut v: Vec<f64>, worst: Worst) -> serde_json::Value {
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

pub(super) fn aggregate(plan: &Plan, rows: &[Row]) -> (serde_json::Value, String) {
    let groups = plan.groups();
    let mut out_groups = Vec::new();
    let mut agg_csv = String::from("group");
    for v in &plan.vary {
        let _ = write!(agg_csv, ",{}", v.name);
    }
    agg_csv.push_str(",metric,count,mean,std,p95,worst\n");
    for (g, params) in groups.iter().enumerate() {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.group == g).collect();
        let completed = mine
            .iter()
            .filter(|r| r.status == Outcome::Completed)
            .count();
        let collisions = mine
            .iter()
            .filter(|r| r.status == Outcome::Collision)
            .count();
        let judged: Vec<bool> = mine.iter().filter_map(|r| r.success).collect();
        let successes = judged.iter().filter(|&&b| b).count();
        let mut metrics = serde_json::Map::new();
        for (k, Metric { name, worst, .. }) in METRICS.iter().enumerate() {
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
            let name = r.status.name();
            let c = statuses.get(name).and_then(|v| v.as_u64()).unwrap_or(0);
            statuses.insert(name.to_string(), json!(c + 1));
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

pub(super) fn print_table(doc: &serde_json::Value) {
    for g in doc["groups"].as_array().into_iter().flatten() {
        if let Some(p) = g["params"].as_object().filter(|p| !p.is_empty()) {
            let desc: Vec<String> = p.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            skein_io::say!(
                "\n{}: {} runs, success {}",
                desc.join(", "),
                g["runs"],
                g["success_rate"]
            );
        }
        skein_io::say!("| metric | runs | mean | std | p95 | worst |");
        skein_io::say!("|---|---|---|---|---|---|");
        for Metric { name, .. } in &METRICS {
            let st = &g["metrics"][*name];
            if st["count"].as_u64().unwrap_or(0) == 0 {
                continue;
            }
            let f = |k: &str| st[k].as_f64().map_or("—".into(), |x| format!("{x:.4}"));
            skein_io::say!(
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
