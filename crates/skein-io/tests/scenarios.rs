//! Data-driven scenario tests: a file from scenarios/ in, metrics out.

mod common;
use common::scenarios_dir;
use skein_sim::Outcome;

use skein_io::load_scenario;
use skein_sim::{NullRecorder, Simulation, Summary};
use std::path::Path;

fn run(file: &str) -> Summary {
    common::run(common::load(file))
}

#[test]
fn every_shipped_scenario_loads_and_builds() {
    let mut count = 0;
    let dirs = [scenarios_dir(), scenarios_dir().join("robustness")];
    for entry in dirs.iter().flat_map(|d| std::fs::read_dir(d).unwrap()) {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scenario = load_scenario(&path).unwrap_or_else(|e| panic!("{e}"));
            Simulation::new(scenario).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            count += 1;
        }
    }
    assert!(count >= 5, "only {count} scenarios");
}

#[test]
fn the_issue_example_tracks_within_5_cm_and_meets_fig_6() {
    let s = run("single-waypoints.toml");
    assert_eq!(s.status, Outcome::Completed);
    let u = &s.uavs[0];
    let ss_max = u.formation_error_ss_max_m.unwrap();
    assert!(ss_max < 0.05, "steady-state max {ss_max}");
    assert!(u.formation_error_ss_rms_m.unwrap() < ss_max);
    assert!(u.convergence_time_s.unwrap() < s.settle_s);
    assert!(u.roll_pitch_settle_s.unwrap() < 3.0);
    assert!(u.yaw_settle_s.unwrap() < 2.0);
}

#[test]
fn light_turbulence_stays_within_10_cm_over_seeds() {
    let path = scenarios_dir().join("single-waypoints-light.toml");
    let base = load_scenario(&path).unwrap();
    for seed in [1, 7, 12] {
        let mut scenario = base.clone();
        scenario.seed = seed;
        let mut sim = Simulation::new(scenario).unwrap();
        let Ok(s) = sim.run(&mut NullRecorder, |_| true);
        let ss_max = s.uavs[0].formation_error_ss_max_m.unwrap();
        assert!(ss_max < 0.10, "seed {seed}: {ss_max}");
        // Turbulence really acts: the calm run is clearly better.
        assert!(ss_max > 0.03, "seed {seed}: suspiciously calm {ss_max}");
    }
}

#[test]
fn the_m300_preset_meets_fig_6_and_tracks() {
    let s = run("single-waypoints-m300.toml");
    assert_eq!(s.status, Outcome::Completed);
    let u = &s.uavs[0];
    assert!(u.roll_pitch_settle_s.unwrap() < 3.0);
    assert!(u.yaw_settle_s.unwrap() < 2.0);
    assert!(u.formation_error_ss_max_m.unwrap() < 0.10);
}

#[test]
fn a_yaw_offset_at_take_off_converges_within_2_s() {
    let s = run("hover-yaw.toml");
    let u = &s.uavs[0];
    let t = u.yaw_convergence_time_s.unwrap();
    assert!(t > 0.5 && t < 2.0, "yaw converged at {t}");
    assert!(u.formation_error_ss_max_m.unwrap() < 0.05);
}

#[test]
fn the_double_integrator_tracks_a_circle_exactly_without_disturbances() {
    let s = run("circle-double-integrator.toml");
    let u = &s.uavs[0];
    assert!(
        u.formation_error_ss_max_m.unwrap() < 1e-3,
        "{:?}",
        u.formation_error_ss_max_m
    );
    assert!(u.convergence_time_s.unwrap() > 1.0);
    assert_eq!(u.roll_pitch_settle_s, None);
}

#[test]
fn fast_line_is_tracked_on_the_m300() {
    let s = run("line-25mps.toml");
    assert_eq!(s.status, Outcome::Completed);
    assert!(s.uavs[0].formation_error_ss_max_m.unwrap() < 0.1);
}

#[test]
fn several_uavs_fly_their_offsets_with_independent_noise() {
    let text = r#"
schema = 1
name = "three-followers"
duration_s = 20.0
seed = 4

[sim]
settle_s = 12.0

[leader]
kind = "circle"
center_m = [0.0, 0.0, 6.0]
radius_m = 8.0
speed_mps = 2.0

[[uav]]
id = 1
start_m = [8.0, 0.0, 0.0]
offset_m = [0.0, 0.0, 0.0]

[[uav]]
id = 7
start_m = [6.0, -2.0, 0.0]
offset_m = [-2.0, -2.0, 0.0]

[[uav]]
id = 3
start_m = [6.0, 2.0, 0.0]
offset_m = [-2.0, 2.0, 0.0]

[disturbance]
position_noise_m = 0.01
"#;
    let scenario = skein_io::parse_scenario(text, Path::new("three.toml")).unwrap();
    let mut sim = Simulation::new(scenario).unwrap();
    let mut rows = skein_sim::record::MemoryRecorder::default();
    let Ok(s) = sim.run(&mut rows, |_| true);
    assert_eq!(s.status, Outcome::Completed);
    let ids: Vec<u32> = s.uavs.iter().map(|u| u.id).collect();
    assert_eq!(ids, vec![1, 7, 3]);
    for u in &s.uavs {
        assert!(
            u.formation_error_ss_max_m.unwrap() < 0.05,
            "UAV {}: {:?}",
            u.id,
            u.formation_error_ss_max_m
        );
    }
    // Same controller, same kind of start: only the seeded noise streams differ.
    let noise = |id: u32| -> Vec<f64> {
        rows.rows
            .iter()
            .filter(|r| r.uav == id)
            .map(|r| r.measured_position_m.z - r.position_m.z)
            .collect()
    };
    assert_ne!(noise(7), noise(3));
    assert_eq!(rows.rows.len(), 3 * (20 * 50 + 1));
}
