//! Obstacle and collision avoidance end to end (§3.1): scenario files in, the
//! issue's acceptance numbers out.

mod common;
use common::{load, run, scenarios_dir};
use skein_sim::Outcome;

use skein_avoid::AvoidanceMethod;
use skein_io::parse_scenario;
use std::path::Path;

#[test]
fn the_papers_field_is_crossed_without_collision_or_stall_and_reformed() {
    let s = run(load("pair-field-paper.toml"));
    assert_eq!(s.status, Outcome::Completed, "{:?}", s.status_detail);
    let a = s.avoidance.as_ref().unwrap();
    assert_eq!(a.method, skein_avoid::AvoidanceMethod::Apf);
    assert_eq!(a.obstacles, 8);
    assert_eq!(a.collisions, 0);
    assert_eq!(a.stall_events, 0);
    assert!(a.reached_goal && a.success);
    // Inter-UAV distance (centre to centre) never below the paper's 0.5 m.
    assert!(
        a.min_separation_m.unwrap() > 0.5,
        "{:?}",
        a.min_separation_m
    );
    assert!(a.min_obstacle_clearance_m.unwrap() > 0.0);
    let reform = a.reform_time_s.expect("re-formed");
    assert!(reform < 5.0, "re-formed {reform} s after the field");
    // The field really was in the way: both UAVs were deflected.
    for u in &s.uavs {
        assert!(
            u.avoidance_engaged_s.unwrap() > 0.2,
            "UAV {} never engaged",
            u.id
        );
        assert!(u.formation_error_max_m > 0.3);
        assert_eq!(u.reached_goal, Some(true));
        assert_eq!(u.stall_events, Some(0));
    }
    assert_eq!(s.formation.as_ref().unwrap().reform_time_s, Some(reform));
}

#[test]
fn the_barrier_methods_also_cross_the_papers_field_and_keep_their_clearance() {
    for method in [AvoidanceMethod::Cbf, AvoidanceMethod::ApfCbf] {
        let mut sc = load("pair-field-paper.toml");
        sc.avoidance.config.method = method;
        let min = sc.avoidance.config.min_clearance_m;
        let s = run(sc);
        let a = s.avoidance.as_ref().unwrap();
        assert!(a.success, "{method:?}: {:?}", s.status_detail);
        // The barrier holds on the real plant to within a few centimetres (the
        // filter works on the ideal double integrator; the inner loops lag it).
        assert!(
            a.min_obstacle_clearance_m.unwrap() > min - 0.03,
            "{method:?}: {:?}",
            a.min_obstacle_clearance_m
        );
    }
}

#[test]
fn without_avoidance_the_papers_field_ends_in_a_named_collision() {
    let mut sc = load("pair-field-paper.toml");
    sc.avoidance.config.method = AvoidanceMethod::None;
    let s = run(sc);
    assert_eq!(s.status, Outcome::Collision);
    let c = s.collision.as_ref().unwrap();
    let with = c.with.to_string();
    assert!(
        matches!(c.with, skein_sim::CollisionWith::Obstacle { .. }),
        "{with}"
    );
    assert!(
        with.starts_with("obstacle[") && with.contains("column at"),
        "{with}"
    );
    assert!(s.simulated_s < s.duration_s && (c.t_s - s.simulated_s).abs() < 0.01);
    let detail = s.status_detail.unwrap();
    assert!(detail.contains(&format!("UAV {}", c.uav)) && detail.contains(&with));
    let a = s.avoidance.unwrap();
    assert_eq!(a.collisions, 1);
    assert!(!a.success);
    assert!(a.min_obstacle_clearance_m.unwrap() < 0.0);
}

#[test]
fn uavs_flying_through_each_other_collide_and_the_avoider_prevents_it() {
    let text = |method: &str| {
        format!(
            r#"
schema = 1
name = "swap"
duration_s = 15.0
[sim]
control_rate_hz = 500
[vehicle]
preset = "iris"
[leader]
kind = "hover"
position_m = [0.0, 0.0, 2.0]
[controller]
kind = "pid"
[avoidance]
method = "{method}"
[[uav]]
id = 1
start_m = [-3.0, 0.0, 2.0]
offset_m = [3.0, 0.0, 0.0]
[[uav]]
id = 2
start_m = [3.0, 0.0, 2.0]
offset_m = [-3.0, 0.0, 0.0]
"#
        )
    };
    let s = run(parse_scenario(&text("none"), Path::new("swap.toml")).unwrap());
    assert_eq!(s.status, Outcome::Collision);
    let c = s.collision.unwrap();
    assert_eq!((c.uav, &c.with), (1, &skein_sim::CollisionWith::Uav(2)));
    for method in ["apf", "cbf", "apf+cbf"] {
        let s = run(parse_scenario(&text(method), Path::new("swap.toml")).unwrap());
        let a = s.avoidance.as_ref().unwrap();
        assert!(a.success, "{method}: {:?} {:?}", s.status_detail, a);
        assert!(a.min_separation_gap_m.unwrap() > 0.0, "{method}");
    }
}

