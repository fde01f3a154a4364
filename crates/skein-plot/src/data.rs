//! A finished run directory, read back: the trajectory by UAV and column, the
//! transmissions, the summary and the scenario (obstacles, attack windows).

use crate::PlotError;
use skein_sim::Scenario;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One UAV's logged columns, by trajectory.csv header name.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub columns: BTreeMap<String, Vec<f64>>,
}

impl Series {
    /// The column, or an error naming it.
    pub fn col(&self, name: &str) -> Result<&[f64], PlotError> {
        self.columns
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| PlotError::Missing(format!("trajectory.csv column `{name}`")))
    }
}

/// One transmission (events.csv).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub t_s: f64,
    pub sender: u32,
    pub kind: String,
}

/// Everything a figure may need from one run.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub name: String,
    pub uavs: BTreeMap<u32, Series>,
    pub events: Vec<Event>,
    pub summary: serde_json::Value,
    pub scenario: Option<Scenario>,
    pub scenario_text: String,
    /// Attack windows (start, end) of the scenario's schedule.
    pub attack_windows_s: Vec<(f64, f64)>,
}

fn read(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|e| PlotError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

impl Run {
    /// Reads `dir` as `skein run` left it.
    pub fn load(dir: &Path) -> Result<Self, PlotError> {
        let traj_path = dir.join("trajectory.csv");
        let text = read(&traj_path)?;
        // A killed run may leave a cut last line, even one cut inside its last
        // field (the column count then still matches): only lines that end in a
        // newline were written whole.
        let whole = match text.rfind('\n') {
            Some(end) => &text[..=end],
            None => "",
        };
        let mut lines = whole.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| PlotError::Malformed {
                path: traj_path.clone(),
                message: "empty file".into(),
            })?
            .split(',')
            .map(str::to_string)
            .collect();
        let uav_col =
            header
                .iter()
                .position(|h| h == "uav")
                .ok_or_else(|| PlotError::Malformed {
                    path: traj_path.clone(),
                    message: "no `uav` column".into(),
                })?;
        let mut uavs: BTreeMap<u32, Series> = BTreeMap::new();
        for (n, line) in lines.enumerate() {
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != header.len() {
                // A short line can only be a cut one: stop there.
                break;
            }
            let id: u32 = cells[uav_col].parse().map_err(|_| PlotError::Malformed {
                path: traj_path.clone(),
                message: format!("line {}: bad uav id {:?}", n + 2, cells[uav_col]),
            })?;
            let s = uavs.entry(id).or_default();
            for (h, c) in header.iter().zip(&cells) {
                let v = c.parse::<f64>().unwrap_or(f64::NAN);
                s.columns.entry(h.clone()).or_default().push(v);
            }
        }
        let mut events = Vec::new();
        if let Ok(text) = std::fs::read_to_string(dir.join("events.csv")) {
            for line in text.lines().skip(1) {
                let cells: Vec<&str> = line.split(',').collect();
                if cells.len() < 3 {
                    continue;
                }
                if let (Ok(t_s), Ok(sender)) = (cells[0].parse(), cells[1].parse()) {
                    events.push(Event {
                        t_s,
                        sender,
                        kind: cells[2].to_string(),
                    });
                }
            }
        }
        let summary_path = dir.join("summary.json");
        let summary: serde_json::Value =
            serde_json::from_str(&read(&summary_path)?).map_err(|e| PlotError::Malformed {
                path: summary_path.clone(),
                message: e.to_string(),
            })?;
        let scenario_path = dir.join("scenario.toml");
        let scenario_text = std::fs::read_to_string(&scenario_path).unwrap_or_default();
        let scenario = skein_io::parse_scenario(&scenario_text, &scenario_path).ok();
        let attack_windows_s = scenario
            .as_ref()
            .and_then(|s| skein_net::AttackSchedule::new(&s.attack.model, s.duration_s).ok())
            .map(|a| a.windows().to_vec())
            .unwrap_or_default();
        Ok(Self {
            dir: dir.to_path_buf(),
            name: summary["scenario"].as_str().unwrap_or("run").to_string(),
            uavs,
            events,
            summary,
            scenario,
            scenario_text,
            attack_windows_s,
        })
    }
}
