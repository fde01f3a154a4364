//! The figures, each drawn once for SVG and once for PNG from the same code.

use crate::data::{Column, Run};
use crate::PlotError;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

mod draw;

use draw::{draw_3d, draw_energy, draw_error, draw_panels, draw_paths, draw_triggers};

/// One written figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem, e.g. `fig5_position`.
    pub name: String,
    pub title: String,
    /// What it shows and which of the paper's figures it corresponds to.
    pub caption: String,
    pub svg: PathBuf,
    pub png: PathBuf,
}

fn pe<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Distinct colours for UAVs (colour-blind-safe Okabe–Ito, then a few more).
const COLOURS: [RGBColor; 10] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(240, 228, 66),
    RGBColor(100, 60, 150),
    RGBColor(150, 80, 40),
];

fn colour(k: usize) -> RGBColor {
    COLOURS[k % COLOURS.len()]
}

const FONT: &str = "sans-serif";

/// Draws a figure to `<dir>/<name>.svg` and `.png` with the same drawing code.
macro_rules! render {
    ($dir:expr, $name:expr, $size:expr, |$root:ident| $body:expr) => {{
        let svg = $dir.join(format!("{}.svg", $name));
        let png = $dir.join(format!("{}.png", $name));
        {
            let $root = SVGBackend::new(&svg, $size).into_drawing_area();
            $root.fill(&WHITE).map_err(pe)?;
            $body?;
            $root.present().map_err(pe)?;
        }
        {
            let $root = BitMapBackend::new(&png, $size).into_drawing_area();
            $root.fill(&WHITE).map_err(pe)?;
            $body?;
            $root.present().map_err(pe)?;
        }
        (svg, png)
    }};
}

/// The series legend, the same on every figure.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, font_size))
        .position(position)
        .draw()
        .map_err(pe)
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

fn points(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect()
}

fn has_col(run: &Run, col: Column) -> bool {
    run.uavs
        .values()
        .next()
        .is_some_and(|s| s.col(col).iter().any(|v| v.is_finite()))
}

/// Every figure that applies to one run, written into `out` (created).
pub fn plot_run(run: &Run, out: &Path) -> Result<Vec<Figure>, PlotError> {
    std::fs::create_dir_all(out).map_err(|e| PlotError::Io {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    crate::register_font()?;
    let mut figs = Vec::new();
    let mut push = |name: &str, title: &str, caption: String, files: (PathBuf, PathBuf)| {
        figs.push(Figure {
            name: name.to_string(),
            title: title.to_string(),
            caption,
            svg: files.0,
            png: files.1,
        });
    };
    let has_obstacles = run
        .scenario
        .as_ref()
        .is_some_and(|s| !s.avoidance.obstacles.is_empty() || s.avoidance.field.is_some());
    let files = render!(out, "paths", (800, 800), |root| draw_paths(&root, run));
    push(
        "paths",
        "Paths in the horizontal plane",
        if has_obstacles {
            "Paths through the obstacle field (the paper's Figs 2–4): obstacles in black with the band where the UAV's centre is inside the influence range; ● start, ▲ positions at 1 s and 2.5 s (Fig 3 a, b), ✕ end.".into()
        } else {
            "Paths in the horizontal plane: ● start, ▲ positions at 1 s and 2.5 s, ✕ end.".into()
        },
        files,
    );
    let files = render!(out, "position", (1000, 800), |root| draw_panels(
        &root,
        run,
        "position and reference (dashed)",
        &[
            (Column::X, Some(Column::RefX), "x [m]", 1.0),
            (Column::Y, Some(Column::RefY), "y [m]", 1.0),
            (Column::Z, Some(Column::RefZ), "z [m]", 1.0),
        ],
    ));
    push("position", "Position against its reference", "Position of each UAV on each axis against its reference, the leader's state plus the UAV's offset, dashed (the paper's Fig 5).".into(), files);
    if has_col(run, Column::Roll) && has_col(run, Column::RollRate) {
        let d = 180.0 / std::f64::consts::PI;
        let files = render!(out, "attitude", (1000, 800), |root| draw_panels(
            &root,
            run,
            "attitude and its command (dashed)",
            &[
                (Column::Roll, Some(Column::RollCmd), "roll [°]", d),
                (Column::Pitch, Some(Column::PitchCmd), "pitch [°]", d),
                (Column::Yaw, Some(Column::YawCmd), "yaw [°]", d),
            ],
        ));
        push("attitude", "Attitude against its command", "Roll, pitch and yaw of each UAV against the inner loop's command, dashed (the paper's Fig 6).".into(), files);
    }
    let files = render!(out, "trajectory_3d", (900, 800), |root| draw_3d(&root, run));
    push(
        "trajectory_3d",
        "3-D trajectories",
        "The UAVs' trajectories in 3-D (the paper's Fig 7).".into(),
        files,
    );
    let files = render!(out, "formation_error", (1000, 450), |root| draw_error(
        &root, run
    ));
    push("formation_error", "Formation error", "Each UAV's distance from its slot, ‖p_i − p_0 − q_i‖, from the true state; attack windows shaded (the paper's Fig 8).".into(), files);
    if !run.events.is_empty() {
        let files = render!(out, "transmissions", (1000, 700), |root| draw_triggers(
            &root, run
        ));
        push("transmissions", "Transmissions", "When each UAV sent a message (attack windows shaded), and the distribution of the time between its messages.".into(), files);
    }
    Ok(figs)
}

/// The energy comparison of UAV `uav` between two runs of the same scenario (Fig 9).
pub fn plot_energy(
    a: (&str, &Run),
    b: (&str, &Run),
    uav: u32,
    out: &Path,
) -> Result<Figure, PlotError> {
    crate::register_font()?;
    std::fs::create_dir_all(out).map_err(|e| PlotError::Io {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    let sa =
        a.1.uavs
            .get(&uav)
            .ok_or_else(|| PlotError::Missing(format!("UAV {uav} in {}", a.1.dir.display())))?;
    let sb =
        b.1.uavs
            .get(&uav)
            .ok_or_else(|| PlotError::Missing(format!("UAV {uav} in {}", b.1.dir.display())))?;
    let title = format!("{}: energy of UAV {uav}, {} against {}", a.1.name, a.0, b.0);
    let files = render!(out, "energy", (1000, 750), |root| draw_energy(
        &root,
        (a.0, sa),
        (b.0, sb),
        uav,
        &title
    ));
    Ok(Figure {
        name: "energy".into(),
        title: "Energy of two controllers".into(),
        caption: format!(
            "Cumulative energy of UAV {uav} under {} and {}, the difference shaded (the paper's Fig 9).",
            a.0, b.0
        ),
        svg: files.0,
        png: files.1,
    })
}
