//! Plant-only step against full-stack agent step, measured in one run.
//! `cargo bench -p skein-sim`; compare the two medians as a ratio.

use nalgebra::Vector3;
use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_sim::{
    ControllerSpec, DisturbanceSpec, NullRecorder, Scenario, SimConfig, Simulation, UavSpec,
};
use skein_traj::Trajectory;
use skein_vehicle::plant::{PlantInput, QuadState, QuadrotorPlant};
use skein_vehicle::Preset;

fn main() {
    divan::main();
}

fn scenario() -> Scenario {
    let vehicle = Preset::Iris.params();
    Scenario {
        name: "bench".into(),
        duration_s: 3600.0,
        seed: 1,
        sim: SimConfig::default(),
        vehicle_preset: Preset::Iris,
        controller: ControllerSpec::default_for(&vehicle),
        vehicle,
        leader: Trajectory::circle(Vector3::new(0.0, 0.0, 5.0), 10.0, 2.0, 0.0, 2.0, 0.0).unwrap(),
        uavs: vec![UavSpec {
            id: 1,
            start_m: Vector3::new(10.0, 0.0, 5.0),
            offset_m: Vector3::zeros(),
            start_yaw_rad: 0.0,
            leader_gain: 0.0,
        }],
        disturbance: DisturbanceSpec {
            wind_mps: Vector3::new(2.0, 0.0, 0.0),
            position_noise_m: 0.01,
            mass_scale: 1.1,
            ..Default::default()
        },
        network: Default::default(),
        attack: Default::default(),
        avoidance: Default::default(),
    }
}

/// One RK4 step of the Eq 8 plant with motors, nothing else.
#[divan::bench(sample_count = 50, sample_size = 2000)]
fn plant_step(bencher: divan::Bencher) {
    let p = Preset::Iris.params();
    let plant = QuadrotorPlant::new(p.clone(), G).unwrap();
    let w = p.hover_rotor_speed_radps(G);
    let input = PlantInput {
        rotor_speed_cmd_radps: [w; 4],
        ..Default::default()
    };
    let mut state = QuadState::at_rest(Vector3::new(0.0, 0.0, 10.0), 0.0, w);
    bencher.bench_local(|| {
        state = plant.step(divan::black_box(&state), &input, 0.001).0;
    });
}

/// One engine tick for one UAV: plant, inner loop, estimator, controller,
/// disturbances, metrics and log rows (discarded), amortised over the rates.
#[divan::bench(sample_count = 50, sample_size = 2000)]
fn full_stack_agent_step(bencher: divan::Bencher) {
    let mut sim = Simulation::new(scenario()).unwrap();
    let mut rec = NullRecorder;
    bencher.bench_local(|| {
        let Ok(more) = sim.step(&mut rec);
        divan::black_box(more);
    });
}
