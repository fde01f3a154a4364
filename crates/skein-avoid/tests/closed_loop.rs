//! The avoider closed around an ideal double integrator with a PD attraction to a
//! goal (the shape of the formation law): clearances, stalls and escapes.

use nalgebra::{Vector2, Vector3};
use skein_avoid::avoid::AccelLimits;
use skein_avoid::{
    AvoidanceConfig, AvoidanceMethod, Avoider, Kinematics, Obstacle, ObstacleMap, PlannerMode,
};
use std::sync::Arc;

const DT: f64 = 0.01;
const LIMITS: AccelLimits = AccelLimits {
    horizontal_mps2: 6.0,
    vertical_mps2: 7.0,
    response_lag_s: 0.0,
};
const RADIUS_M: f64 = 0.38;
const SLOT_SPEED_MPS: f64 = 1.0;

fn column(x: f64, y: f64, r: f64) -> Obstacle {
    Obstacle::Column {
        center_m: Vector2::new(x, y),
        radius_m: r,
        height_m: None,
    }
}

struct Outcome {
    min_clearance_m: f64,
    min_gap_m: f64,
    final_distance_m: f64,
    stalls: u32,
}

/// Flies UAVs from `starts` to `goals` for `seconds`; each UAV's attraction point
/// moves from its start to its goal at 1 m/s (a slot on a moving leader).
fn fly(
    cfg: AvoidanceConfig,
    map: &ObstacleMap,
    starts: &[Vector3<f64>],
    goals: &[Vector3<f64>],
    seconds: f64,
) -> Outcome {
    let mut states: Vec<Kinematics> = starts
        .iter()
        .map(|&p| Kinematics {
            position_m: p,
            velocity_mps: Vector3::zeros(),
        })
        .collect();
    // The roadmap where the configuration plans, as the simulator builds it.
    let roadmap = cfg.roadmap(map, RADIUS_M).map(Arc::new);
    let mut avoiders: Vec<Avoider> = (0..starts.len())
        .map(|i| {
            let a = Avoider::new(cfg, i as u32 + 1, RADIUS_M, LIMITS);
            match &roadmap {
                Some(r) => a.with_roadmap(Arc::clone(r)),
                None => a,
            }
        })
        .collect();
    let (mut min_clearance_m, mut min_gap_m) = (f64::INFINITY, f64::INFINITY);
    let steps = (seconds / DT) as usize;
    for k in 0..steps {
        let t = k as f64 * DT;
        let snapshot = states.clone();
        for (i, s) in states.iter_mut().enumerate() {
            let path = goals[i] - starts[i];
            let along = (t * SLOT_SPEED_MPS / path.norm()).min(1.0);
            let slot = starts[i] + path * along;
            let slot_v = if along < 1.0 {
                path.normalize() * SLOT_SPEED_MPS
            } else {
                Vector3::zeros()
            };
            let e = s.position_m - slot;
            let mut nominal = -e * 8.0 - (s.velocity_mps - slot_v) * 5.66;
            let h = nominal.xy().norm();
            if h > LIMITS.horizontal_mps2 {
                nominal *= LIMITS.horizontal_mps2 / h;
            }
            let others: Vec<Kinematics> = snapshot
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, o)| *o)
                .collect();
            let out = avoiders[i].command(t, s, &slot, &nominal, &others, map);
            s.position_m += s.velocity_mps * DT + out.accel_mps2 * (0.5 * DT * DT);
            s.velocity_mps += out.accel_mps2 * DT;
            if let Some(q) = map.nearest(&s.position_m, RADIUS_M, f64::INFINITY) {
                min_clearance_m = min_clearance_m.min(q.clearance_m);
            }
        }
        for i in 0..states.len() {
            for j in i + 1..states.len() {
                let gap = (states[i].position_m - states[j].position_m).norm() - 2.0 * RADIUS_M;
                min_gap_m = min_gap_m.min(gap);
            }
        }
    }
    Outcome {
        min_clearance_m,
        min_gap_m,
        final_distance_m: states
            .iter()
            .zip(goals)
            .map(|(s, g)| (s.position_m - g).norm())
            .fold(0.0, f64::max),
        stalls: avoiders.iter().map(|a| a.stall_count()).sum(),
    }
}

