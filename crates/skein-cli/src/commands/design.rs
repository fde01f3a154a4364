//! `skein design`: the formation design of a scenario as JSON.

use anyhow::Result;
use skein_io::load_scenario;
use skein_sim::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML, schema = 1).
    pub scenario: PathBuf,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        design(&self.scenario)
    }
}

/// Prints the design of the scenario at `path`; exit 2 when the design is refused.
pub fn design(path: &Path) -> Result<ExitCode> {
    let scenario = load_scenario(path)?;
    let json = design_json(&scenario).map_err(|e| crate::ops::pipeline::refusal(path, e))?;
    skein_io::say!("{}", serde_json::to_string_pretty(&json)?);
    if let Err(e) = scenario.validate() {
        eprintln!("{}", crate::ops::pipeline::refusal(path, e));
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

/// The formation design of `scenario` as `skein design` prints it (`refused`
/// says why `skein run` would refuse it); an error when there is no design.
pub fn design_json(scenario: &Scenario) -> Result<serde_json::Value, ScenarioError> {
    let graph = scenario.graph()?;
    let d = scenario.formation_design()?;
    // The vehicle's inner loop against the consensus loop's fastest mode
    // (docs/robustness.md); a design below the margin is refused as `skein run`
    // would refuse it, after its numbers are printed.
    let margins = skein_sim::DesignMargins::of(scenario, &d);
    let refused = scenario.validate().err();
    let f = &scenario.controller.formation;
    let chosen = f.choose.names();
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    let json = serde_json::json!({
        "scenario": scenario.name,
        "uavs": graph.ids(),
        "links": graph.link_count(),
        "P": rows(&d.p),
        "K1": rows(&d.k1),
        "H": rows(&d.h),
        "eig_M": d.eig_m.iter().map(|l| serde_json::json!({"re": l.re, "im": l.im})).collect::<Vec<_>>(),
        "eta1": d.gains.eta1,
        "q_weight": d.gains.q_weight,
        "chosen_gains": chosen,
        "hold_lead": d.gains.hold_lead,
        "xi1": d.gains.xi1,
        "trigger_min_dwell_s": f.flown_trigger(&d).min_dwell_s,
        "observer_input": f.observer_input.name(),
        "eta1_min": d.eta1_min,
        "gain_condition_holds": d.gain_condition_holds(),
        "norm_A_minus_HC": d.norm_a_minus_hc,
        "norm_BBtP": d.norm_bbt_p,
        "norm_H": d.norm_h,
        "tau2_s": d.tau2_s,
        "closed_loop_max_real_eig": d.closed_loop_max_real_eig,
        "riccati_residual": d.riccati_residual,
        "inner_bandwidth_radps": margins.vehicle_inner_bandwidth_radps,
        "consensus_fastest_mode_radps": margins.consensus_fastest_mode_radps,
        "observer_omega_rad_s": d.gains.observer_omega_radps,
        "outer_fastest_mode_radps": margins.consensus_fastest_mode_radps,
        "separation_ratio": margins.separation_ratio,
        "min_damping": margins.min_damping,
        "min_damping_full_loop": margins.min_damping_full_loop,
        "slowest_decay_full_loop_per_s": margins.slowest_decay_full_loop_per_s,
        "settling_time_s": margins.settling_time_s(),
        "min_damping_margin": skein_formation::design::MIN_DAMPING,
        "observer_separation_margin": skein_formation::design::OBSERVER_SEPARATION_MARGIN,
        "inner_to_observer_ratio": margins.inner_to_observer_ratio,
        "refused": refused.as_ref().map(ToString::to_string),
    });
    Ok(json)
}
