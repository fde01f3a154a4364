//! A finished run directory, read back: the trajectory by UAV and column, the
//! transmissions, the summary and the scenario (obstacles, attack windows).

use crate::PlotError;
use serde::Deserialize;
use skein_sim::{Outcome, Scenario};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The trajectory.csv columns the figures read, as one typed record (the file has
/// more; they are skipped). Field names are the file's header names.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct TrajectoryRecord {
    pub t_s: f64,
    pub uav: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    pub p_radps: f64,
    pub roll_cmd_rad: f64,
    pub pitch_cmd_rad: f64,
    pub yaw_cmd_rad: f64,
    pub ref_x_m: f64,
    pub ref_y_m: f64,
    pub ref_z_m: f64,
    pub formation_error_m: f64,
    pub energy_j: f64,
}

/// A column of [`TrajectoryRecord`] a figure plots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    T,
    X,
    Y,
    Z,
    Roll,
    Pitch,
    Yaw,
    RollRate,
    RollCmd,
    PitchCmd,
    YawCmd,
    RefX,
    RefY,
    RefZ,
    FormationError,
    Energy,
}

impl Column {
    pub const ALL: [Column; 16] = [
        Column::T,
        Column::X,
        Column::Y,
        Column::Z,
        Column::Roll,
        Column::Pitch,
        Column::Yaw,
        Column::RollRate,
        Column::RollCmd,
        Column::PitchCmd,
        Column::YawCmd,
        Column::RefX,
        Column::RefY,
        Column::RefZ,
        Column::FormationError,
        Column::Energy,
    ];

    /// The value of this column in `r`.
    pub fn of(self, r: &TrajectoryRecord) -> f64 {
        match self {
            Column::T => r.t_s,
            Column::X => r.x_m,
            Column::Y => r.y_m,
            Column::Z => r.z_m,
            Column::Roll => r.roll_rad,
            Column::Pitch => r.pitch_rad,
            Column::Yaw => r.yaw_rad,
            Column::RollRate => r.p_radps,
            Column::RollCmd => r.roll_cmd_rad,
            Column::PitchCmd => r.pitch_cmd_rad,
            Column::YawCmd => r.yaw_cmd_rad,
            Column::RefX => r.ref_x_m,
            Column::RefY => r.ref_y_m,
            Column::RefZ => r.ref_z_m,
            Column::FormationError => r.formation_error_m,
            Column::Energy => r.energy_j,
        }
    }
}

/// One UAV's plotted columns, each a contiguous series over time.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Indexed by `Column as usize` (the order of [`Column::ALL`]).
    columns: Vec<Vec<f64>>,
}

impl Series {
    fn new(rows: &[TrajectoryRecord]) -> Self {
        let columns = Column::ALL
            .iter()
            .map(|c| rows.iter().map(|r| c.of(r)).collect())
            .collect();
        Self { columns }
    }

    /// The column over time.
    pub fn col(&self, c: Column) -> &[f64] {
        self.columns.get(c as usize).map_or(&[], Vec::as_slice)
    }
}

/// What a transmission was (events.csv's `kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventKind {
    /// A trigger instant: the sender updated its held control.
    Trigger,
    /// The event rule's monitoring message between triggers.
    Monitor,
}

/// One transmission (events.csv; the receivers and losses are not plotted).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Event {
    pub t_s: f64,
    pub sender: u32,
    pub kind: EventKind,
}

