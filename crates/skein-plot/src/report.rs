//! One self-contained `report.html`: figures inlined (SVG), summary tables and the
//! scenario, no external resource of any kind, so it opens offline in any browser.

use crate::data::Run;
use crate::figures::Figure;
use crate::PlotError;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A part of the report: a run with its figures (and any extra text).
#[derive(Debug, Clone)]
pub struct ReportSection {
    pub heading: String,
    pub intro: String,
    pub run: Option<Run>,
    pub figures: Vec<Figure>,
    /// Extra Markdown-free HTML-escaped text shown as preformatted (e.g. a table).
    pub preformatted: Option<String>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "—".into(),
        serde_json::Value::Number(n) => n.as_f64().map_or_else(
            || n.to_string(),
            |x| {
                if x.fract() == 0.0 && x.abs() < 1e15 {
                    format!("{x:.0}")
                } else if x.abs() >= 100.0 {
                    format!("{x:.1}")
                } else {
                    format!("{x:.4}")
                }
            },
        ),
        serde_json::Value::String(s) => esc(s),
        serde_json::Value::Bool(b) => b.to_string(),
        other => esc(&other.to_string()),
    }
}

/// Per-UAV fields shown in the report's table, in order.
const UAV_FIELDS: [&str; 14] = [
    "formation_error_ss_max_m",
    "formation_error_ss_rms_m",
    "formation_error_max_m",
    "convergence_time_s",
    "roll_pitch_settle_s",
    "yaw_settle_s",
    "transmissions",
    "mean_inter_event_s",
    "energy_j",
    "mean_power_w",
    "min_obstacle_clearance_m",
    "min_separation_m",
    "stall_events",
    "reached_goal",
];

fn summary_tables(run: &Run, html: &mut String) {
    let s = &run.summary;
    let _ = write!(
        html,
        "<table><tr><th>status</th><td>{}</td><th>seed</th><td>{}</td><th>simulated</th><td>{} s</td><th>plant</th><td>{}</td><th>vehicle</th><td>{}</td><th>controller</th><td>{}</td></tr></table>",
        run.status,
        num(&s["seed"]),
        num(&s["simulated_s"]),
        num(&s["plant"]),
        num(&s["vehicle"]),
        num(&s["controller"])
    );
    if let Some(detail) = s["status_detail"].as_str() {
        let _ = write!(html, "<p class=\"warn\">{}</p>", esc(detail));
    }
    for (title, key) in [("Formation", "formation"), ("Avoidance", "avoidance")] {
        if let Some(obj) = s[key].as_object() {
            let _ = write!(html, "<h4>{title}</h4><table>");
            for (k, v) in obj {
                let _ = write!(html, "<tr><th>{}</th><td>{}</td></tr>", esc(k), num(v));
            }
            html.push_str("</table>");
        }
    }
    if let Some(uavs) = s["uavs"].as_array() {
        html.push_str("<h4>Per UAV</h4><div class=\"wide\"><table><tr><th>UAV</th>");
        let shown: Vec<&str> = UAV_FIELDS
            .iter()
            .copied()
            .filter(|f| uavs.iter().any(|u| !u[*f].is_null()))
            .collect();
        for f in &shown {
            let _ = write!(html, "<th>{}</th>", esc(f));
        }
        html.push_str("</tr>");
        for u in uavs {
            let _ = write!(html, "<tr><td>{}</td>", num(&u["id"]));
            for f in &shown {
                let _ = write!(html, "<td>{}</td>", num(&u[*f]));
            }
            html.push_str("</tr>");
        }
        html.push_str("</table></div>");
    }
}

fn inline_svg(path: &Path) -> Result<String, PlotError> {
    let text = std::fs::read_to_string(path).map_err(|e| PlotError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    // Drop the XML prolog; keep the <svg> element.
    let start = text.find("<svg").unwrap_or(0);
    Ok(text[start..].to_string())
}

/// Writes `out` (report.html) from the sections.
pub fn write_report(
    title: &str,
    sections: &[ReportSection],
    out: &Path,
) -> Result<PathBuf, PlotError> {
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\nbody{{font-family:'DejaVu Sans',Arial,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}\ntable{{border-collapse:collapse;margin:.5em 0;font-size:.85em}}td,th{{border:1px solid #bbb;padding:.2em .5em;text-align:left}}th{{background:#f0f0f0}}\nfigure{{margin:1.5em 0}}figure svg{{max-width:100%;height:auto;border:1px solid #ddd}}figcaption{{font-size:.9em;color:#444}}\npre{{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.8em}}.warn{{color:#a00}}nav a{{margin-right:1em}}.wide{{overflow-x:auto}}\n</style></head><body>\n<h1>{t}</h1>\n<p>Written by Skein {v}. Everything on this page is inside this one file.</p>\n<nav>",
        t = esc(title),
        v = env!("CARGO_PKG_VERSION")
    );
    for (k, s) in sections.iter().enumerate() {
        let _ = write!(html, "<a href=\"#s{k}\">{}</a>", esc(&s.heading));
    }
    html.push_str("</nav>\n");
    let mut n_figures = 0;
    for (k, s) in sections.iter().enumerate() {
        let _ = write!(html, "<section id=\"s{k}\"><h2>{}</h2>", esc(&s.heading));
        if !s.intro.is_empty() {
            let _ = write!(html, "<p>{}</p>", esc(&s.intro));
        }
        if let Some(run) = &s.run {
            summary_tables(run, &mut html);
        }
        if let Some(pre) = &s.preformatted {
            let _ = write!(html, "<pre>{}</pre>", esc(pre));
        }
        for f in &s.figures {
            n_figures += 1;
            let _ = write!(
                html,
                "<figure class=\"skein-figure\" id=\"{}\">{}<figcaption><b>{}.</b> {}</figcaption></figure>",
                esc(&format!("{k}-{}", f.name)),
                inline_svg(&f.svg)?,
                esc(&f.title),
                esc(&f.caption)
            );
        }
        if let Some(run) = &s.run {
            if !run.scenario_text.is_empty() {
                let _ = write!(
                    html,
                    "<details><summary>Scenario file</summary><pre>{}</pre></details>",
                    esc(&run.scenario_text)
                );
            }
        }
        html.push_str("</section>\n");
    }
    // A check a headless browser can read back: every figure rendered with a size.
    let _ = write!(
        html,
        "<script>\nwindow.addEventListener('load', function () {{\n  var figs = document.querySelectorAll('figure.skein-figure svg');\n  var ok = 0;\n  figs.forEach(function (s) {{ var r = s.getBoundingClientRect(); if (r.width > 0 && r.height > 0) ok++; }});\n  document.body.setAttribute('data-figures', String(figs.length));\n  document.body.setAttribute('data-rendered', String(ok));\n  console.log('skein-report: ' + ok + ' of ' + {n_figures} + ' figures rendered');\n}});\n</script>\n</body></html>\n"
    );
    std::fs::write(out, html).map_err(|e| PlotError::Io {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(out.to_path_buf())
}