#[test]
fn the_collinear_trap_stalls_a_plain_apf_and_the_escape_gets_out() {
    let mut plain = load("pair-trap.toml");
    plain.avoidance.config.escape = false;
    let s = run(plain);
    assert_eq!(s.status, Outcome::Completed);
    let a = s.avoidance.as_ref().unwrap();
    assert!(!a.reached_goal, "a plain APF should stall in the trap");
    assert!(s.uavs[0].formation_error_final_m > 3.0);
    assert_eq!(a.collisions, 0);

    for method in [
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf,
    ] {
        let mut sc = load("pair-trap.toml");
        sc.avoidance.config.method = method;
        let s = run(sc);
        let a = s.avoidance.as_ref().unwrap();
        assert!(a.success, "{method:?}: {:?} {:?}", s.status_detail, a);
        let u1 = &s.uavs[0];
        assert!(
            u1.stall_events.unwrap() >= 1,
            "{method:?}: no stall detected"
        );
        assert!(!u1.stall_times_s.as_ref().unwrap().is_empty());
    }
}

#[test]
fn the_3d_field_is_crossed_over_and_around() {
    let s = run(load("pair-field-3d.toml"));
    let a = s.avoidance.as_ref().unwrap();
    assert!(a.success, "{:?} {:?}", s.status_detail, a);
    assert_eq!(a.obstacles, 5);
    assert!(a.min_obstacle_clearance_m.unwrap() > 0.05);
}

#[test]
fn ten_uavs_cross_a_dense_random_forest() {
    let s = run(load("ten-forest.toml"));
    let a = s.avoidance.as_ref().unwrap();
    assert!(a.success, "{:?} {:?}", s.status_detail, a);
    assert_eq!(a.obstacles, 60);
    assert_eq!(s.uavs.len(), 10);
    assert!(a.min_separation_gap_m.unwrap() > 0.0);
}

#[test]
fn each_seed_draws_its_own_forest_and_the_same_seed_the_same_run() {
    let mut a = load("pair-forest.toml");
    a.seed = 11;
    let mut b = a.clone();
    b.seed = 12;
    let ma = a.obstacle_map().unwrap();
    let mb = b.obstacle_map().unwrap();
    assert_eq!(ma.len(), 25);
    assert_ne!(ma.obstacles(), mb.obstacles());
    assert_eq!(ma.obstacles(), a.obstacle_map().unwrap().obstacles());
    let s1 = serde_json::to_string(&run(a.clone())).unwrap();
    let s2 = serde_json::to_string(&run(a)).unwrap();
    assert_eq!(s1, s2);
}

#[test]
fn bad_obstacles_and_avoidance_fields_are_named() {
    let base = std::fs::read_to_string(scenarios_dir().join("pair-field-paper.toml")).unwrap();
    let err = |text: &str| {
        parse_scenario(text, Path::new("x.toml"))
            .unwrap_err()
            .to_string()
    };
    let e = err(&base.replacen("center_m = [-0.8, 2.3]", "center_m = [-0.8, 2.3, 1.0]", 1));
    assert!(e.contains("obstacle[0].center_m"), "{e}");
    let e = err(&base.replacen("radius_m = 0.1", "radius_m = -0.1", 1));
    assert!(e.contains("obstacle[0].radius_m"), "{e}");
    let e = err(&base.replace("method = \"apf\"", "method = \"magic\""));
    assert!(e.contains("avoidance.method") && e.contains("magic"), "{e}");
    let e = err(&base.replace("influence_range_m = 0.5", "influence_range_m = 0.05"));
    assert!(e.contains("avoidance.min_clearance_m"), "{e}");
    let e = err(&base.replace(
        "[[obstacle]]\nkind = \"column\"\ncenter_m = [-0.8, 2.3]",
        "[[obstacle]]\nkind = \"box\"\ncenter_m = [-0.8, 2.3]",
    ));
    assert!(
        e.contains("obstacle[0].center_m") && e.contains("box"),
        "{e}"
    );
    // A start inside an obstacle.
    let e = err(&base.replace("center_m = [-0.8, 2.3]", "center_m = [-2.0, 1.0]"));
    assert!(
        e.contains("uav[0].start_m") && e.contains("obstacle[0]"),
        "{e}"
    );
    let e = err(&format!("{base}\n[[obstacle]]\nkind = \"cylinder\"\n"));
    assert!(e.contains("cylinder"), "{e}");
}
