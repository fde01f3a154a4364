//! Run outputs read back: trajectory.csv and events.csv as the engine's rows
//! (the inverse of [`crate::output`]; values round-trip exactly, since they were
//! written in shortest round-trip form), for exports of finished runs.

use crate::output::{EVENT_COLUMNS, TRAJECTORY_COLUMNS, TRAJECTORY_COLUMN_COUNT};
use crate::IoError;
use nalgebra::Vector3;
use skein_sim::{EventRow, MessageKind, TrajectoryRow};
use std::path::Path;

fn read(path: &Path) -> Result<String, IoError> {
    std::fs::read_to_string(path).map_err(|source| IoError::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn bad(path: &Path, line: usize, message: impl std::fmt::Display) -> IoError {
    IoError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    }
}

/// Lines of a CSV file after its header, which must be `expected`; a last line
/// without its newline (a run killed mid-write) is dropped.
fn body<'a>(text: &'a str, path: &Path, expected: &[&str]) -> Result<Vec<&'a str>, IoError> {
    let mut lines: Vec<&str> = text.lines().collect();
    if !text.ends_with('\n') {
        lines.pop();
    }
    let Some((header, rows)) = lines.split_first() else {
        return Err(bad(path, 1, "empty file (no header)"));
    };
    if *header != expected.join(",") {
        return Err(bad(path, 1, "not the header this Skein writes"));
    }
    Ok(rows.to_vec())
}

/// trajectory.csv as rows.
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryRow>, IoError> {
    let text = read(path)?;
    let lines = body(&text, path, TRAJECTORY_COLUMNS)?;
    let mut rows = Vec::with_capacity(lines.len());
    for (k, line) in lines.iter().enumerate() {
        let mut v = [0.0; TRAJECTORY_COLUMN_COUNT];
        let mut n = 0;
        for (i, field) in line.split(',').enumerate() {
            let Some(slot) = v.get_mut(i) else {
                return Err(bad(path, k + 2, "more fields than columns"));
            };
            *slot = field
                .parse()
                .map_err(|_| bad(path, k + 2, format!("`{field}` is not a number")))?;
            n = i + 1;
        }
        if n != TRAJECTORY_COLUMN_COUNT {
            return Err(bad(
                path,
                k + 2,
                format!("{n} fields, expected {TRAJECTORY_COLUMN_COUNT}"),
            ));
        }
        rows.push(row_of(&v));
    }
    Ok(rows)
}

fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// The row whose [`crate::trajectory_values`] are `v`.
fn row_of(v: &[f64; TRAJECTORY_COLUMN_COUNT]) -> TrajectoryRow {
    TrajectoryRow {
        t_s: v[0],
        uav: v[1] as u32,
        position_m: v3(&v[2..5]),
        velocity_mps: v3(&v[5..8]),
        roll_rad: v[8],
        pitch_rad: v[9],
        yaw_rad: v[10],
        body_rates_radps: v3(&v[11..14]),
        rotor_speeds_radps: [v[14], v[15], v[16], v[17]],
        accel_cmd_mps2: v3(&v[18..21]),
        roll_cmd_rad: v[21],
        pitch_cmd_rad: v[22],
        yaw_cmd_rad: v[23],
        thrust_cmd_n: v[24],
        ref_position_m: v3(&v[25..28]),
        ref_velocity_mps: v3(&v[28..31]),
        measured_position_m: v3(&v[31..34]),
        formation_error_m: v[34],
        wind_mps: v3(&v[35..38]),
        energy_j: v[38],
    }
}

/// events.csv as transmissions.
pub fn read_events(path: &Path) -> Result<Vec<EventRow>, IoError> {
    let text = read(path)?;
    let lines = body(&text, path, EVENT_COLUMNS)?;
    let ids = |s: &str, line: usize| -> Result<Vec<u32>, IoError> {
        s.split(';')
            .filter(|x| !x.is_empty())
            .map(|x| {
                x.parse()
                    .map_err(|_| bad(path, line, format!("`{x}` is not a UAV id")))
            })
            .collect()
    };
    let mut events = Vec::with_capacity(lines.len());
    for (k, line) in lines.iter().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let [t, sender, kind, receivers, lost] = f.as_slice() else {
            return Err(bad(path, k + 2, format!("{} fields, expected 5", f.len())));
        };
        let Some(kind) = MessageKind::from_name(kind) else {
            return Err(bad(path, k + 2, format!("unknown kind `{kind}`")));
        };
        events.push(EventRow {
            t_s: t
                .parse()
                .map_err(|_| bad(path, k + 2, "time is not a number"))?,
            sender: sender
                .parse()
                .map_err(|_| bad(path, k + 2, "sender is not a UAV id"))?,
            kind,
            receivers: ids(receivers, k + 2)?,
            lost: ids(lost, k + 2)?,
        });
    }
    Ok(events)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CsvTrajectoryWriter;
    use skein_sim::Recorder;

    #[test]
    fn rows_and_events_read_back_exactly() {
        let dir = std::env::temp_dir().join(format!("skein-io-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (traj, ev) = (dir.join("trajectory.csv"), dir.join("events.csv"));
        let mut w = CsvTrajectoryWriter::create_with_events(&traj, &ev).unwrap();
        let mut row = TrajectoryRow {
            t_s: 0.1 + 0.2,
            uav: 7,
            position_m: Vector3::new(1.0 / 3.0, -2.5e-17, 1e300),
            velocity_mps: Vector3::new(0.1, 0.2, 0.3),
            roll_rad: -0.0,
            pitch_rad: f64::NAN,
            yaw_rad: 3.0,
            body_rates_radps: Vector3::new(f64::NAN, 1.0, 2.0),
            rotor_speeds_radps: [1.0, 2.0, 3.0, 4.0],
            accel_cmd_mps2: Vector3::new(5.0, 6.0, 7.0),
            roll_cmd_rad: 0.5,
            pitch_cmd_rad: 0.25,
            yaw_cmd_rad: 0.125,
            thrust_cmd_n: 15.0,
            ref_position_m: Vector3::new(1.0, 2.0, 3.0),
            ref_velocity_mps: Vector3::new(0.0, 0.0, 0.0),
            measured_position_m: Vector3::new(1.1, 2.2, 3.3),
            formation_error_m: 0.01,
            wind_mps: Vector3::new(1.0, 0.0, -1.0),
            energy_j: 1234.5,
        };
        w.record(&row).unwrap();
        row.t_s = 0.5;
        w.record(&row).unwrap();
        let event = EventRow {
            t_s: 0.3,
            sender: 2,
            kind: MessageKind::Monitor,
            receivers: vec![1, 3],
            lost: vec![],
        };
        w.event(&event).unwrap();
        w.finish().unwrap();
        let rows = read_trajectory(&traj).unwrap();
        assert_eq!(rows.len(), 2);
        let same = |a: &TrajectoryRow, b: &TrajectoryRow| {
            crate::trajectory_values(a)
                .iter()
                .zip(crate::trajectory_values(b))
                .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
        };
        assert!(same(&rows[1], &row));
        assert_eq!(read_events(&ev).unwrap(), vec![event]);
        std::fs::write(&traj, "t_s,uav\n1,2\n").unwrap();
        let e = read_trajectory(&traj).unwrap_err().to_string();
        assert!(e.contains("trajectory.csv") && e.contains("line 1"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