/// The potential field (and barrier) alone: no roadmap, whatever the map.
fn cfg(method: AvoidanceMethod, escape: bool) -> AvoidanceConfig {
    AvoidanceConfig {
        method,
        escape,
        planner: PlannerMode::None,
        ..AvoidanceConfig::default()
    }
}

/// A wall of two columns square across the path: a true local minimum of the APF.
fn trap() -> (ObstacleMap, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let map = ObstacleMap::new(vec![column(0.0, 0.3, 0.25), column(0.0, -0.3, 0.25)]).unwrap();
    (
        map,
        vec![Vector3::new(-3.0, 0.0, 1.5)],
        vec![Vector3::new(3.0, 0.0, 1.5)],
    )
}

#[test]
fn plain_apf_stalls_in_the_collinear_trap() {
    let (map, s, g) = trap();
    let o = fly(cfg(AvoidanceMethod::Apf, false), &map, &s, &g, 20.0);
    assert!(o.min_clearance_m > 0.0, "collided: {}", o.min_clearance_m);
    assert!(
        o.final_distance_m > 2.0,
        "did not stall: {}",
        o.final_distance_m
    );
}

#[test]
fn every_method_escapes_the_trap_with_the_escape_on() {
    for method in [
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf,
    ] {
        let (map, s, g) = trap();
        let o = fly(cfg(method, true), &map, &s, &g, 25.0);
        assert!(o.stalls >= 1, "{method:?}: no stall detected");
        assert!(
            o.final_distance_m < 0.05,
            "{method:?}: stuck at {}",
            o.final_distance_m
        );
        assert!(o.min_clearance_m > 0.0, "{method:?}: collided");
    }
}

#[test]
fn the_roadmap_takes_every_method_round_the_trap_without_a_stall() {
    // The trap's two columns stand 0.1 m apart: closer than the UAV can pass, so
    // `auto` plans; the way goes round the wall with no stall and no escape.
    for method in [
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf,
    ] {
        let (map, s, g) = trap();
        let c = AvoidanceConfig {
            planner: PlannerMode::Auto,
            ..cfg(method, false)
        };
        let o = fly(c, &map, &s, &g, 25.0);
        assert_eq!(o.stalls, 0, "{method:?}");
        assert!(
            o.final_distance_m < 0.05,
            "{method:?}: {}",
            o.final_distance_m
        );
        assert!(o.min_clearance_m > 0.0, "{method:?}: collided");
    }
}

#[test]
fn the_barrier_keeps_its_clearance_head_on() {
    // Straight at a column, goal behind it, approach at full acceleration.
    let map = ObstacleMap::new(vec![column(0.0, 0.0, 0.3)]).unwrap();
    let c = cfg(AvoidanceMethod::Cbf, true);
    let o = fly(
        c,
        &map,
        &[Vector3::new(-6.0, 0.001, 1.5)],
        &[Vector3::new(6.0, 0.0, 1.5)],
        25.0,
    );
    assert!(
        o.min_clearance_m >= c.min_clearance_m - 1e-3,
        "clearance {}",
        o.min_clearance_m
    );
    assert!(o.final_distance_m < 0.05, "{}", o.final_distance_m);
}

#[test]
fn two_uavs_swapping_places_keep_apart() {
    let map = ObstacleMap::default();
    for method in [
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf,
    ] {
        let c = cfg(method, true);
        let o = fly(
            c,
            &map,
            &[Vector3::new(-3.0, 0.0, 1.5), Vector3::new(3.0, 0.0, 1.5)],
            &[Vector3::new(3.0, 0.0, 1.5), Vector3::new(-3.0, 0.0, 1.5)],
            30.0,
        );
        assert!(
            o.min_gap_m > 0.0,
            "{method:?}: bodies touched ({})",
            o.min_gap_m
        );
        if method != AvoidanceMethod::Apf {
            assert!(
                o.min_gap_m >= c.min_clearance_m - 1e-3,
                "{method:?}: gap {}",
                o.min_gap_m
            );
        }
        assert!(
            o.final_distance_m < 0.05,
            "{method:?}: {}",
            o.final_distance_m
        );
    }
}
