//! Figures and reports from a run killed mid-write: the cut last line is dropped,
//! everything before it is drawn.

use skein_io::{load_scenario, write_summary_atomic, CsvTrajectoryWriter};
use skein_plot::{plot_run, write_report, ReportSection, Run};
use skein_sim::Simulation;
use std::path::Path;

#[test]
fn a_cut_trajectory_still_plots_and_reports() {
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let file = scenarios.join("pair-dos-50.toml");
    let dir = std::env::temp_dir().join(format!("skein-plot-partial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&file, dir.join("scenario.toml")).unwrap();
    let mut sim = Simulation::new(load_scenario(&file).unwrap()).unwrap();
    let mut w = CsvTrajectoryWriter::create_with_events(
        &dir.join("trajectory.csv"),
        &dir.join("events.csv"),
    )
    .unwrap();
    let summary = sim.run(&mut w, |_| true).unwrap();
    w.finish().unwrap();
    write_summary_atomic(&dir.join("summary.json"), &summary).unwrap();
    // Cut the trajectory in the middle of a line, as a kill inside a write would.
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let cut = text.len() * 2 / 3;
    std::fs::write(dir.join("trajectory.csv"), &text[..cut]).unwrap();
    let complete_lines = text[..cut].matches('\n').count() - 1;

    let run = Run::load(&dir).unwrap();
    let rows: usize = run
        .uavs
        .values()
        .map(|s| s.col(skein_plot::data::Column::T).len())
        .sum();
    assert_eq!(rows, complete_lines);
    assert_eq!(
        run.attack_windows_s.len(),
        20,
        "periodic attacks of pair-dos-50"
    );
    assert!(!run.events.is_empty());
    let figures = plot_run(&run, &dir.join("figures")).unwrap();
    let names: Vec<&str> = figures.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "paths",
            "position",
            "attitude",
            "trajectory_3d",
            "formation_error",
            "transmissions"
        ]
    );
    for f in &figures {
        assert!(std::fs::metadata(&f.svg).unwrap().len() > 1000);
        assert!(std::fs::metadata(&f.png).unwrap().len() > 1000);
    }
    let html = write_report(
        "partial",
        &[ReportSection {
            heading: "a cut run".into(),
            intro: "<script>alert(1)</script>".into(),
            run: Some(run),
            figures,
            preformatted: None,
        }],
        &dir.join("report.html"),
    )
    .unwrap();
    let html = std::fs::read_to_string(html).unwrap();
    // Text is escaped, never injected.
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    assert_eq!(html.matches("<figure class=\"skein-figure\"").count(), 6);
    std::fs::remove_dir_all(&dir).unwrap();
}
