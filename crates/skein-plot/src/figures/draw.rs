//! The drawing of each figure on a plotters backend.

use super::{bounds, colour, legend, pe, points, FONT};
use crate::data::{Column, Run, Series};
use crate::PlotError;
use plotters::coord::Shift;
use plotters::prelude::*;
use skein_avoid::Obstacle;

/// 2-D paths through the obstacle field (the paper's Figs 2–4): obstacles, their
/// influence range, starts, the positions at t = 1 s and 2.5 s (Fig 3 a, b), ends.
pub(super) fn draw_paths<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> Result<(), PlotError> {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for s in run.uavs.values() {
        xs.extend_from_slice(s.col(Column::X));
        ys.extend_from_slice(s.col(Column::Y));
    }
    let influence = run
        .scenario
        .as_ref()
        .map_or(0.0, |s| s.avoidance.config.influence_range_m);
    let body = run
        .scenario
        .as_ref()
        .map_or(0.0, |s| s.vehicle.body_radius_m);
    let obstacles: Vec<Obstacle> = run
        .scenario
        .as_ref()
        .and_then(|s| s.obstacle_map().ok())
        .map(|m| m.obstacles().to_vec())
        .unwrap_or_default();
    for o in &obstacles {
        let (lo, hi) = o.xy_bounds();
        xs.extend([lo.x, hi.x]);
        ys.extend([lo.y, hi.y]);
    }
    let (x0, x1) = bounds(xs.into_iter());
    let (y0, y1) = bounds(ys.into_iter());
    // Equal scales on both axes.
    let span = (x1 - x0).max(y1 - y0);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: paths in the horizontal plane", run.name),
            (FONT, 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            cx - 0.5 * span..cx + 0.5 * span,
            cy - 0.5 * span..cy + 0.5 * span,
        )
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("x (east) [m]")
        .y_desc("y (north) [m]")
        .label_style((FONT, 14))
        .draw()
        .map_err(pe)?;
    draw_obstacles(&mut chart, &obstacles, body, influence)?;
    for (k, (id, s)) in run.uavs.iter().enumerate() {
        let c = colour(k);
        let t = s.col(Column::T);
        let path = points(s.col(Column::X), s.col(Column::Y));
        chart
            .draw_series(LineSeries::new(path.clone(), c.stroke_width(2)))
            .map_err(pe)?
            .label(format!("UAV {id}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        if let Some(&p) = path.first() {
            chart
                .draw_series(std::iter::once(Circle::new(p, 6, c.filled())))
                .map_err(pe)?;
        }
        if let Some(&p) = path.last() {
            chart
                .draw_series(std::iter::once(Cross::new(p, 7, c.stroke_width(3))))
                .map_err(pe)?;
        }
        for snap in [1.0, 2.5] {
            if let Some(i) = t.iter().position(|&ti| ti >= snap - 1e-9) {
                let p = path.get(i).copied();
                if let Some(p) = p {
                    chart
                        .draw_series(std::iter::once(TriangleMarker::new(p, 7, c.filled())))
                        .map_err(pe)?;
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{snap} s"),
                            (p.0 + 0.015 * span, p.1 + 0.01 * span),
                            (FONT, 13).into_font().color(&c),
                        )))
                        .map_err(pe)?;
                }
            }
        }
    }
    legend(&mut chart, 14, SeriesLabelPosition::MiddleRight)?;
    Ok(())
}

/// Obstacles in the horizontal plane: the solid, and where the centre of a UAV of
/// radius `body_m` enters the influence range `influence_m` (none when it is 0).
fn draw_obstacles<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    obstacles: &[Obstacle],
    body: f64,
    influence: f64,
) -> Result<(), PlotError> {
    // Obstacles: the solid, and where the UAV's centre enters the influence range
    // (drawn in data coordinates, so the geometry is exact at any size).
    let disc = |c: (f64, f64), r: f64| -> Vec<(f64, f64)> {
        (0..72)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 72.0;
                (c.0 + r * a.cos(), c.1 + r * a.sin())
            })
            .collect()
    };
    let zone_style = RGBColor(200, 120, 120).mix(0.25).filled();
    let solid = RGBColor(60, 60, 60).filled();
    for o in obstacles {
        match o {
            Obstacle::Column {
                center_m, radius_m, ..
            } => {
                let c = (center_m.x, center_m.y);
                if influence > 0.0 {
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            disc(c, radius_m + body + influence),
                            zone_style,
                        )))
                        .map_err(pe)?;
                }
                chart
                    .draw_series(std::iter::once(Polygon::new(disc(c, *radius_m), solid)))
                    .map_err(pe)?;
            }
            Obstacle::Sphere { center_m, radius_m } => {
                let c = (center_m.x, center_m.y);
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        disc(c, *radius_m),
                        solid.color.mix(0.6).filled(),
                    )))
                    .map_err(pe)?;
            }
            Obstacle::Box { min_m, max_m } => {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(min_m.x, min_m.y), (max_m.x, max_m.y)],
                        solid.color.mix(0.6).filled(),
                    )))
                    .map_err(pe)?;
            }
        }
    }
    Ok(())
}

