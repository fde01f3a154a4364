//! `skein bench`: plant-only and full-stack agent steps per second, measured in one
//! run so the ratio is meaningful on a shared, noisy machine.

use anyhow::Result;
use nalgebra::Vector3;
use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_sim::{NullRecorder, Scenario, Simulation};
use skein_vehicle::plant::{PlantInput, QuadState, QuadrotorPlant};
use skein_vehicle::Preset;
use std::hint::black_box;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

const BUILTIN: &str = include_str!("../../../scenarios/single-waypoints.toml");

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
