//! `skein bench`: plant-only and full-stack agent steps per second, measured in one
//! run so the ratio is meaningful on a shared, noisy machine.

use anyhow::Result;
use nalgebra::Vector3;
use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_sim::{NullRecorder, Scenario, Simulation};
use skein_vehicle::batch::{Kernel, QuadBatch};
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
    /// Scale test instead: formations of these sizes (comma-separated) on a sparse
    /// random graph, formation controller, hover.
    #[arg(long, value_delimiter = ',')]
    pub uavs: Option<Vec<usize>>,
    /// Plant for the scale test.
    #[arg(long, value_enum, default_value_t = PlantArg::Quadrotor)]
    pub plant: PlantArg,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        match &self.uavs {
            None => bench(self.seconds, self.scenario.as_deref()),
            Some(sizes) => scale(self.seconds, sizes, self.plant.into()),
        }
    }
}

const BUILTIN: &str = include_str!("../../../../scenarios/single-waypoints.toml");

/// Steps per second of the bare Eq 8 plant (RK4 + motors) at hover.
fn plant_rate(seconds: f64, preset: Preset) -> Result<f64> {
    let params = preset.params();
    let plant = QuadrotorPlant::new(params.clone(), G)?;
    let w = params.hover_rotor_speed_radps(G);
    let input = PlantInput {
        rotor_speed_cmd_radps: [w; 4],
        ..Default::default()
    };
    let start = QuadState::at_rest(Vector3::new(0.0, 0.0, 10.0), 0.0, w);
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

/// Vehicle steps per second of the batched plant ([`QuadBatch`], `n` vehicles at
/// hover on `kernel`), the same model as [`plant_rate`].
fn batched_plant_rate(seconds: f64, preset: Preset, n: usize, kernel: Kernel) -> Result<f64> {
    let params = preset.params();
    let plant = QuadrotorPlant::new(params.clone(), G)?;
    let w = params.hover_rotor_speed_radps(G);
    let input = PlantInput {
        rotor_speed_cmd_radps: [w; 4],
        ..Default::default()
    };
    let starts: Vec<QuadState> = (0..n)
        .map(|i| QuadState::at_rest(Vector3::new(i as f64, 0.0, 10.0), 0.0, w))
        .collect();
    let mut batch = QuadBatch::new(plant, &starts).with_kernel(kernel);
    for i in 0..n {
        batch.set_input(i, &input);
    }
    let rounds = (10_000 / n).max(1);
    let mut steps = 0u64;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..rounds {
            batch.step(black_box(0.001));
        }
        steps += (rounds * n) as u64;
    }
    black_box(batch.state(0));
    Ok(steps as f64 / t0.elapsed().as_secs_f64())
}

/// Agent steps per second of the whole stack (plant, inner loops, estimator,
/// controller, disturbances, metrics, log rows built but discarded).
fn full_stack_rate(seconds: f64, scenario: &Scenario) -> Result<(f64, f64)> {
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
    Ok((agent_steps as f64 / stepping_s, one_run_s))
}

/// Plant-only against full-stack steps per second, in one run.
pub fn bench(seconds: f64, scenario_path: Option<&Path>) -> Result<ExitCode> {
    let scenario = match scenario_path {
        Some(p) => skein_io::load_scenario(p)?,
        None => skein_io::parse_scenario(BUILTIN, Path::new("builtin:single-waypoints.toml"))?,
    };
    let seconds = seconds.clamp(0.1, 60.0);
    let plant = plant_rate(seconds, scenario.vehicle_preset)?;
    let (full, one_run_s) = full_stack_rate(seconds, &scenario)?;
    let plant_again = plant_rate(seconds, scenario.vehicle_preset)?;
    let plant = plant.max(plant_again);
    for kernel in [Kernel::Avx512, Kernel::Avx2, Kernel::Baseline] {
        for n in [8, 1024] {
            let r = batched_plant_rate(seconds, scenario.vehicle_preset, n, kernel)?;
            println!(
                "batched {:>8} n={n:<5} {:>12.0} steps/s  ×{:.2}",
                kernel.name(),
                r,
                r / plant
            );
        }
    }
    println!("scenario            {}", scenario.name);
    println!(
        "plant-only          {:>12.0} steps/s   (RK4 step of Eqs 5–8 with motors)",
        plant
    );
    println!("full stack          {:>12.0} agent-steps/s", full);
    println!("ratio plant/full    {:>12.2}", plant / full);
    println!(
        "one run             {:>12.3} s  ({} s simulated)",
        one_run_s, scenario.duration_s
    );
    Ok(ExitCode::SUCCESS)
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

/// Builds and steps formations of each size; prints build time, rate and memory.
pub fn scale(seconds: f64, sizes: &[usize], plant: skein_sim::PlantKind) -> Result<ExitCode> {
    let seconds = seconds.clamp(0.1, 600.0);
    println!(
        "{:>7} {:>7} {:>12} {:>16} {:>14} {:>14}",
        "uavs", "links", "build [s]", "agent-steps/s", "real time ×", "peak RSS [MiB]"
    );
    for &n in sizes {
        if n == 0 {
            anyhow::bail!("--uavs: sizes must be positive");
        }
        let scenario = scale_scenario(n, plant)?;
        let t0 = Instant::now();
        let mut sim = Simulation::new(scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
        let build_s = t0.elapsed().as_secs_f64();
        let links = sim.summary().formation.map_or(0, |f| f.links);
        let t1 = Instant::now();
        let mut ticks = 0u64;
        while t1.elapsed().as_secs_f64() < seconds {
            for _ in 0..100 {
                let Ok(more) = sim.step(&mut NullRecorder);
                if !more {
                    break;
                }
                ticks += 1;
            }
            if sim.is_finished() {
                break;
            }
        }
        let wall = t1.elapsed().as_secs_f64();
        let rate = ticks as f64 * n as f64 / wall;
        let realtime = ticks as f64 / sim.scenario().sim.plant_rate_hz as f64 / wall;
        println!(
            "{:>7} {:>7} {:>12.2} {:>16.0} {:>14.2} {:>14}",
            n,
            links,
            build_s,
            rate,
            realtime,
            peak_rss_mib().map_or_else(|| "?".to_string(), |m| format!("{m:.0}"))
        );
        if let Some(status) = sim.status() {
            println!("        (run ended: {})", status.name());
        }
    }
    Ok(ExitCode::SUCCESS)
}
