//! `skein bench`: how fast the simulator is, every figure a rate measured in the
//! same run as the rate it is compared with, so that the ratios mean something on
//! a shared, noisy machine (docs/performance.md).
//!
//! - the bare plant, single and batched (SIMD blocks), and their ratio;
//! - the whole stack for one scenario (default: the built-in single-waypoints) and
//!   its ratio to the bare plant;
//! - formations of 2 / 1 000 / 10 000 UAVs (`--uavs`): agent-steps per second, ×
//!   real time, batched plant against the single plant, peak memory;
//! - a campaign's seeds (the built-in pair-hover-self): runs per second with the
//!   seeds batched side by side against each seed alone.

use anyhow::Result;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;
use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_sim::{NullRecorder, Scenario, Simulation};
use skein_vehicle::batch::{Kernel, QuadBatch, LANES};
use skein_vehicle::plant::{PlantInput, QuadState, QuadrotorPlant};
use skein_vehicle::Preset;
use std::hint::black_box;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Which plant the scale test steps.
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum PlantArg {
    Quadrotor,
    DoubleIntegrator,
}

impl From<PlantArg> for skein_sim::PlantKind {
    fn from(p: PlantArg) -> Self {
        match p {
            PlantArg::Quadrotor => skein_sim::PlantKind::Quadrotor,
            PlantArg::DoubleIntegrator => skein_sim::PlantKind::DoubleIntegrator,
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Seconds to spend on each measurement.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Scenario for the full-stack measurement [default: the built-in single-waypoints].
    #[arg(long)]
    pub scenario: Option<std::path::PathBuf>,
    /// Formation sizes for the scale test (comma-separated): hover on a sparse
    /// random graph, formation controller. With this option only the scale test runs.
    #[arg(long, value_delimiter = ',')]
    pub uavs: Option<Vec<usize>>,
    /// Plant for the scale test.
    #[arg(long, value_enum, default_value_t = PlantArg::Quadrotor)]
    pub plant: PlantArg,
    /// Seeds per campaign round in the campaign measurement.
    #[arg(long, default_value_t = 32)]
    pub campaign_seeds: u64,
    /// Scale test: skip the single-plant comparison (for profiling the engine as
    /// it runs).
    #[arg(long)]
    pub batched_only: bool,
    /// Print the report as JSON (for machines) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Everything one `skein bench` measured.
#[derive(Debug, Serialize)]
pub struct Report {
    pub threads: usize,
    pub kernel: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantRates>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub full_stack: Option<FullStack>,
    pub scale: Vec<ScaleRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub campaign: Option<CampaignRates>,
}

/// The bare Eq 5–8 plant with motors, on one core.
#[derive(Debug, Serialize)]
pub struct PlantRates {
    pub single_steps_per_s: f64,
    pub batched_steps_per_s: f64,
    pub batched_over_single: f64,
    pub lanes: usize,
}

#[derive(Debug, Serialize)]
pub struct FullStack {
    pub scenario: String,
    pub uavs: usize,
    pub agent_steps_per_s: f64,
    pub plant_over_full: f64,
    pub one_run_s: f64,
    pub simulated_s: f64,
}

#[derive(Debug, Serialize)]
pub struct ScaleRow {
    pub uavs: usize,
    pub links: usize,
    pub build_s: f64,
    pub agent_steps_per_s: f64,
    pub real_time: f64,
    /// The same formation on the single-vehicle plant (quadrotor only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub single_plant_agent_steps_per_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batched_over_single: Option<f64>,
    pub peak_rss_mib: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct CampaignRates {
    pub scenario: String,
    pub seeds_per_round: u64,
    pub runs_per_s_batched: f64,
    pub runs_per_s_alone: f64,
    pub batched_over_alone: f64,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        let seconds = self.seconds.clamp(0.1, 600.0);
        let mut report = Report {
            threads: rayon::current_num_threads(),
            kernel: Kernel::detect().name(),
            plant: None,
            full_stack: None,
            scale: Vec::new(),
            campaign: None,
        };
        let sizes = match &self.uavs {
            Some(sizes) => sizes.clone(),
            None => {
                let scenario = match &self.scenario {
                    Some(p) => skein_io::load_scenario(p)?,
                    None => skein_io::parse_scenario(
                        BUILTIN,
                        Path::new("builtin:single-waypoints.toml"),
                    )?,
                };
                let plant = plant_rates(seconds, scenario.vehicle_preset)?;
                report.full_stack = Some(full_stack(seconds, &scenario, plant.single_steps_per_s)?);
                report.plant = Some(plant);
                report.campaign = Some(campaign_rates(seconds, self.campaign_seeds.max(1))?);
                vec![2, 1000, 10_000]
            }
        };
        for &n in &sizes {
            report.scale.push(scale_row(
                seconds,
                n,
                self.plant.into(),
                !self.batched_only,
            )?);
        }
        if self.json {
            skein_io::say!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            print_report(&report);
        }
        Ok(ExitCode::SUCCESS)
    }
}

const BUILTIN: &str = include_str!("../../../../scenarios/single-waypoints.toml");
const CAMPAIGN: &str = include_str!("../../../../scenarios/pair-hover-self.toml");

/// The hover input and a state of `preset`'s plant.
fn hover(preset: Preset) -> Result<(QuadrotorPlant, PlantInput, QuadState)> {
    let params = preset.params();
    let plant = QuadrotorPlant::new(params.clone(), G)?;
    let w = params.hover_rotor_speed_radps(G);
    let input = PlantInput {
        rotor_speed_cmd_radps: [w; 4],
        ..Default::default()
    };
    Ok((
        plant,
        input,
        QuadState::at_rest(Vector3::new(0.0, 0.0, 10.0), 0.0, w),
    ))
}

/// Steps per second of the bare single plant (RK4 + motors) at hover.
fn single_plant_rate(seconds: f64, preset: Preset) -> Result<f64> {
    let (plant, input, start) = hover(preset)?;
    let mut state = start;
    let mut steps = 0u64;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..10_000 {
            state = plant.step(black_box(&state), black_box(&input), 0.001).0;
        }
        steps += 10_000;
        state = start;
    }
    black_box(state);
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

/// Vehicle steps per second of the batched plant ([`QuadBatch`], 1 024 vehicles
/// at hover), the same model as [`single_plant_rate`].
fn batched_plant_rate(seconds: f64, preset: Preset) -> Result<f64> {
    let (plant, input, start) = hover(preset)?;
    let n = 1024;
    let mut batch = QuadBatch::new(plant, &vec![start; n]);
    for i in 0..n {
        batch.set_input(i, &input);
    }
    let mut steps = 0u64;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..10 {
            batch.step(black_box(0.001));
        }
        steps += 10 * n as u64;
    }
    black_box(batch.state(0));
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

/// Single and batched plant, each measured twice (alternating) and the best kept.
fn plant_rates(seconds: f64, preset: Preset) -> Result<PlantRates> {
    let half = seconds / 2.0;
    let mut single: f64 = 0.0;
    let mut batched: f64 = 0.0;
    for _ in 0..2 {
        single = single.max(single_plant_rate(half, preset)?);
        batched = batched.max(batched_plant_rate(half, preset)?);
    }
    Ok(PlantRates {
        single_steps_per_s: single,
        batched_steps_per_s: batched,
        batched_over_single: batched / single,
        lanes: LANES,
    })
}

/// Agent steps per second of the whole stack (plant, inner loops, estimator,
/// controller, disturbances, metrics, log rows built but discarded).
fn full_stack(seconds: f64, scenario: &Scenario, plant_steps_per_s: f64) -> Result<FullStack> {
    let mut agent_steps = 0u64;
    let mut stepping_s = 0.0;
    let mut one_run_s = f64::INFINITY;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds || agent_steps == 0 {
        // One run as a user sees it: construction (with the Fig 6 step tests) and stepping.
        let r0 = Instant::now();
        let mut sim = Simulation::new(scenario.clone()).map_err(|e| anyhow::anyhow!("{e}"))?;
        let s0 = Instant::now();
        let Ok(summary) = sim.run(&mut NullRecorder, |_| true);
        stepping_s += s0.elapsed().as_secs_f64();
        one_run_s = one_run_s.min(r0.elapsed().as_secs_f64());
        agent_steps += summary.plant_steps * summary.uavs.len() as u64;
    }
    let rate = agent_steps as f64 / stepping_s;
    Ok(FullStack {
        scenario: scenario.name.clone(),
        uavs: scenario.uavs.len(),
        agent_steps_per_s: rate,
        plant_over_full: plant_steps_per_s / rate,
        one_run_s,
        simulated_s: scenario.duration_s,
    })
}

/// Runs per second of a campaign round of `seeds` seeds on all cores: batched
/// side by side (as `skein sweep` runs them) and each seed alone.
fn campaign_rates(seconds: f64, seeds: u64) -> Result<CampaignRates> {
    let base = skein_io::parse_scenario(CAMPAIGN, Path::new("builtin:pair-hover-self.toml"))?;
    let sims = |single: bool| -> Result<Vec<Simulation>> {
        (1..=seeds)
            .map(|seed| {
                let mut s = base.clone();
                s.seed = seed;
                let sim = Simulation::new(s).map_err(|e| anyhow::anyhow!("{e}"))?;
                Ok(if single { sim.with_single_plant() } else { sim })
            })
            .collect()
    };
    // Batches as `skein sweep` makes them.
    let per_batch = super::campaign::seeds_per_batch(base.uavs.len(), seeds as usize);
    let rate = |batched: bool| -> Result<f64> {
        let (mut runs, t0) = (0u64, Instant::now());
        while runs == 0 || t0.elapsed().as_secs_f64() < seconds / 2.0 {
            let mut round = sims(!batched)?;
            if batched {
                round.par_chunks_mut(per_batch).for_each(|b| {
                    black_box(skein_sim::run_together(b));
                });
            } else {
                round.par_iter_mut().for_each(|s| {
                    let Ok(summary) = s.run(&mut NullRecorder, |_| true);
                    black_box(summary);
                });
            }
            runs += seeds;
        }
        Ok(runs as f64 / t0.elapsed().as_secs_f64())
    };
    let alone = rate(false)?;
    let batched = rate(true)?;
    Ok(CampaignRates {
        scenario: base.name.clone(),
        seeds_per_round: seeds,
        runs_per_s_batched: batched,
        runs_per_s_alone: alone,
        batched_over_alone: batched / alone,
    })
}

/// A hover formation of `n` UAVs on a grid, airborne, on a sparse random graph
/// (mean in-degree 2, UAV 1 hears the leader), predictive self-triggering.
fn scale_scenario(n: usize, plant: skein_sim::PlantKind) -> Result<Scenario> {
    let text = format!(
        "schema = 1\nname = \"scale-{n}\"\nduration_s = 3600.0\nseed = 1\n[leader]\nkind = \"hover\"\nposition_m = [0.0, 0.0, 20.0]\n[controller]\nkind = \"formation\"\nallow_low_gain = true\n[network]\ntopology = \"random\"\nmean_degree = 2.0\nlatency_ms = 2.0\n"
    );
    let mut uavs = String::new();
    let side = (n as f64).sqrt().ceil() as usize;
    for k in 0..n {
        let (r, c) = (k / side, k % side);
        let (x, y) = (3.0 * c as f64, 3.0 * r as f64);
        uavs.push_str(&format!(
            "[[uav]]\nid = {}\nstart_m = [{x}, {y}, 20.0]\noffset_m = [{x}, {y}, 0.0]\nleader_gain = {}\n",
            k + 1,
            if k == 0 { 1.0 } else { 0.0 }
        ));
    }
    let mut scenario = skein_io::parse_scenario(&(text + &uavs), Path::new("builtin:scale.toml"))?;
    scenario.sim.plant = plant;
    Ok(scenario)
}

/// Peak resident memory of this process (Linux), in MiB.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Ticks per second of `sim` stepped for about `seconds`.
fn tick_rate(sim: &mut Simulation, seconds: f64) -> f64 {
    let t1 = Instant::now();
    let mut ticks = 0u64;
    while t1.elapsed().as_secs_f64() < seconds && !sim.is_finished() {
        for _ in 0..100 {
            let Ok(more) = sim.step(&mut NullRecorder);
            if !more {
                break;
            }
            ticks += 1;
        }
    }
    ticks as f64 / t1.elapsed().as_secs_f64()
}

/// A formation of `n` UAVs built and stepped, batched and (for the quadrotor)
/// on the single plant, the two measurements alternated.
fn scale_row(
    seconds: f64,
    n: usize,
    plant: skein_sim::PlantKind,
    compare: bool,
) -> Result<ScaleRow> {
    if n == 0 {
        anyhow::bail!("--uavs: sizes must be positive");
    }
    let scenario = scale_scenario(n, plant)?;
    let t0 = Instant::now();
    let mut sim = Simulation::new(scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
    let build_s = t0.elapsed().as_secs_f64();
    let links = sim.summary().formation.map_or(0, |f| f.links);
    let plant_hz = sim.scenario().sim.plant_rate_hz as f64;
    let quadrotor = compare && sim.plant_kernel().is_some() && n > 1;
    let (mut batched_tps, mut single_tps) = (0.0f64, 0.0f64);
    for _ in 0..2 {
        sim.set_single_plant(false);
        batched_tps = batched_tps.max(tick_rate(&mut sim, seconds / 4.0));
        if quadrotor {
            sim.set_single_plant(true);
            single_tps = single_tps.max(tick_rate(&mut sim, seconds / 4.0));
        }
    }
    Ok(ScaleRow {
        uavs: n,
        links,
        build_s,
        agent_steps_per_s: batched_tps * n as f64,
        real_time: batched_tps / plant_hz,
        single_plant_agent_steps_per_s: quadrotor.then_some(single_tps * n as f64),
        batched_over_single: quadrotor.then_some(batched_tps / single_tps),
        peak_rss_mib: peak_rss_mib(),
        ended: sim.status().map(|s| s.name().to_string()),
    })
}

fn print_report(r: &Report) {
    skein_io::say!("threads {}, plant kernel {}", r.threads, r.kernel);
    if let Some(p) = &r.plant {
        skein_io::say!(
            "plant-only          {:>12.0} steps/s   (RK4 step of Eqs 5–8 with motors, one core)",
            p.single_steps_per_s
        );
        skein_io::say!(
            "plant batched       {:>12.0} steps/s   ({} lanes per block; ratio batched/single {:.2})",
            p.batched_steps_per_s, p.lanes, p.batched_over_single
        );
    }
    if let Some(f) = &r.full_stack {
        skein_io::say!("scenario            {} ({} UAV)", f.scenario, f.uavs);
        skein_io::say!(
            "full stack          {:>12.0} agent-steps/s",
            f.agent_steps_per_s
        );
        skein_io::say!("ratio plant/full    {:>12.2}", f.plant_over_full);
        skein_io::say!(
            "one run             {:>12.3} s  ({} s simulated)",
            f.one_run_s,
            f.simulated_s
        );
    }
    if let Some(c) = &r.campaign {
        skein_io::say!(
            "campaign            {:>12.1} runs/s batched, {:.1} alone (ratio {:.2}; {}, {} seeds a round)",
            c.runs_per_s_batched, c.runs_per_s_alone, c.batched_over_alone, c.scenario, c.seeds_per_round
        );
    }
    if r.scale.is_empty() {
        return;
    }
    skein_io::say!(
        "{:>7} {:>7} {:>10} {:>15} {:>12} {:>15} {:>10} {:>10}",
        "uavs",
        "links",
        "build [s]",
        "agent-steps/s",
        "real time ×",
        "single plant",
        "batched/1",
        "RSS [MiB]"
    );
    for s in &r.scale {
        skein_io::say!(
            "{:>7} {:>7} {:>10.2} {:>15.0} {:>12.2} {:>15} {:>10} {:>10}",
            s.uavs,
            s.links,
            s.build_s,
            s.agent_steps_per_s,
            s.real_time,
            s.single_plant_agent_steps_per_s
                .map_or("-".into(), |v| format!("{v:.0}")),
            s.batched_over_single
                .map_or("-".into(), |v| format!("{v:.2}")),
            s.peak_rss_mib.map_or("?".into(), |m| format!("{m:.0}")),
        );
        if let Some(ended) = &s.ended {
            skein_io::say!("        (run ended: {ended})");
        }
    }
}
