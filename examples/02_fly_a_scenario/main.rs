//! 02 — Load a scenario file, run it in memory and compute a metric of your own from
//! the recorded rows: the worst tracking error per axis after the settle time.

use skein_sim::record::MemoryRecorder;
use skein_sim::Simulation;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/single-waypoints.toml");
    let scenario = skein_io::load_scenario(&path)?;
    let settle_s = scenario.sim.settle_s;
    let mut sim = Simulation::new(scenario)?;
    let mut rows = MemoryRecorder::default();
    let Ok(summary) = sim.run(&mut rows, |_| true);
    let mut worst = [0.0f64; 3];
    for r in rows.rows.iter().filter(|r| r.t_s >= settle_s) {
        let e = r.position_m - r.ref_position_m;
        for (w, x) in worst.iter_mut().zip(e.iter()) {
            *w = w.max(x.abs());
        }
    }
    println!(
        "{}: {} ({} rows)",
        summary.scenario,
        summary.status,
        rows.rows.len()
    );
    println!(
        "worst error after {settle_s} s: x {:.3} m, y {:.3} m, z {:.3} m (summary: {:.3} m in norm)",
        worst[0],
        worst[1],
        worst[2],
        summary.uavs[0].formation_error_ss_max_m.unwrap_or(f64::NAN)
    );
    Ok(())
}
