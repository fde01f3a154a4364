//! MCAP logs of Skein runs, a valid ROS 2 bag (profile `ros2`, CDR messages,
//! `ros2msg` schemas): what Foxglove, PlotJuggler, Rerun and `ros2 bag` open.
//! An edge crate (the only one with mcap). [`McapLog`] is a [`Recorder`]: the
//! engine streams into it during a run (`skein run --mcap`), or a run directory
//! is replayed into it afterwards (`skein export`). Topics, frames and the epoch:
//! docs/logs.md.
//!
//! Frames follow ROS REP 103, as Skein does everywhere: the world frame `world`
//! is ENU, each UAV's body frame `uav<ID>` is FLU. Timestamps are the simulation
//! time from [`EPOCH_UNIX_NS`].

pub mod cdr;
mod messages;
pub mod schema;

use messages as m;
use nalgebra::{UnitQuaternion, Vector3};
use schema::MsgType;
use skein_avoid::Obstacle;
use skein_sim::{EventRow, Recorder, Scenario, TrajectoryRow};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// The instant simulated time 0 is logged at: 2024-01-01T00:00:00Z (a fixed
/// epoch, so the same run gives the same file).
pub const EPOCH_UNIX_NS: u64 = 1_704_067_200 * 1_000_000_000;

/// The world frame's name (ENU).
pub const WORLD_FRAME: &str = "world";

/// Errors writing a log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// What the log says about the run besides its rows: the scenario, the obstacles
/// and the attack.
#[derive(Debug, Clone)]
pub struct LogContext {
    pub scenario_name: String,
    /// The scenario file's text (the metadata record and the attachment).
    pub scenario_text: String,
    pub seed: u64,
    /// The Skein version that ran it.
    pub skein_version: String,
    /// The UAVs in scenario order (the order of `/formation/error`).
    pub uav_ids: Vec<u32>,
    pub obstacles: Vec<Obstacle>,
    /// The avoider's influence range around each obstacle (m).
    pub influence_range_m: f64,
    /// Denial-of-service windows [start, end) in s, and the attack model's name.
    pub attack_windows: Vec<(f64, f64)>,
    pub attack_model: String,
}

impl LogContext {
    /// The context of `scenario` (whose file text is `text`).
    pub fn of(scenario: &Scenario, text: &str, skein_version: &str) -> Self {
        let obstacles = scenario
            .obstacle_map()
            .map(|m| m.obstacles().to_vec())
            .unwrap_or_default();
        let windows = skein_net::AttackSchedule::new(&scenario.attack.model, scenario.duration_s)
            .map(|s| s.windows().to_vec())
            .unwrap_or_default();
        Self {
            scenario_name: scenario.name.clone(),
            scenario_text: text.to_string(),
            seed: scenario.seed,
            skein_version: skein_version.to_string(),
            uav_ids: scenario.uavs.iter().map(|u| u.id).collect(),
            obstacles,
            influence_range_m: scenario.avoidance.config.influence_range_m,
            attack_windows: windows,
            attack_model: attack_model_name(&scenario.attack.model).into(),
        }
    }
}

fn attack_model_name(model: &skein_net::AttackModel) -> &'static str {
    match model {
        skein_net::AttackModel::None => "none",
        skein_net::AttackModel::Periodic { .. } => "periodic",
        skein_net::AttackModel::Random { .. } => "random",
        skein_net::AttackModel::Windows(_) => "windows",
    }
}

/// Nanoseconds since the Unix epoch of simulated time `t_s`.
pub fn stamp_ns(t_s: f64) -> u64 {
    EPOCH_UNIX_NS + (t_s.max(0.0) * 1e9).round() as u64
}

/// rosbag2's QoS profile of a latched topic (transient local: a late subscriber
/// of `ros2 bag play` still gets it), and of the others (volatile).
const LATCHED_QOS: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false";
const VOLATILE_QOS: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false";

/// The per-UAV topics' channels and body frame, looked up once per row.
#[derive(Debug, Clone)]
struct UavChannels {
    frame: String,
    pose: u16,
    odom: u16,
    reference: u16,
    cmd: u16,
    cmd_attitude: u16,
    rotors: u16,
}

