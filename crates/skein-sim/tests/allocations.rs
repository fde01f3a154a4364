//! The plant ticks allocate nothing: between two control steps an engine tick
//! (inner loops, the batched plant, the checks) touches only memory it already
//! has. Counted with a global allocator that counts, in its own test binary.

use nalgebra::Vector3;
use skein_sim::{
    ControllerKind, ControllerSpec, NullRecorder, Scenario, SimConfig, Simulation, UavSpec,
};
use skein_traj::Trajectory;
use skein_vehicle::Preset;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is passed on to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// Six iris UAVs in a line around a hovering leader, on a chain of two-way links,
/// with wind, position noise and a random acceleration disturbance, control at
/// 100 Hz.
fn formation(kind: ControllerKind) -> Scenario {
    let vehicle = Preset::Iris.params();
    let mut controller = ControllerSpec::default_for(&vehicle);
    controller.kind = kind;
    controller.formation.allow_low_gain = true;
    let uavs = (0..6)
        .map(|k| UavSpec {
            id: k + 1,
            start_m: Vector3::new(0.0, 2.0 * k as f64, 5.0),
            offset_m: Vector3::new(0.0, 2.0 * k as f64, 0.0),
            start_yaw_rad: 0.0,
            leader_gain: if k == 0 { 1.0 } else { 0.0 },
        })
        .collect();
    let mut s = Scenario {
        name: "allocations".into(),
        duration_s: 1.0,
        seed: 3,
        sim: SimConfig {
            control_rate_hz: 100,
            ..SimConfig::default()
        },
        vehicle_preset: Preset::Iris,
        controller,
        vehicle,
        leader: Trajectory::hover(Vector3::new(0.0, 0.0, 5.0), 0.0),
        uavs,
        disturbance: Default::default(),
        network: Default::default(),
        attack: Default::default(),
        avoidance: Default::default(),
    };
    s.network.links = (1..6u32).flat_map(|i| [[i, i + 1], [i + 1, i]]).collect();
    s.disturbance.wind_mps = Vector3::new(2.0, 1.0, 0.0);
    s.disturbance.position_noise_m = 0.01;
    s.disturbance.accel_noise_mps2 = 0.2;
    s
}

#[test]
fn ticks_between_control_steps_allocate_nothing() {
    for kind in [ControllerKind::FORMATION, ControllerKind::PID] {
        let mut sim = Simulation::new(formation(kind)).unwrap();
        let sim_rates = &sim.scenario().sim;
        let per_control = (sim_rates.plant_rate_hz / sim_rates.control_rate_hz) as u64;
        let (mut plant_only, mut allocated, mut at_control) = (0, 0, 0);
        for tick in 0..300u64 {
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let Ok(more) = sim.step(&mut NullRecorder);
            assert!(more);
            let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
            if tick % per_control == 0 {
                at_control += n;
            } else {
                allocated += n;
                plant_only += 1;
            }
        }
        assert_eq!(plant_only, 270);
        assert_eq!(
            allocated, 0,
            "{kind:?}: {allocated} allocations in {plant_only} plant-only ticks"
        );
        // The counter sees the control steps' allocations (the test can fail).
        assert!(at_control > 0, "{kind:?}");
    }
}
