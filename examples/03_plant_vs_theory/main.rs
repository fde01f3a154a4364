//! 03 — The same scenario on the 6-DOF quadrotor and on the paper's analysis model
//! (a double integrator per axis, exact zero-order hold, ideal inner loop). The gap
//! between the two is what the attitude loop and the motors cost.

use skein_sim::{NullRecorder, PlantKind, Simulation};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/single-waypoints.toml");
    let base = skein_io::load_scenario(&path)?;
    for plant in [PlantKind::Quadrotor, PlantKind::DoubleIntegrator] {
        let mut scenario = base.clone();
        scenario.sim.plant = plant;
        let mut sim = Simulation::new(scenario)?;
        let Ok(s) = sim.run(&mut NullRecorder, |_| true);
        let u = &s.uavs[0];
        println!(
            "{:<18} steady-state max {:.3} m, rms {:.3} m, converged at {:.2} s",
            plant.name(),
            u.formation_error_ss_max_m.unwrap_or(f64::NAN),
            u.formation_error_ss_rms_m.unwrap_or(f64::NAN),
            u.convergence_time_s.unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
