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
use skein_sim::{Scenario, Simulation};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod journal;
mod knobs;
mod table;

pub use knobs::{Shard, Vary};
use table::{aggregate, csv_text, parse_rows, print_table, Row};

pub(super) fn atomic_write(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

/// What a campaign is: enough to rebuild its list of runs, and to check shards.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Plan {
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

    pub(super) fn to_json(&self) -> serde_json::Value {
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

fn write_outputs(out: &Path, plan: &Plan, rows: &[Row]) -> Result<serde_json::Value> {
    atomic_write(&out.join("runs.csv"), &csv_text(plan, rows)?)?;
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

/// What to run: seeds `first_seed..first_seed + count` for every combination of
/// the varied values, or this process's shard of it.
pub struct CampaignPlan {
    pub first_seed: u64,
    pub count: u64,
    pub vary: Vec<Vary>,
    pub shard: Option<Shard>,
    /// Keep the runs OUT already has (its runs.journal.csv, or a finished
    /// runs.csv) and run only the others.
    pub resume: bool,
}

/// Every run of `mine` (campaign indices). Seeds of one grid point run side by side
/// in batches, their quadrotors stepped in shared SIMD blocks
/// (skein_sim::run_together: the same summaries as alone); the batches run in
/// parallel on all cores. Rows come back in the order of `mine`.
fn run_batches(
    base: &Scenario,
    plan: &Plan,
    groups: &[Vec<f64>],
    mine: &[u64],
    bar: &ProgressBar,
    journal: &journal::Journal,
) -> Vec<Result<Vec<Row>>> {
    let (first, count) = (plan.first_seed, plan.seeds);
    let per_batch = seeds_per_batch(base.uavs.len(), mine.len());
    let batches: Vec<&[u64]> = mine
        .chunk_by(|a, b| a / count == b / count)
        .flat_map(|same_point| same_point.chunks(per_batch))
        .collect();
    batches
        .par_iter()
        .map(|indices| {
            let group = (indices[0] / count) as usize;
            let mut sims = indices
                .iter()
                .map(|&index| {
                    let seed = first + index % count;
                    let mut s = base.clone();
                    s.seed = seed;
                    for (v, x) in plan.vary.iter().zip(&groups[group]) {
                        v.apply(&mut s, *x);
                    }
                    Simulation::new(s)
                        .map_err(|e| anyhow::anyhow!("run {index} (seed {seed}): {e}"))
                })
                .collect::<Result<Vec<_>>>()?;
            let summaries = skein_sim::run_together(&mut sims);
            bar.inc(indices.len() as u64);
            let rows: Vec<Row> = indices
                .iter()
                .zip(&summaries)
                .map(|(&index, summary)| Row::of(index, group, first + index % count, summary))
                .collect();
            journal.append(plan, &rows)?;
            Ok(rows)
        })
        .collect()
}

/// Seeds per batch run side by side: enough UAVs to fill a few plant blocks,
/// but no fewer batches than threads while the campaign has runs for them.
pub(crate) fn seeds_per_batch(uavs_per_run: usize, runs: usize) -> usize {
    const UAVS_PER_BATCH: usize = 4 * skein_vehicle::batch::LANES;
    let fill = UAVS_PER_BATCH.div_ceil(uavs_per_run.max(1));
    let spread = runs.div_ceil(rayon::current_num_threads().max(1));
    fill.min(spread).max(1)
}

/// Runs the campaign (or this process's shard of it) and prints what it found.
pub fn campaign(
    path: &Path,
    base: &Scenario,
    what: CampaignPlan,
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<ExitCode> {
    let shard = what.shard;
    let done = run_campaign(path, base, what, out, quiet)?;
    let doc = &done.aggregate;
    skein_io::say!(
        "{}: {} runs{}{} in {:.1} s on {} threads ({:.1} runs/s): {} completed, {} collisions{}",
        base.name,
        done.runs,
        shard.map_or(String::new(), |s| format!(
            " (shard {}/{})",
            s.index, s.count
        )),
        if done.ran < done.runs {
            format!(" ({} resumed, {} run now)", done.runs - done.ran, done.ran)
        } else {
            String::new()
        },
        done.wall_s,
        rayon::current_num_threads(),
        done.ran as f64 / done.wall_s.max(1e-9),
        doc["completed"],
        doc["collisions"],
        match doc["success_rate"].as_f64() {
            Some(r) => format!(
                ", success {}/{} ({:.1} %)",
                doc["successes"],
                doc["success_judged"],
                100.0 * r
            ),
            None => String::new(),
        }
    );
    print_table(doc);
    skein_io::say!(
        "wrote {}, aggregate.csv, aggregate.json and campaign.json",
        done.out.join("runs.csv").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// What a campaign produced: aggregate.json's document, the runs made, their
/// wall time and the directory its files are in.
pub struct CampaignDone {
    pub aggregate: serde_json::Value,
    pub runs: usize,
    /// Of them, the runs made now (fewer than `runs` on a resume).
    pub ran: usize,
    pub wall_s: f64,
    pub out: PathBuf,
}

/// Runs the campaign (or this process's shard of it) into `out` (default
/// out/<name>-campaign[-shardKofN]): runs.csv, aggregate.csv, aggregate.json and
/// campaign.json. Prints nothing.
pub fn run_campaign(
    path: &Path,
    base: &Scenario,
    what: CampaignPlan,
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<CampaignDone> {
    let CampaignPlan {
        first_seed: first,
        count,
        vary,
        shard,
        resume,
    } = what;
    if count == 0 {
        anyhow::bail!("--seeds must be at least 1");
    }
    // Fail on a bad scenario before spending any time.
    crate::ops::simulation(base.clone(), path)?;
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
    let (journal, done) = journal::Journal::open(&out, &plan, resume)?;
    let mine: Vec<u64> = (0..plan.total_runs())
        .filter(|i| shard.is_none_or(|s| i % s.count == s.index))
        .filter(|i| done.binary_search_by_key(i, |r| r.index).is_err())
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
    let rows = run_batches(base, &plan, &groups, &mine, &bar, &journal);
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    // Values go through their CSV text once, so that these aggregates are exactly
    // those a merge of shards computes from the files.
    let ran = mine.len();
    let mut rows: Vec<Row> = rows
        .into_iter()
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .flatten()
        .chain(done)
        .collect();
    rows.sort_by_key(|r| r.index);
    let rows = parse_rows(&plan, &csv_text(&plan, &rows)?, &out.join("runs.csv"))?;
    let aggregate = write_outputs(&out, &plan, &rows)?;
    journal.remove();
    Ok(CampaignDone {
        aggregate,
        runs: rows.len(),
        ran,
        wall_s,
        out,
    })
}

/// `skein merge --out OUT SHARD_DIR…`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The shards' output directories.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
}

impl MergeArgs {
    pub fn exec(self) -> Result<ExitCode> {
        merge(&self.out, &self.shards)
    }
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
    skein_io::say!(
        "merged {} shards of {}: {} runs, {} completed, {} collisions",
        shards.len(),
        plan.scenario,
        rows.len(),
        doc["completed"],
        doc["collisions"]
    );
    print_table(&doc);
    skein_io::say!(
        "wrote {}/runs.csv, aggregate.csv, aggregate.json and campaign.json",
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
