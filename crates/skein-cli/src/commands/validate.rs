//! `skein validate`: a scenario file checked without running it.

use anyhow::Result;
use skein_io::load_scenario;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML, schema = 1).
    pub scenario: PathBuf,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        validate(&self.scenario)
    }
}

/// Checks the scenario at `path` as the engine would build it.
pub fn validate(path: &Path) -> Result<ExitCode> {
    let scenario = load_scenario(path)?;
    // Building the engine checks what only the models can check.
    crate::ops::simulation(scenario.clone(), path)?;
    skein_io::say!(
        "{}: ok — \"{}\", {} UAV(s), {} s on the {} plant, vehicle {}",
        path.display(),
        scenario.name,
        scenario.uavs.len(),
        scenario.duration_s,
        scenario.sim.plant.name(),
        scenario.vehicle_preset.name()
    );
    Ok(ExitCode::SUCCESS)
}