/// A run's MCAP file being written.
pub struct McapLog<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schemas: HashMap<&'static str, u16>,
    sequences: HashMap<u16, u32>,
    uav_channels: HashMap<u32, UavChannels>,
    tf: u16,
    events: u16,
    error: u16,
    uav_ids: Vec<u32>,
    /// The formation errors of the instant being logged (one row per UAV).
    pending_error: Option<(f64, Vec<(u32, f64)>)>,
    messages: u64,
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts the file: the metadata record, the scenario attachment, the
    /// obstacles and the attack windows (latched, at t = 0).
    pub fn create(out: W, cx: &LogContext) -> Result<Self, LogError> {
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("skein {}", cx.skein_version))
            .compression(Some(mcap::Compression::Zstd))
            // One zstd thread: the same bytes on every machine, and no threads
            // competing with the run.
            .compression_threads(0)
            .compression_level(1);
        let mut writer = opts.create(out)?;
        let mut meta = BTreeMap::new();
        meta.insert("scenario".to_string(), cx.scenario_name.clone());
        meta.insert("scenario_toml".to_string(), cx.scenario_text.clone());
        meta.insert("seed".to_string(), cx.seed.to_string());
        meta.insert("skein_version".to_string(), cx.skein_version.clone());
        meta.insert("epoch_unix_ns".to_string(), EPOCH_UNIX_NS.to_string());
        meta.insert(
            "frames".to_string(),
            "world ENU, uav<ID> FLU (REP 103)".into(),
        );
        writer.write_metadata(&mcap::records::Metadata {
            name: "skein".into(),
            metadata: meta,
        })?;
        writer.attach(&mcap::Attachment {
            log_time: EPOCH_UNIX_NS,
            create_time: EPOCH_UNIX_NS,
            name: "scenario.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(cx.scenario_text.as_bytes()),
        })?;
        let mut log = Self {
            writer,
            schemas: HashMap::new(),
            sequences: HashMap::new(),
            uav_channels: HashMap::new(),
            tf: 0,
            events: 0,
            error: 0,
            uav_ids: cx.uav_ids.clone(),
            pending_error: None,
            messages: 0,
        };
        log.tf = log.channel("/tf", &schema::TF_MESSAGE, false)?;
        log.events = log.channel("/formation/events", &schema::TRANSMISSION, false)?;
        log.error = log.channel("/formation/error", &schema::FLOAT64_MULTI_ARRAY, false)?;
        for id in cx.uav_ids.clone() {
            log.uav(id)?;
        }
        let obstacles = log.channel("/obstacles", &schema::MARKER_ARRAY, true)?;
        let markers = m::obstacle_markers(EPOCH_UNIX_NS, &cx.obstacles, cx.influence_range_m);
        log.put(obstacles, EPOCH_UNIX_NS, &markers)?;
        let attacks = log.channel("/attacks", &schema::ATTACK_WINDOW, true)?;
        for &(start, end) in &cx.attack_windows {
            let msg = m::attack_window(stamp_ns(start), stamp_ns(end), &cx.attack_model);
            log.put(attacks, stamp_ns(start), &msg)?;
        }
        Ok(log)
    }

    fn channel(&mut self, topic: &str, ty: &MsgType, latched: bool) -> Result<u16, LogError> {
        let schema_id = match self.schemas.get(ty.name) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer
                    .add_schema(ty.name, "ros2msg", ty.schema_text().as_bytes())?;
                self.schemas.insert(ty.name, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        let qos = if latched { LATCHED_QOS } else { VOLATILE_QOS };
        meta.insert("offered_qos_profiles".to_string(), qos.to_string());
        Ok(self.writer.add_channel(schema_id, topic, "cdr", &meta)?)
    }

    fn uav(&mut self, id: u32) -> Result<UavChannels, LogError> {
        if let Some(c) = self.uav_channels.get(&id) {
            return Ok(c.clone());
        }
        let c = UavChannels {
            frame: format!("uav{id}"),
            pose: self.channel(&format!("/uav{id}/pose"), &schema::POSE_STAMPED, false)?,
            odom: self.channel(&format!("/uav{id}/odom"), &schema::ODOMETRY, false)?,
            reference: self.channel(
                &format!("/uav{id}/reference"),
                &schema::POSE_STAMPED,
                false,
            )?,
            cmd: self.channel(&format!("/uav{id}/cmd"), &schema::ACCEL_STAMPED, false)?,
            cmd_attitude: self.channel(
                &format!("/uav{id}/cmd_attitude"),
                &schema::VECTOR3_STAMPED,
                false,
            )?,
            rotors: self.channel(
                &format!("/uav{id}/rotors"),
                &schema::FLOAT64_MULTI_ARRAY,
                false,
            )?,
        };
        self.uav_channels.insert(id, c.clone());
        if !self.uav_ids.contains(&id) {
            self.uav_ids.push(id);
        }
        Ok(c)
    }

    fn put(&mut self, channel_id: u16, t_ns: u64, data: &[u8]) -> Result<(), LogError> {
        let seq = self.sequences.entry(channel_id).or_insert(0);
        *seq += 1;
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: *seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            data,
        )?;
        self.messages += 1;
        Ok(())
    }

    /// The formation error of the instant that ended: one array, UAVs in order.
    fn flush_error(&mut self) -> Result<(), LogError> {
        let Some((t, errors)) = self.pending_error.take() else {
            return Ok(());
        };
        let ids: Vec<u32> = self
            .uav_ids
            .iter()
            .copied()
            .filter(|id| errors.iter().any(|e| e.0 == *id))
            .collect();
        let values: Vec<f64> = ids
            .iter()
            .map(|id| errors.iter().find(|e| e.0 == *id).map_or(f64::NAN, |e| e.1))
            .collect();
        let label = ids
            .iter()
            .map(|i| format!("uav{i}"))
            .collect::<Vec<_>>()
            .join(",");
        let msg = m::float64_array(&label, &values);
        self.put(self.error, stamp_ns(t), &msg)
    }

    /// Ends the file: the last formation error, `/summary` (summary.json's text)
    /// and the MCAP summary section. Returns the messages written.
    pub fn finish(mut self, summary_json: &str, t_end_s: f64) -> Result<u64, LogError> {
        self.flush_error()?;
        let summary = self.channel("/summary", &schema::STRING, true)?;
        self.put(summary, stamp_ns(t_end_s), &m::string(summary_json))?;
        self.writer.finish()?;
        Ok(self.messages)
    }

    pub fn messages_written(&self) -> u64 {
        self.messages
    }
}

