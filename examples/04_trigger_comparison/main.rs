//! 04 — The same formation scenario under every triggering rule: formation error
//! against messages. Prints a Markdown table (the one in docs/control.md).
//!
//! `cargo run --release -p skein-examples --example 04_trigger_comparison [SCENARIO…]`

use skein_formation::{SelfTriggerRule, TriggerMode};
use skein_sim::Outcome;
use skein_sim::{ControllerKind, NullRecorder, Simulation};
use std::path::{Path, PathBuf};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let files = if args.is_empty() {
        vec![
            dir.join("pair-hover-self.toml"),
            dir.join("ring5-hover-self.toml"),
        ]
    } else {
        args
    };
    let modes = [
        TriggerMode::Continuous,
        TriggerMode::Periodic { rate_hz: 100.0 },
        TriggerMode::Event { use_h2: false },
        TriggerMode::SelfTriggered(SelfTriggerRule::Paper),
        TriggerMode::SelfTriggered(SelfTriggerRule::Predictive),
    ];
    for file in files {
        let base = skein_io::load_scenario(&file)?;
        if base.controller.kind != ControllerKind::FORMATION {
            return Err(format!("{}: not a formation scenario", file.display()).into());
        }
        println!(
            "\n{} ({} UAVs, {} s, settle {} s)\n",
            base.name,
            base.uavs.len(),
            base.duration_s,
            base.sim.settle_s
        );
        println!("| trigger | ss max [m] | ss rms [m] | messages / UAV / s | vs 100 Hz | triggers / UAV / s | min inter-event [ms] | mean inter-event [ms] | h1 violations / UAV / s |");
        println!("|---|---|---|---|---|---|---|---|---|");
        for mode in modes {
            let mut scenario = base.clone();
            scenario.controller.formation.trigger.mode = mode;
            let mut sim = Simulation::new(scenario)?;
            let Ok(s) = sim.run(&mut NullRecorder, |_| true);
            let f = s.formation.as_ref().expect("formation summary");
            let n = s.uavs.len() as f64;
            let per_s = |x: u64| x as f64 / (n * s.simulated_s);
            let triggers: u64 = s.uavs.iter().filter_map(|u| u.triggers).sum();
            let violations: u64 = s.uavs.iter().filter_map(|u| u.h1_violations).sum();
            let min_ie = s
                .uavs
                .iter()
                .filter_map(|u| u.min_inter_event_s)
                .fold(f64::INFINITY, f64::min);
            let mean_ie = s
                .uavs
                .iter()
                .filter_map(|u| u.mean_inter_event_s)
                .sum::<f64>()
                / n;
            println!(
                "| {} | {:.4} | {:.4} | {:.1} | {:.1} % | {:.1} | {:.0} | {:.0} | {:.1} |{}",
                mode.name(),
                f.formation_error_ss_max_m.unwrap_or(f64::NAN),
                f.formation_error_ss_rms_m.unwrap_or(f64::NAN),
                f.transmissions_per_uav_per_s,
                f.transmissions_per_uav_per_s,
                per_s(triggers),
                1000.0 * min_ie,
                1000.0 * mean_ie,
                per_s(violations),
                if s.status == Outcome::Completed {
                    String::new()
                } else {
                    format!(" {}", s.status)
                }
            );
        }
    }
    Ok(())
}
