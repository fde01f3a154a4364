//! Run outputs: `trajectory.csv`, streamed in whole rows so a run killed half-way
//! leaves a valid (shorter) file, and `summary.json`, written atomically.

use crate::IoError;
use skein_sim::{EventRow, Recorder, Summary, TrajectoryRow};
use std::fmt::Write as _;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// How many columns trajectory.csv has.
pub const TRAJECTORY_COLUMN_COUNT: usize = 39;

/// Columns of trajectory.csv, one row per UAV per logged instant (long format).
pub const TRAJECTORY_COLUMNS: &[&str; TRAJECTORY_COLUMN_COUNT] = &[
    "t_s",
    "uav",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
    "p_radps",
    "q_radps",
    "r_radps",
    "rotor1_radps",
    "rotor2_radps",
    "rotor3_radps",
    "rotor4_radps",
    "ax_cmd_mps2",
    "ay_cmd_mps2",
    "az_cmd_mps2",
    "roll_cmd_rad",
    "pitch_cmd_rad",
    "yaw_cmd_rad",
    "thrust_cmd_n",
    "ref_x_m",
    "ref_y_m",
    "ref_z_m",
    "ref_vx_mps",
    "ref_vy_mps",
    "ref_vz_mps",
    "meas_x_m",
    "meas_y_m",
    "meas_z_m",
    "formation_error_m",
    "wind_x_mps",
    "wind_y_mps",
    "wind_z_mps",
    "energy_j",
];

/// Bytes buffered before a write; each write ends on a row boundary.
const CHUNK_BYTES: usize = 64 * 1024;

/// A file written in whole-row chunks: each write ends on a row boundary, so a kill
/// between writes never leaves half a row.
#[derive(Debug)]
struct ChunkedFile {
    path: PathBuf,
    file: File,
    buffer: String,
    rows: u64,
}