impl<W: Write + Seek> Recorder for McapLog<W> {
    type Error = LogError;

    fn record(&mut self, r: &TrajectoryRow) -> Result<(), LogError> {
        if self.pending_error.as_ref().is_some_and(|p| p.0 != r.t_s) {
            self.flush_error()?;
        }
        self.pending_error
            .get_or_insert_with(|| (r.t_s, Vec::new()))
            .1
            .push((r.uav, r.formation_error_m));
        let c = match self.uav_channels.get(&r.uav) {
            Some(c) => c.clone(),
            None => self.uav(r.uav)?,
        };
        let (t, frame) = (stamp_ns(r.t_s), c.frame.as_str());
        // NaN attitudes (none on any plant today) would poison the quaternion.
        let q = UnitQuaternion::from_euler_angles(
            finite_or_zero(r.roll_rad),
            finite_or_zero(r.pitch_rad),
            finite_or_zero(r.yaw_rad),
        );
        self.put(
            c.pose,
            t,
            &m::pose_stamped(t, WORLD_FRAME, &r.position_m, &q),
        )?;
        let rates = r.body_rates_radps.map(finite_or_zero);
        let body_velocity = q.inverse() * r.velocity_mps;
        let odom = m::odometry(t, frame, &r.position_m, &q, &body_velocity, &rates);
        self.put(c.odom, t, &odom)?;
        let yaw_ref = UnitQuaternion::from_euler_angles(0.0, 0.0, finite_or_zero(r.yaw_cmd_rad));
        let reference = m::pose_stamped(t, WORLD_FRAME, &r.ref_position_m, &yaw_ref);
        self.put(c.reference, t, &reference)?;
        self.put(
            c.cmd,
            t,
            &m::accel_stamped(t, WORLD_FRAME, &r.accel_cmd_mps2),
        )?;
        let att = Vector3::new(r.roll_cmd_rad, r.pitch_cmd_rad, r.yaw_cmd_rad);
        self.put(c.cmd_attitude, t, &m::vector3_stamped(t, WORLD_FRAME, &att))?;
        let rotors = m::float64_array("rotor1,rotor2,rotor3,rotor4", &r.rotor_speeds_radps);
        self.put(c.rotors, t, &rotors)?;
        let tf = m::tf_message(t, WORLD_FRAME, frame, &r.position_m, &q);
        self.put(self.tf, t, &tf)
    }

