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
    let sim = crate::ops::simulation(scenario.clone(), path)?;
    skein_io::say!(
        "{}: ok — \"{}\", {} UAV(s), {} s on the {} plant, vehicle {}",
        path.display(),
        scenario.name,
        scenario.uavs.len(),
        scenario.duration_s,
        scenario.sim.plant.name(),
        scenario.vehicle_preset.name()
    );
    if let Some(check) = scenario.envelope_check() {
        let margin = 100.0 * skein_sim::scenario::envelope::ENVELOPE_MARGIN;
        let line = |what: &str, d: &skein_sim::scenario::envelope::EnvelopeDemand| {
            format!(
                "{what} {:.0} % (t = {:.2} s, largest share {})",
                100.0 * d.ratio,
                d.t_s,
                d.source.field()
            )
        };
        let transient = check
            .transient
            .map(|d| format!("; {}", line("before it", &d)))
            .unwrap_or_default();
        skein_io::say!(
            "  envelope of the {} (a file may ask {margin:.0} %): {}; {}{transient}",
            scenario.vehicle_preset.name(),
            line("sustained", &check.sustained),
            line("in the steady-state window", &check.steady_window),
        );
    }
    for w in sim.warnings() {
        skein_io::say!("  warning: {w}");
    }
    Ok(ExitCode::SUCCESS)
}
