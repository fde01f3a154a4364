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
