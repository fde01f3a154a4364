//! `skein plot DIR`, `skein report DIR` and `skein paper`: figures and reports from
//! finished runs, and the paper's figure set in one command.

use anyhow::{Context, Result};
use skein_plot::{plot_energy, plot_run, write_report, Figure, ReportSection, Run};
use skein_sim::Outcome;
use std::path::Path;
use std::process::ExitCode;

/// `skein plot DIR` and `skein report DIR`.
#[derive(clap::Args)]
pub struct DirArgs {
    pub dir: std::path::PathBuf,
}

/// `skein paper`.
#[derive(clap::Args)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    pub out: std::path::PathBuf,
    /// Where the shipped scenarios are.
    #[arg(long, default_value = "scenarios")]
    pub scenarios: std::path::PathBuf,
    #[arg(long, short)]
    pub quiet: bool,
}

impl PaperArgs {
    pub fn exec(self) -> Result<ExitCode> {
        paper(&self.scenarios, &self.out, self.quiet)
    }
}

/// The controllers of a `skein compare` directory, in order, if it is one.
fn compare_controllers(dir: &Path) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("compare.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(
        v["controllers"]
            .as_array()?
            .iter()
            .filter_map(|c| c.as_str().map(str::to_string))
            .collect(),
    )
}

/// Plots a run directory (or every run of a compare directory, plus the energy
/// comparison of its first two controllers); returns the report sections.
pub fn plot_dir(dir: &Path) -> Result<Vec<ReportSection>> {
    if let Some(controllers) = compare_controllers(dir) {
        let mut sections = Vec::new();
        let mut runs = Vec::new();
        for c in &controllers {
            let sub = dir.join(c);
            let run = Run::load(&sub)
                .with_context(|| format!("{}: not a run directory", sub.display()))?;
            let figures = plot_run(&run, &sub.join("figures"))?;
            runs.push((c.clone(), run.clone()));
            sections.push(ReportSection {
                heading: format!("{} under {c}", run.name),
                intro: String::new(),
                run: Some(run),
                figures,
                preformatted: None,
            });
        }
        if runs.len() >= 2 {
            let uav = runs[0].1.uavs.keys().next().copied().unwrap_or(1);
            let fig = plot_energy(
                (&runs[0].0, &runs[0].1),
                (&runs[1].0, &runs[1].1),
                uav,
                &dir.join("figures"),
            )?;
            let table = std::fs::read_to_string(dir.join("compare.md")).unwrap_or_default();
            sections.insert(
                0,
                ReportSection {
                    heading: "Comparison".into(),
                    intro: format!(
                        "The same scenario, seed and disturbances under {}.",
                        controllers.join(", ")
                    ),
                    run: None,
                    figures: vec![fig],
                    preformatted: Some(table),
                },
            );
        }
        return Ok(sections);
    }
    let run = Run::load(dir).with_context(|| format!("{}: not a run directory", dir.display()))?;
    let figures = plot_run(&run, &dir.join("figures"))?;
    Ok(vec![ReportSection {
        heading: run.name.clone(),
        intro: String::new(),
        run: Some(run),
        figures,
        preformatted: None,
    }])
}

fn list(figures: &[Figure]) {
    for f in figures {
        skein_io::say!("  {} ({})", f.svg.display(), f.png.display());
    }
}

pub fn plot(dir: &Path) -> Result<ExitCode> {
    let sections = plot_dir(dir)?;
    skein_io::say!("wrote:");
    for s in &sections {
        list(&s.figures);
    }
    Ok(ExitCode::SUCCESS)
}

