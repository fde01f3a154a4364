//! The avoider as a library: one UAV (an ideal double integrator with the shape of
//! the formation law as its attraction) flies at a column straight ahead; the
//! potential field, the barrier filter and both together, with the escape off and
//! on. Prints the closest approach and where each ends.
//!
//! `cargo run --release -p skein-examples --example 05_avoid_a_column`

use nalgebra::{Vector2, Vector3};
use skein_avoid::avoid::AccelLimits;
use skein_avoid::{AvoidanceConfig, AvoidanceMethod, Avoider, Kinematics, Obstacle, ObstacleMap};

fn main() {
    let map = ObstacleMap::new(vec![Obstacle::Column {
        center_m: Vector2::new(0.0, 0.0),
        radius_m: 0.3,
        height_m: None,
    }])
    .expect("a valid column");
    let limits = AccelLimits {
        horizontal_mps2: 6.0,
        vertical_mps2: 7.0,
        response_lag_s: 0.0,
    };
    let (start, goal) = (Vector3::new(-5.0, 0.0, 1.5), Vector3::new(5.0, 0.0, 1.5));
    let dt = 0.01;
    println!("| method | escape | closest clearance [m] | distance to goal at 30 s [m] | stalls |");
    println!("|---|---|---|---|---|");
    for method in [
        AvoidanceMethod::Apf,
        AvoidanceMethod::Cbf,
        AvoidanceMethod::ApfCbf,
    ] {
        for escape in [false, true] {
            let cfg = AvoidanceConfig {
                method,
                escape,
                ..AvoidanceConfig::default()
            };
            let mut avoider = Avoider::new(cfg, 1, 0.38, limits);
            let mut s = Kinematics {
                position_m: start,
                velocity_mps: Vector3::zeros(),
            };
            let mut closest = f64::INFINITY;
            for k in 0..3000 {
                let t = k as f64 * dt;
                // The slot moves from the start to the goal at 1 m/s.
                let along = (t / 10.0).min(1.0);
                let slot = start + (goal - start) * along;
                let slot_v = if along < 1.0 {
                    (goal - start) / 10.0
                } else {
                    Vector3::zeros()
                };
                let nominal = -(s.position_m - slot) * 8.0 - (s.velocity_mps - slot_v) * 5.66;
                let out = avoider.command(t, &s, &slot, &nominal, &[], &map);
                s.position_m += s.velocity_mps * dt + out.accel_mps2 * (0.5 * dt * dt);
                s.velocity_mps += out.accel_mps2 * dt;
                if let Some(q) = map.nearest(&s.position_m, 0.38, f64::INFINITY) {
                    closest = closest.min(q.clearance_m);
                }
            }
            println!(
                "| {} | {} | {closest:.3} | {:.2} | {} |",
                method.name(),
                if escape { "on" } else { "off" },
                (s.position_m - goal).norm(),
                avoider.stall_count()
            );
        }
    }
}