    fn event(&mut self, e: &EventRow) -> Result<(), LogError> {
        let t = stamp_ns(e.t_s);
        let msg = m::transmission(t, e.sender, e.kind.name(), &e.receivers, &e.lost);
        self.put(self.events, t, &msg)
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn context() -> LogContext {
        LogContext {
            scenario_name: "t".into(),
            scenario_text: "schema = 1\n".into(),
            seed: 4,
            skein_version: "0.0.0".into(),
            uav_ids: vec![1, 2],
            obstacles: vec![Obstacle::Sphere {
                center_m: Vector3::new(1.0, 2.0, 3.0),
                radius_m: 0.5,
            }],
            influence_range_m: 0.5,
            attack_windows: vec![(1.0, 2.0)],
            attack_model: "windows".into(),
        }
    }

    fn row(t_s: f64, uav: u32) -> TrajectoryRow {
        TrajectoryRow {
            t_s,
            uav,
            position_m: Vector3::new(f64::from(uav), 0.5, 10.0),
            velocity_mps: Vector3::zeros(),
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.3,
            body_rates_radps: Vector3::zeros(),
            rotor_speeds_radps: [1.0; 4],
            accel_cmd_mps2: Vector3::zeros(),
            roll_cmd_rad: 0.0,
            pitch_cmd_rad: 0.0,
            yaw_cmd_rad: 0.3,
            thrust_cmd_n: 15.0,
            ref_position_m: Vector3::zeros(),
            ref_velocity_mps: Vector3::zeros(),
            measured_position_m: Vector3::zeros(),
            formation_error_m: 0.1 * f64::from(uav),
            wind_mps: Vector3::zeros(),
            energy_j: 0.0,
        }
    }

    #[test]
    fn a_log_has_seven_messages_per_row_one_error_array_per_instant_and_its_extras() {
        let mut log = McapLog::create(std::io::Cursor::new(Vec::new()), &context()).unwrap();
        // Obstacles and one attack window, latched at the start.
        assert_eq!(log.messages_written(), 2);
        for t in [0.0, 0.02] {
            log.record(&row(t, 1)).unwrap();
            log.record(&row(t, 2)).unwrap();
        }
        log.event(&EventRow {
            t_s: 0.01,
            sender: 1,
            kind: skein_sim::MessageKind::Trigger,
            receivers: vec![2],
            lost: vec![],
        })
        .unwrap();
        // 4 rows × 7, 1 event, 2 error arrays (the second at finish), 1 summary.
        assert_eq!(log.finish("{}", 0.02).unwrap(), 2 + 28 + 1 + 2 + 1);
    }

    #[test]
    fn stamps_count_from_the_fixed_epoch() {
        assert_eq!(stamp_ns(0.0), EPOCH_UNIX_NS);
        assert_eq!(stamp_ns(1.5), EPOCH_UNIX_NS + 1_500_000_000);
        assert_eq!(stamp_ns(0.02) - EPOCH_UNIX_NS, 20_000_000);
    }
}