/// Everything a figure may need from one run.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub name: String,
    pub uavs: BTreeMap<u32, Series>,
    pub events: Vec<Event>,
    pub summary: serde_json::Value,
    /// summary.json's `status`, typed.
    pub status: Outcome,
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
        let mut reader = csv::ReaderBuilder::new()
            .flexible(true)
            .from_reader(whole.as_bytes());
        let malformed = |message: String| PlotError::Malformed {
            path: traj_path.clone(),
            message,
        };
        let header = reader
            .headers()
            .map_err(|e| malformed(e.to_string()))?
            .clone();
        if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
            return Err(malformed("empty file".into()));
        }
        let mut rows: BTreeMap<u32, Vec<TrajectoryRecord>> = BTreeMap::new();
        for (n, record) in reader.records().enumerate() {
            let record = record.map_err(|e| malformed(e.to_string()))?;
            if record.len() != header.len() {
                // A short line can only be a cut one: stop there.
                break;
            }
            let r: TrajectoryRecord = record
                .deserialize(Some(&header))
                .map_err(|e| malformed(format!("line {}: {e}", n + 2)))?;
            rows.entry(r.uav).or_default().push(r);
        }
        let uavs: BTreeMap<u32, Series> = rows
            .into_iter()
            .map(|(id, r)| (id, Series::new(&r)))
            .collect();
        let mut events = Vec::new();
        if let Ok(text) = std::fs::read_to_string(dir.join("events.csv")) {
            // A cut last line (a killed run) does not parse and is left out.
            let mut reader = csv::ReaderBuilder::new()
                .flexible(true)
                .from_reader(text.as_bytes());
            events.extend(reader.deserialize::<Event>().filter_map(Result::ok));
        }
        let summary_path = dir.join("summary.json");
        let summary: serde_json::Value =
            serde_json::from_str(&read(&summary_path)?).map_err(|e| PlotError::Malformed {
                path: summary_path.clone(),
                message: e.to_string(),
            })?;
        let status = serde_json::from_value::<Outcome>(summary["status"].clone()).map_err(|e| {
            PlotError::Malformed {
                path: summary_path.clone(),
                message: format!("`status`: {e}"),
            }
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
            status,
            scenario,
            scenario_text,
            attack_windows_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "t_s,uav,x_m,y_m,z_m,vx_mps,roll_rad,pitch_rad,yaw_rad,p_radps,roll_cmd_rad,pitch_cmd_rad,yaw_cmd_rad,ref_x_m,ref_y_m,ref_z_m,formation_error_m,energy_j";

    #[test]
    fn a_run_directory_reads_into_typed_rows_events_and_status() {
        let dir = std::env::temp_dir().join(format!("skein-plot-data-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let row = |t: f64, uav: u32| format!("{t},{uav},1,2,3,0,0,0,0,nan,0,0,0,1,2,3,0.5,{t}");
        std::fs::write(
            dir.join("trajectory.csv"),
            format!(
                "{HEADER}\n{}\n{}\n{}\n3,1,9",
                row(0.0, 1),
                row(0.0, 2),
                row(1.0, 1)
            ),
        )
        .unwrap();
        std::fs::write(
            dir.join("events.csv"),
            "t_s,sender,kind,receivers,lost\n0,1,trigger,2,\n0.5,2,monitor,1,\n1,1,trig",
        )
        .unwrap();
        std::fs::write(
            dir.join("summary.json"),
            r#"{"scenario": "typed", "status": "collision"}"#,
        )
        .unwrap();
        let run = Run::load(&dir).unwrap();
        assert_eq!(run.status, Outcome::Collision);
        for (k, c) in Column::ALL.iter().enumerate() {
            assert_eq!(*c as usize, k, "Column::ALL is in declaration order");
        }
        assert_eq!(
            run.uavs[&1].col(Column::T),
            &[0.0, 1.0],
            "the cut row is left out"
        );
        assert_eq!(run.uavs[&2].col(Column::Z), &[3.0]);
        assert!(run.uavs[&1].col(Column::RollRate)[0].is_nan());
        assert_eq!(
            run.events
                .iter()
                .map(|e| (e.sender, e.kind))
                .collect::<Vec<_>>(),
            vec![(1, EventKind::Trigger), (2, EventKind::Monitor)]
        );
        std::fs::write(dir.join("summary.json"), r#"{"status": "finished"}"#).unwrap();
        assert!(Run::load(&dir).is_err(), "an unknown status is an error");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