pub fn report(dir: &Path) -> Result<ExitCode> {
    let sections = plot_dir(dir)?;
    let title = sections
        .iter()
        .find_map(|s| s.run.as_ref().map(|r| r.name.clone()))
        .unwrap_or_else(|| "Skein report".into());
    let out = write_report(
        &format!("Skein: {title}"),
        &sections,
        &dir.join("report.html"),
    )?;
    skein_io::say!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// One of the paper's experiments: the scenario, its figures and what they show.
struct PaperRun {
    scenario: &'static str,
    heading: &'static str,
    intro: &'static str,
    /// (figure of this run, file name in the paper set, paper figure)
    figures: &'static [(&'static str, &'static str)],
}

const PAPER_RUNS: [PaperRun; 3] = [
    PaperRun {
        scenario: "pair-field-paper.toml",
        heading: "§3.1 Obstacle avoidance (Figs 2–4)",
        intro: "The paper's eight-column field: the pair avoids on its own with the potential field and re-forms after the field.",
        figures: &[("paths", "fig2-4_obstacle_paths"), ("formation_error", "fig2-4_formation_error")],
    },
    PaperRun {
        scenario: "pair-track-self.toml",
        heading: "§3.2.1 Trajectory tracking (Figs 5–6)",
        intro: "The pair follows the leader through waypoints; position against reference and attitude against command.",
        figures: &[("position", "fig5_position"), ("attitude", "fig6_attitude"), ("transmissions", "fig5-6_transmissions")],
    },
    PaperRun {
        scenario: "pair-hover-self.toml",
        heading: "§3.2.2 Formation hover (Figs 7–8)",
        intro: "Take-off from the paper's start points into a formation around a hovering leader.",
        figures: &[("trajectory_3d", "fig7_trajectory_3d"), ("formation_error", "fig8_formation_error"), ("transmissions", "fig7-8_transmissions")],
    },
];

/// `skein paper`: every paper scenario, the figure for each of the paper's Figs
/// 2–9, and one report.
pub fn paper(scenarios: &Path, out: &Path, quiet: bool) -> Result<ExitCode> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let figdir = out.join("figures");
    std::fs::create_dir_all(&figdir)?;
    let mut sections = Vec::new();
    let mut ok = true;
    for p in &PAPER_RUNS {
        let file = scenarios.join(p.scenario);
        let dir = out.join(p.scenario.trim_end_matches(".toml"));
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("{}: cannot read", file.display()))?;
        let scenario = skein_io::parse_scenario(&text, &file)?;
        let outputs = crate::ops::Outputs { quiet, mcap: false };
        let (summary, wall) = crate::ops::run_scenario(scenario, &file, &text, &dir, outputs)?;
        ok &= summary.status == Outcome::Completed;
        if !quiet {
            eprintln!("{}: {} ({wall:.1} s)", p.scenario, summary.status);
        }
        let run = Run::load(&dir)?;
        let figures = plot_run(&run, &dir.join("figures"))?;
        let mut chosen = Vec::new();
        for (fig, name) in p.figures {
            if let Some(f) = figures.iter().find(|f| f.name == *fig) {
                let svg = figdir.join(format!("{name}.svg"));
                let png = figdir.join(format!("{name}.png"));
                std::fs::copy(&f.svg, &svg)?;
                std::fs::copy(&f.png, &png)?;
                chosen.push(Figure {
                    name: (*name).to_string(),
                    svg,
                    png,
                    ..f.clone()
                });
            }
        }
        sections.push(ReportSection {
            heading: p.heading.into(),
            intro: p.intro.into(),
            run: Some(run),
            figures: chosen,
            preformatted: None,
        });
    }
    // §3.2.3 energy (Fig 9): the self-triggered law against the traditional
    // leader–follower scheme on the paper's straight line at 25 m/s.
    let energy_file = scenarios.join("pair-line-25mps.toml");
    let cmp = out.join("pair-line-25mps-compare");
    use super::compare::CompareController;
    let code = super::compare::compare(
        &energy_file,
        &[
            CompareController::SelfPredictive,
            CompareController::LeaderFollower,
            CompareController::Continuous,
        ],
        Some(cmp.clone()),
        true,
    )?;
    ok &= code == ExitCode::SUCCESS;
    let mut cmp_sections = plot_dir(&cmp)?;
    if let Some(first) = cmp_sections.first_mut() {
        first.heading = "§3.2.3 Energy (Fig 9)".into();
        for f in &mut first.figures {
            let svg = figdir.join("fig9_energy.svg");
            let png = figdir.join("fig9_energy.png");
            std::fs::copy(&f.svg, &svg)?;
            std::fs::copy(&f.png, &png)?;
            f.svg = svg;
            f.png = png;
            f.name = "fig9_energy".into();
        }
        sections.push(first.clone());
    }
    let report = write_report(
        "Skein: the paper's experiments",
        &sections,
        &out.join("report.html"),
    )?;
    skein_io::say!("wrote the paper's figure set to {}:", figdir.display());
    for s in &sections {
        list(&s.figures);
    }
    skein_io::say!("and {}", report.display());
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