impl ChunkedFile {
    fn create(path: &Path, header: &str) -> Result<Self, IoError> {
        let file = File::create(path).map_err(|source| IoError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        let mut f = Self {
            path: path.to_path_buf(),
            file,
            buffer: String::with_capacity(CHUNK_BYTES + 1024),
            rows: 0,
        };
        f.buffer.push_str(header);
        f.buffer.push('\n');
        f.flush()?;
        Ok(f)
    }

    /// Ends the current row; writes the buffer once it is large enough.
    fn end_row(&mut self) -> Result<(), IoError> {
        self.buffer.push('\n');
        self.rows += 1;
        if self.buffer.len() >= CHUNK_BYTES {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), IoError> {
        self.file
            .write_all(self.buffer.as_bytes())
            .map_err(|source| IoError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.buffer.clear();
        Ok(())
    }

    fn finish(mut self) -> Result<u64, IoError> {
        self.flush()?;
        self.file.sync_all().map_err(|source| IoError::Write {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.rows)
    }
}

/// Columns of events.csv: one row per transmission.
pub const EVENT_COLUMNS: &[&str] = &["t_s", "sender", "kind", "receivers", "lost"];

/// Streams trajectory rows to trajectory.csv and transmissions to events.csv.
#[derive(Debug)]
pub struct CsvTrajectoryWriter {
    trajectory: ChunkedFile,
    events: Option<ChunkedFile>,
}

impl CsvTrajectoryWriter {
    /// Trajectory only.
    pub fn create(path: &Path) -> Result<Self, IoError> {
        Ok(Self {
            trajectory: ChunkedFile::create(path, &TRAJECTORY_COLUMNS.join(","))?,
            events: None,
        })
    }

    /// Trajectory and events (receivers and lost are `;`-separated UAV ids).
    pub fn create_with_events(trajectory: &Path, events: &Path) -> Result<Self, IoError> {
        Ok(Self {
            trajectory: ChunkedFile::create(trajectory, &TRAJECTORY_COLUMNS.join(","))?,
            events: Some(ChunkedFile::create(events, &EVENT_COLUMNS.join(","))?),
        })
    }

    pub fn rows(&self) -> u64 {
        self.trajectory.rows
    }

    /// Writes what is buffered and syncs the files; returns the trajectory rows.
    pub fn finish(self) -> Result<u64, IoError> {
        if let Some(events) = self.events {
            events.finish()?;
        }
        self.trajectory.finish()
    }
}

/// A row's values in the order of [`TRAJECTORY_COLUMNS`] (the UAV id as a number).
pub fn trajectory_values(r: &TrajectoryRow) -> [f64; TRAJECTORY_COLUMN_COUNT] {
    let (p, v, w, cmd) = (
        r.position_m,
        r.velocity_mps,
        r.body_rates_radps,
        r.accel_cmd_mps2,
    );
    let (rp, rv, m, wind) = (
        r.ref_position_m,
        r.ref_velocity_mps,
        r.measured_position_m,
        r.wind_mps,
    );
    let s = r.rotor_speeds_radps;
    [
        r.t_s,
        f64::from(r.uav),
        p.x,
        p.y,
        p.z,
        v.x,
        v.y,
        v.z,
        r.roll_rad,
        r.pitch_rad,
        r.yaw_rad,
        w.x,
        w.y,
        w.z,
        s[0],
        s[1],
        s[2],
        s[3],
        cmd.x,
        cmd.y,
        cmd.z,
        r.roll_cmd_rad,
        r.pitch_cmd_rad,
        r.yaw_cmd_rad,
        r.thrust_cmd_n,
        rp.x,
        rp.y,
        rp.z,
        rv.x,
        rv.y,
        rv.z,
        m.x,
        m.y,
        m.z,
        r.formation_error_m,
        wind.x,
        wind.y,
        wind.z,
        r.energy_j,
    ]
}

fn push(buf: &mut String, v: f64) {
    buf.push(',');
    if v.is_nan() {
        buf.push_str("nan");
    } else {
        // Shortest round-trip representation: deterministic and lossless.
        let _ = write!(buf, "{v}");
    }
}

impl Recorder for CsvTrajectoryWriter {
    type Error = IoError;

    fn record(&mut self, r: &TrajectoryRow) -> Result<(), IoError> {
        let b = &mut self.trajectory.buffer;
        let _ = write!(b, "{}", r.t_s);
        let _ = write!(b, ",{}", r.uav);
        for v in &trajectory_values(r)[2..] {
            push(b, *v);
        }
        self.trajectory.end_row()
    }

    fn event(&mut self, e: &EventRow) -> Result<(), IoError> {
        let Some(f) = self.events.as_mut() else {
            return Ok(());
        };
        let join = |ids: &[u32]| {
            ids.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(";")
        };
        let _ = write!(
            f.buffer,
            "{},{},{},{},{}",
            e.t_s,
            e.sender,
            e.kind,
            join(&e.receivers),
            join(&e.lost)
        );
        f.end_row()
    }
}

/// summary.json's text.
pub fn summary_text(summary: &Summary) -> Result<String, serde_json::Error> {
    let mut text = serde_json::to_string_pretty(summary)?;
    text.push('\n');
    Ok(text)
}

/// Writes summary.json through a temporary file and a rename, so readers never see
/// a half-written summary.
pub fn write_summary_atomic(path: &Path, summary: &Summary) -> Result<(), IoError> {
    let err = |source| IoError::Write {
        path: path.to_path_buf(),
        source,
    };
    let text = summary_text(summary).map_err(|e| err(std::io::Error::other(e)))?;
    let tmp = path.with_extension("json.tmp");
    {
        let mut f = File::create(&tmp).map_err(err)?;
        f.write_all(text.as_bytes()).map_err(err)?;
        f.sync_all().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn row(t: f64) -> TrajectoryRow {
        TrajectoryRow {
            t_s: t,
            uav: 1,
            position_m: Vector3::new(1.0, 2.0, 3.0),
            velocity_mps: Vector3::zeros(),
            roll_rad: 0.1,
            pitch_rad: -0.1,
            yaw_rad: 0.0,
            body_rates_radps: Vector3::repeat(f64::NAN),
            rotor_speeds_radps: [500.0; 4],
            accel_cmd_mps2: Vector3::zeros(),
            roll_cmd_rad: 0.0,
            pitch_cmd_rad: 0.0,
            yaw_cmd_rad: 0.0,
            thrust_cmd_n: 14.9,
            ref_position_m: Vector3::zeros(),
            ref_velocity_mps: Vector3::zeros(),
            measured_position_m: Vector3::zeros(),
            formation_error_m: 0.25,
            wind_mps: Vector3::zeros(),
            energy_j: 12.5,
        }
    }

    #[test]
    fn every_row_has_every_column() {
        let dir = std::env::temp_dir().join(format!("skein-io-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("trajectory.csv");
        let mut w = CsvTrajectoryWriter::create(&path).unwrap();
        for k in 0..5000 {
            w.record(&row(k as f64 * 0.02)).unwrap();
        }
        assert_eq!(w.finish().unwrap(), 5000);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5001);
        for l in &lines {
            assert_eq!(l.split(',').count(), TRAJECTORY_COLUMNS.len(), "{l}");
        }
        assert!(lines[1].contains(",nan,"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
