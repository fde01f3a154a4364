//! The plant step (single and batched), the control steps and whole ticks,
//! measured in one run: `cargo bench -p skein-sim`; compare the medians as
//! ratios (docs/performance.md), never as absolute times.

use nalgebra::Vector3;
use skein_math::STANDARD_GRAVITY_MPS2 as G;
use skein_sim::{
    ControllerSpec, DisturbanceSpec, NullRecorder, Scenario, SimConfig, Simulation, UavSpec,
};
use skein_traj::Trajectory;
use skein_vehicle::batch::{BatchPlant, InputBlock, StateBlock, LANES};
use skein_vehicle::inner::InnerLoop;
use skein_vehicle::plant::{GroundContact, PlantInput, QuadState, QuadrotorPlant};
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

/// One block of `LANES` vehicles through the batched plant (divide by `LANES`
/// for one vehicle's step).
#[divan::bench(sample_count = 50, sample_size = 500)]
fn batched_plant_block(bencher: divan::Bencher) {
    let p = Preset::Iris.params();
    let plant = BatchPlant::new(QuadrotorPlant::new(p.clone(), G).unwrap());
    let w = p.hover_rotor_speed_radps(G);
    let mut inputs = InputBlock::default();
    let mut states = StateBlock::default();
    for lane in 0..LANES {
        inputs.set(
            lane,
            &PlantInput {
                rotor_speed_cmd_radps: [w; 4],
                ..Default::default()
            },
        );
        states.set(
            lane,
            &QuadState::at_rest(Vector3::new(lane as f64, 0.0, 10.0), 0.0, w),
        );
    }
    let mut contacts = [GroundContact::Airborne; LANES];
    bencher.bench_local(|| {
        plant.step(&mut states, divan::black_box(&inputs), 0.001, &mut contacts);
    });
}

/// The attitude loop's control step: attitude error, torques and the mixer.
#[divan::bench(sample_count = 50, sample_size = 2000)]
fn attitude_control_step(bencher: divan::Bencher) {
    let p = Preset::Iris.params();
    let inner = InnerLoop::new(&p, G).unwrap();
    let w = p.hover_rotor_speed_radps(G);
    let state = QuadState::at_rest(Vector3::new(0.0, 0.0, 10.0), 0.1, w);
    let sp = inner.setpoint(&Vector3::new(0.5, -0.2, 0.1), 0.3, &Vector3::zeros());
    bencher.bench_local(|| {
        divan::black_box(inner.rotor_commands(
            divan::black_box(&sp),
            &state.world_from_body,
            &state.body_rates_radps,
            &state.rotor_speeds_radps,
        ))
    });
}

/// A 16-UAV ring formation, self-triggered: one engine tick for the whole
/// formation (plants in blocks, inner loops, and every tenth tick the outer loops,
/// network and metrics), amortised over the rates.
#[divan::bench(sample_count = 30, sample_size = 200)]
fn formation_tick_16_uavs(bencher: divan::Bencher) {
    let mut s = scenario();
    s.leader = Trajectory::hover(Vector3::new(0.0, 0.0, 10.0), 0.0);
    s.uavs = (0..16)
        .map(|i| {
            let a = i as f64 / 16.0 * std::f64::consts::TAU;
            let offset = Vector3::new(8.0 * a.cos(), 8.0 * a.sin(), 0.0);
            UavSpec {
                id: i + 1,
                start_m: offset + Vector3::new(0.0, 0.0, 10.0),
                offset_m: offset,
                start_yaw_rad: 0.0,
                leader_gain: if i == 0 { 1.0 } else { 0.0 },
            }
        })
        .collect();
    s.network.links = (1..=16u32)
        .flat_map(|i| [[i, i % 16 + 1], [i % 16 + 1, i]])
        .collect();
    s.controller.kind = skein_sim::ControllerKind::FORMATION;
    s.controller.formation.allow_low_gain = true;
    let mut sim = Simulation::new(s).unwrap();
    let mut rec = NullRecorder;
    bencher.bench_local(|| {
        let Ok(more) = sim.step(&mut rec);
        divan::black_box(more);
    });
}
