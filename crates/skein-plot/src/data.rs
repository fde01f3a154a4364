//! A finished run directory, read back: the trajectory by UAV and column, the
//! transmissions, the summary and the scenario (obstacles, attack windows).

use crate::PlotError;
use skein_sim::{EventRow, Outcome, Scenario, TrajectoryRow};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A column of trajectory.csv a figure plots.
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
    pub fn of(self, r: &TrajectoryRow) -> f64 {
        match self {
            Column::T => r.t_s,
            Column::X => r.position_m.x,
            Column::Y => r.position_m.y,
            Column::Z => r.position_m.z,
            Column::Roll => r.roll_rad,
            Column::Pitch => r.pitch_rad,
            Column::Yaw => r.yaw_rad,
            Column::RollRate => r.body_rates_radps.x,
            Column::RollCmd => r.roll_cmd_rad,
            Column::PitchCmd => r.pitch_cmd_rad,
            Column::YawCmd => r.yaw_cmd_rad,
            Column::RefX => r.ref_position_m.x,
            Column::RefY => r.ref_position_m.y,
            Column::RefZ => r.ref_position_m.z,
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
    fn new(rows: &[&TrajectoryRow]) -> Self {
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

/// Everything a figure may need from one run.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub name: String,
    pub uavs: BTreeMap<u32, Series>,
    /// The transmissions (events.csv), in time order.
    pub events: Vec<EventRow>,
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
    /// Reads `dir` as `skein run` (or `skein launch`) left it, through skein-io's
    /// readers of its outputs; a cut last line (a killed run) is left out.
    pub fn load(dir: &Path) -> Result<Self, PlotError> {
        let rows = skein_io::read_trajectory(&dir.join("trajectory.csv"))?;
        let mut by_uav: BTreeMap<u32, Vec<&TrajectoryRow>> = BTreeMap::new();
        for r in &rows {
            by_uav.entry(r.uav).or_default().push(r);
        }
        let uavs: BTreeMap<u32, Series> = by_uav
            .into_iter()
            .map(|(id, r)| (id, Series::new(&r)))
            .collect();
        let events_path = dir.join("events.csv");
        let events = if events_path.is_file() {
            skein_io::read_events(&events_path)?
        } else {
            Vec::new()
        };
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
    use skein_sim::MessageKind;

    /// A trajectory.csv line in the writer's columns: time, UAV, z and the roll
    /// rate set, the rest zero.
    fn line(t: f64, uav: u32, z: f64, p: &str) -> String {
        skein_io::TRAJECTORY_COLUMNS
            .iter()
            .map(|c| match *c {
                "t_s" => t.to_string(),
                "uav" => uav.to_string(),
                "z_m" => z.to_string(),
                "p_radps" => p.to_string(),
                _ => "0".to_string(),
            })
            .collect::<Vec<_>>()
            .join(",")
    }

    #[test]
    fn a_run_directory_reads_into_typed_rows_events_and_status() {
        let dir = std::env::temp_dir().join(format!("skein-plot-data-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let header = skein_io::TRAJECTORY_COLUMNS.join(",");
        std::fs::write(
            dir.join("trajectory.csv"),
            format!(
                "{header}\n{}\n{}\n{}\n3,1,9",
                line(0.0, 1, 3.0, "nan"),
                line(0.0, 2, 3.0, "0"),
                line(1.0, 1, 3.5, "0"),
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
        assert_eq!(run.uavs[&1].col(Column::Z), &[3.0, 3.5]);
        assert_eq!(run.uavs[&2].col(Column::Z), &[3.0]);
        assert!(run.uavs[&1].col(Column::RollRate)[0].is_nan());
        assert_eq!(
            run.events
                .iter()
                .map(|e| (e.sender, e.kind))
                .collect::<Vec<_>>(),
            vec![(1, MessageKind::Trigger), (2, MessageKind::Monitor)]
        );
        std::fs::write(dir.join("summary.json"), r#"{"status": "finished"}"#).unwrap();
        assert!(Run::load(&dir).is_err(), "an unknown status is an error");
        std::fs::write(dir.join("trajectory.csv"), "t_s,uav\n0,1\n").unwrap();
        let err = Run::load(&dir).unwrap_err().to_string();
        assert!(
            err.contains("trajectory.csv") && err.contains("header"),
            "{err}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
