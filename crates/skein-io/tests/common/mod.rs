//! What the scenario tests share: the shipped scenarios and a run to the end.
#![allow(dead_code)] // each test file uses its own part

use skein_io::load_scenario;
use skein_sim::{NullRecorder, Scenario, Simulation, Summary};
use std::path::{Path, PathBuf};

pub fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// A shipped scenario by file name.
pub fn load(file: &str) -> Scenario {
    load_scenario(&scenarios_dir().join(file)).unwrap()
}

/// Runs to the end without recording and returns the summary.
pub fn run(scenario: Scenario) -> Summary {
    let mut sim = Simulation::new(scenario).unwrap();
    let Ok(s) = sim.run(&mut NullRecorder, |_| true);
    s
}

/// Hands every message the members broadcast this tick to every member: those
/// that listen to its sender take it (through their receiving-side link models),
/// the others refuse it. What a network does between member simulations.
pub fn hand_over(members: &mut [Simulation]) {
    let sent: Vec<_> = members.iter_mut().flat_map(|m| m.take_outbox()).collect();
    for msg in &sent {
        for m in members.iter_mut() {
            let listens = m.member_sources().contains(&msg.header.sender);
            assert_eq!(
                m.deliver(msg).is_some(),
                listens,
                "UAV {:?} and {}",
                m.member_uav(),
                msg.header.sender
            );
        }
    }
}
