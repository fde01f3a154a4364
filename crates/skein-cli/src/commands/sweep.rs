//! `skein sweep`: the tolerance map of periodic denial of service.

use anyhow::{Context, Result};
use skein_formation::agent::DenialEstimator;
use skein_formation::floquet::max_tolerated_duty;
use skein_net::AttackModel;
use skein_sim::Outcome;
use skein_sim::{NullRecorder, Scenario, Simulation};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A scenario file; for the tolerance map, a formation scenario whose
    /// [attack] section is replaced by periodic attacks.
    pub scenario: PathBuf,
    /// Tolerance map: attack periods in seconds (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    pub periods: Vec<f64>,
    /// Campaign: run this many seeds.
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Campaign: first seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Campaign: vary a parameter, NAME=LO:HI:COUNT (evenly spaced, ends
    /// included) or NAME=VALUE; repeat for a grid. Names: eta1, xi1, q_weight,
    /// observer_omega_rad_s, latency_ms, loss, wind_x_mps, wind_y_mps, mass_scale,
    /// inertia_scale, position_noise_m,
    /// influence_range_m, safety_distance_m, repulsion_gain, cbf_rate_per_s.
    #[arg(long)]
    pub vary: Vec<super::campaign::Vary>,
    /// Campaign: run only shard K of N (0-based, runs whose index is K mod N);
    /// combine the shards with `skein merge`.
    #[arg(long)]
    pub shard: Option<super::campaign::Shard>,
    /// Campaign: keep the runs OUT already has (from a killed or lost run of the
    /// same campaign) and run only the missing ones; the same final files.
    #[arg(long)]
    pub resume: bool,
    /// Output directory [default: out/<scenario name>-sweep or -campaign].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl Args {
    /// With --seeds: the campaign; without: the tolerance map.
    pub fn exec(self) -> Result<ExitCode> {
        let Some(count) = self.seeds else {
            return sweep(&self.scenario, &self.periods, self.out);
        };
        let base = skein_io::load_scenario(&self.scenario)?;
        super::campaign::campaign(
            &self.scenario,
            &base,
            super::campaign::CampaignPlan {
                first_seed: self.first_seed,
                count,
                vary: self.vary,
                shard: self.shard,
                resume: self.resume,
            },
            self.out,
            self.quiet,
        )
    }
}

const ESTIMATORS: [DenialEstimator; 4] = [
    DenialEstimator::Predictive,
    DenialEstimator::Paper,
    DenialEstimator::Hold,
    DenialEstimator::Zero,
];

/// Error during the attacks above which a run counts as not tolerated.
const TOLERATED_ERROR_M: f64 = 1.0;

/// Whether the scenario survives periodic attacks of `period_s` and `duty`: the run
/// completes, the error during the attacks stays under 1 m and recovers afterwards.
fn tolerated(
    base: &Scenario,
    estimator: DenialEstimator,
    period_s: f64,
    duty: f64,
) -> Result<bool> {
    let mut s = base.clone();
    let start_s = (0.4 * s.duration_s).min(20.0);
    let end_s = s.duration_s - 10.0;
    s.attack.model = AttackModel::Periodic {
        period_s,
        duty,
        start_s,
        end_s,
    };
    s.attack.estimator = estimator;
    let mut sim = Simulation::new(s).map_err(|e| anyhow::anyhow!("{e}"))?;
    let Ok(summary) = sim.run(&mut NullRecorder, |_| true);
    Ok(summary.status == Outcome::Completed
        && summary.uavs.iter().all(|u| {
            u.formation_error_max_during_attack_m
                .is_some_and(|e| e < TOLERATED_ERROR_M)
                && u.recovery_time_s.is_some()
        }))
}

fn simulated_max_duty(base: &Scenario, estimator: DenialEstimator, period_s: f64) -> Result<f64> {
    let (mut lo, mut hi) = (0.0, 0.95);
    if tolerated(base, estimator, period_s, hi)? {
        return Ok(hi);
    }
    while hi - lo > 0.025 {
        let mid = 0.5 * (lo + hi);
        if tolerated(base, estimator, period_s, mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

/// The tolerance map of the scenario at `path` over `periods` (tolerance.csv).
pub fn sweep(path: &Path, periods: &[f64], out: Option<PathBuf>) -> Result<ExitCode> {
    let base = skein_io::load_scenario(path)?;
    if base.controller.kind != skein_sim::ControllerKind::FORMATION {
        anyhow::bail!(
            "{}: `skein sweep` needs a formation scenario (controller.kind = \"formation\")",
            path.display()
        );
    }
    if base.duration_s < 30.0 {
        anyhow::bail!("{}: `skein sweep` needs duration_s ≥ 30 (attacks from 40 % of the run to 10 s before its end)", path.display());
    }
    let graph = base.graph().map_err(|e| anyhow::anyhow!("{e}"))?;
    let design = base
        .formation_design()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-sweep", base.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut csv =
        String::from("period_s,estimator,simulated_max_duty,exact_max_duty_double_integrator\n");
    skein_io::say!("| period [s] | estimator | simulated max duty ({} plant) | exact max duty (double integrator, Floquet) |", base.sim.plant.name());
    skein_io::say!("|---|---|---|---|");
    for &period in periods {
        if !(period > 0.0 && period.is_finite()) {
            anyhow::bail!("--periods: {period} is not a positive number");
        }
        for estimator in ESTIMATORS {
            let simulated = simulated_max_duty(&base, estimator, period)?;
            let exact = max_tolerated_duty(&design, &graph, estimator, period, 1e-3);
            let _ = writeln!(
                csv,
                "{period},{},{simulated:.3},{exact:.3}",
                estimator.name()
            );
            skein_io::say!(
                "| {period} | {} | {simulated:.3} | {exact:.3} |",
                estimator.name()
            );
        }
    }
    let file = out.join("tolerance.csv");
    std::fs::write(&file, csv).with_context(|| format!("{}: cannot write", file.display()))?;
    skein_io::say!("\nwrote {}", file.display());
    Ok(ExitCode::SUCCESS)
}