/// Shades the attack windows of a time axis.
pub(super) fn shade_attacks<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    windows: &[(f64, f64)],
    y: (f64, f64),
) -> Result<(), PlotError> {
    chart
        .draw_series(windows.iter().map(|&(a, b)| {
            Rectangle::new(
                [(a, y.0), (b, y.1)],
                RGBColor(220, 50, 50).mix(0.12).filled(),
            )
        }))
        .map_err(pe)?;
    Ok(())
}

/// Stacked panels of `columns` against time, each with its reference (dashed).
pub(super) fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
    title: &str,
    panels: &[(Column, Option<Column>, &str, f64)],
) -> Result<(), PlotError> {
    let (header, body) = root.split_vertically(36);
    header
        .titled(&format!("{}: {title}", run.name), (FONT, 22))
        .map_err(pe)?;
    let areas = body.split_evenly((panels.len(), 1));
    for (area, (col, reference, label, scale)) in areas.iter().zip(panels) {
        let mut all: Vec<f64> = Vec::new();
        let mut tmax: f64 = 0.0;
        for s in run.uavs.values() {
            all.extend(s.col(*col).iter().map(|v| v * scale));
            if let Some(r) = reference {
                all.extend(s.col(*r).iter().map(|v| v * scale));
            }
            tmax = tmax.max(s.col(Column::T).last().copied().unwrap_or(0.0));
        }
        let y = bounds(all.into_iter());
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..tmax.max(1e-3), y.0..y.1)
            .map_err(pe)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(*label)
            .label_style((FONT, 13))
            .draw()
            .map_err(pe)?;
        shade_attacks(&mut chart, &run.attack_windows_s, y)?;
        for (k, (id, s)) in run.uavs.iter().enumerate() {
            let c = colour(k);
            let t = s.col(Column::T);
            let v: Vec<f64> = s.col(*col).iter().map(|v| v * scale).collect();
            chart
                .draw_series(LineSeries::new(points(t, &v), c.stroke_width(2)))
                .map_err(pe)?
                .label(format!("UAV {id}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            if let Some(r) = reference {
                let rv: Vec<f64> = s.col(*r).iter().map(|v| v * scale).collect();
                chart
                    .draw_series(DashedLineSeries::new(
                        points(t, &rv),
                        6,
                        4,
                        c.mix(0.7).stroke_width(1),
                    ))
                    .map_err(pe)?;
            }
        }
        legend(&mut chart, 12, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The 3-D trajectories (the paper's Fig 7).
pub(super) fn draw_3d<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> Result<(), PlotError> {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut zs = Vec::new();
    for s in run.uavs.values() {
        xs.extend_from_slice(s.col(Column::X));
        ys.extend_from_slice(s.col(Column::Y));
        zs.extend_from_slice(s.col(Column::Z));
    }
    let (x0, x1) = bounds(xs.into_iter());
    let (y0, y1) = bounds(ys.into_iter());
    let (z0, z1) = bounds(zs.into_iter());
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{}: 3-D trajectories", run.name), (FONT, 22))
        .margin(20)
        .build_cartesian_3d(x0..x1, z0.min(0.0)..z1, y0..y1)
        .map_err(pe)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.35;
        p.yaw = 0.6;
        p.scale = 0.8;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 12))
        .light_grid_style(BLACK.mix(0.08))
        .max_light_lines(3)
        .draw()
        .map_err(pe)?;
    for (k, (id, s)) in run.uavs.iter().enumerate() {
        let c = colour(k);
        let pts: Vec<(f64, f64, f64)> = s
            .col(Column::X)
            .iter()
            .zip(s.col(Column::Z))
            .zip(s.col(Column::Y))
            .map(|((x, z), y)| (*x, *z, *y))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(pe)?
            .label(format!("UAV {id} (x east, z up, y north)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, 13, SeriesLabelPosition::MiddleRight)?;
    Ok(())
}

/// Formation error against time (the paper's Fig 8) on a log scale, so that the
/// take-off and the steady state both show; attack windows shaded.
pub(super) fn draw_error<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> Result<(), PlotError> {
    const FLOOR_M: f64 = 1e-4;
    let mut tmax: f64 = 1e-3;
    let mut emax: f64 = 1e-2;
    for s in run.uavs.values() {
        tmax = tmax.max(s.col(Column::T).last().copied().unwrap_or(0.0));
        emax = emax.max(
            s.col(Column::FormationError)
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max),
        );
    }
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "{}: formation error ‖p_i − p_0 − q_i‖ (attacks shaded)",
                run.name
            ),
            (FONT, 20),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..tmax, (FLOOR_M..emax * 1.5).log_scale())
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("error [m] (log)")
        .label_style((FONT, 13))
        .draw()
        .map_err(pe)?;
    chart
        .draw_series(run.attack_windows_s.iter().map(|&(a, b)| {
            Rectangle::new(
                [(a, FLOOR_M), (b, emax * 1.5)],
                RGBColor(220, 50, 50).mix(0.12).filled(),
            )
        }))
        .map_err(pe)?;
    for (k, (id, s)) in run.uavs.iter().enumerate() {
        let c = colour(k);
        let e: Vec<f64> = s
            .col(Column::FormationError)
            .iter()
            .map(|v| v.max(FLOOR_M))
            .collect();
        chart
            .draw_series(LineSeries::new(
                points(s.col(Column::T), &e),
                c.stroke_width(2),
            ))
            .map_err(pe)?
            .label(format!("UAV {id}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, 13, SeriesLabelPosition::MiddleRight)?;
    Ok(())
}

/// When each UAV transmitted (a raster) and the distribution of the time between
/// its transmissions.
pub(super) fn draw_triggers<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> Result<(), PlotError> {
    let (header, body) = root.split_vertically(36);
    header
        .titled(&format!("{}: transmissions", run.name), (FONT, 22))
        .map_err(pe)?;
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 / 2);
    let ids: Vec<u32> = run.uavs.keys().copied().collect();
    let tmax = run
        .uavs
        .values()
        .filter_map(|s| s.col(Column::T).last().copied())
        .fold(1e-3, f64::max);
    let n = ids.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&top)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..tmax, 0.0..n)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("UAV")
        .y_labels(0)
        .disable_y_mesh()
        .label_style((FONT, 13))
        .draw()
        .map_err(pe)?;
    if ids.len() <= 40 {
        chart
            .draw_series(ids.iter().enumerate().map(|(k, id)| {
                Text::new(
                    format!("UAV {id}"),
                    (0.005 * tmax, k as f64 + 0.5),
                    (FONT, 13).into_font(),
                )
            }))
            .map_err(pe)?;
    }
    shade_attacks(&mut chart, &run.attack_windows_s, (0.0, n))?;
    for (k, id) in ids.iter().enumerate() {
        let c = colour(k);
        let row = k as f64;
        chart
            .draw_series(run.events.iter().filter(|e| e.sender == *id).map(|e| {
                PathElement::new(
                    vec![(e.t_s, row + 0.1), (e.t_s, row + 0.9)],
                    c.stroke_width(1),
                )
            }))
            .map_err(pe)?;
    }
    // Histogram of inter-event times, log-spaced bins from 1 ms to 10 s.
    let edges: Vec<f64> = (0..=40)
        .map(|i| 10f64.powf(-3.0 + i as f64 * 0.1))
        .collect();
    let mut counts: Vec<Vec<u64>> = vec![vec![0; edges.len() - 1]; ids.len()];
    for (k, id) in ids.iter().enumerate() {
        let times: Vec<f64> = run
            .events
            .iter()
            .filter(|e| e.sender == *id)
            .map(|e| e.t_s)
            .collect();
        for w in times.windows(2) {
            let dt = w[1] - w[0];
            if let Some(b) = edges.windows(2).position(|e| dt >= e[0] && dt < e[1]) {
                counts[k][b] += 1;
            }
        }
    }
    let cmax = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let mut hist = ChartBuilder::on(&bottom)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d((1e-3..10.0).log_scale(), 0.0..cmax * 1.1)
        .map_err(pe)?;
    hist.configure_mesh()
        .x_desc("time between a UAV's transmissions [s]")
        .y_desc("count")
        .label_style((FONT, 13))
        .draw()
        .map_err(pe)?;
    for (k, id) in ids.iter().enumerate() {
        let c = colour(k);
        let w = 1.0 / ids.len().max(1) as f64;
        hist.draw_series(
            counts[k]
                .iter()
                .enumerate()
                .filter(|(_, &n)| n > 0)
                .map(|(b, &n)| {
                    let (a, e) = (edges[b], edges[b + 1]);
                    let lo = a * (e / a).powf(k as f64 * w);
                    let hi = a * (e / a).powf((k as f64 + 1.0) * w);
                    Rectangle::new([(lo, 0.0), (hi, n as f64)], c.mix(0.8).filled())
                }),
        )
        .map_err(pe)?
        .label(format!("UAV {id}"))
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
    }
    legend(&mut hist, 12, SeriesLabelPosition::MiddleRight)?;
    Ok(())
}

/// Cumulative energy of one UAV under two controllers, the difference shaded (the
/// paper's Fig 9).
pub(super) fn draw_energy<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    a: (&str, &Series),
    b: (&str, &Series),
    uav: u32,
    title: &str,
) -> Result<(), PlotError> {
    let (ta, ea) = (a.1.col(Column::T), a.1.col(Column::Energy));
    let (tb, eb) = (b.1.col(Column::T), b.1.col(Column::Energy));
    let tmax = ta
        .last()
        .copied()
        .unwrap_or(1.0)
        .max(tb.last().copied().unwrap_or(1.0));
    let emax = ea
        .iter()
        .chain(eb)
        .copied()
        .filter(|v| v.is_finite())
        .fold(1.0, f64::max);
    let (header, body) = root.split_vertically(36);
    header.titled(title, (FONT, 22)).map_err(pe)?;
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 3 / 5);
    let mut chart = ChartBuilder::on(&top)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..tmax, 0.0..emax * 1.05)
        .map_err(pe)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("UAV {uav} energy [J]"))
        .label_style((FONT, 13))
        .draw()
        .map_err(pe)?;
    // The band between the two curves (sampled on a's time axis).
    let n = ta.len().min(tb.len()).min(ea.len()).min(eb.len());
    let mut band: Vec<(f64, f64)> = (0..n).map(|i| (ta[i], ea[i])).collect();
    band.extend((0..n).rev().map(|i| (tb[i], eb[i])));
    chart
        .draw_series(std::iter::once(Polygon::new(
            band,
            RGBColor(230, 159, 0).mix(0.35).filled(),
        )))
        .map_err(pe)?;
    for (k, (label, t, e)) in [(a.0, ta, ea), (b.0, tb, eb)].into_iter().enumerate() {
        let c = colour(k);
        chart
            .draw_series(LineSeries::new(points(t, e), c.stroke_width(2)))
            .map_err(pe)?
            .label(label.to_string())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, 13, SeriesLabelPosition::UpperLeft)?;
    let diff: Vec<f64> = (0..n).map(|i| eb[i] - ea[i]).collect();
    let d = bounds(diff.iter().copied().chain([0.0]));
    let mut dchart = ChartBuilder::on(&bottom)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..tmax, d.0..d.1)
        .map_err(pe)?;
    dchart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("{} − {} [J]", b.0, a.0))
        .label_style((FONT, 13))
        .draw()
        .map_err(pe)?;
    dchart
        .draw_series(AreaSeries::new(
            points(&ta[..n], &diff),
            0.0,
            RGBColor(230, 159, 0).mix(0.35),
        ))
        .map_err(pe)?;
    dchart
        .draw_series(LineSeries::new(
            points(&ta[..n], &diff),
            BLACK.stroke_width(1),
        ))
        .map_err(pe)?;
    Ok(())
}
