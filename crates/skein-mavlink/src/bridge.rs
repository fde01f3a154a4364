//! The link through which a Skein controller flies a real vehicle: telemetry in
//! (LOCAL_POSITION_NED and ATTITUDE), acceleration setpoints out
//! (SET_POSITION_TARGET_LOCAL_NED), heartbeats, commands when asked, the
//! autopilot's identity and home (AUTOPILOT_VERSION, HOME_POSITION) when it
//! offers them, and the failsafe that stops commanding when something is wrong.

use crate::identity::{self, AutopilotIdentity, HomeReport};
use crate::link::{header, open, Connection, Incoming, Signing};
use crate::messages::{self, external_state, VehicleRequest};
use mavlink::dialects::common::{
    MavAutopilot, MavMessage, ATTITUDE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};
use mavlink::MavConnection;
use nalgebra::Vector3;
use skein_sim::{ExternalState, VehicleCommand, VehicleMode};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Instant;

/// The system id the bridge speaks as (a companion computer's usual id is the
/// vehicle's; MAVSDK uses 245, QGroundControl 255). Component 1.
pub const BRIDGE_SYSTEM_ID: u8 = 245;

/// How many times the bridge asks for AUTOPILOT_VERSION, and for HOME_POSITION
/// (again after the vehicle arms, which sets home), before taking no answer as
/// "not offered". Once per [`AutopilotLink::ask_identity`] call.
pub const IDENTITY_REQUESTS: u32 = 5;

/// A vehicle's autopilot, as the bridge sees it.
pub struct AutopilotLink {
    conn: Arc<Connection>,
    rx: mpsc::Receiver<Incoming>,
    origin_m: Vector3<f64>,
    local: Option<(Instant, LOCAL_POSITION_NED_DATA)>,
    attitude: Option<(Instant, ATTITUDE_DATA)>,
    heartbeat: Option<(Instant, HEARTBEAT_DATA)>,
    /// The autopilot's system id (from its heartbeat).
    pub vehicle_system: Option<u8>,
    pub received: u64,
    pub setpoints_sent: u64,
    /// AUTOPILOT_VERSION, once it came.
    pub identity: Option<AutopilotIdentity>,
    /// The latest HOME_POSITION (streamed or asked for).
    pub home: Option<HomeReport>,
    version_asked: u32,
    home_asked: u32,
    /// No HOME_POSITION since the start or since the vehicle armed.
    home_wanted: bool,
    armed_seen: bool,
}

impl AutopilotLink {
    /// Opens the connection; `origin_m` is where the vehicle's local NED origin is
    /// in Skein's world (the UAV's start position when the autopilot booted there).
    pub fn open(
        address: &str,
        signing: Option<Signing>,
        origin_m: Vector3<f64>,
    ) -> std::io::Result<Self> {
        let (conn, rx) = open(address, signing)?;
        let link = Self {
            conn,
            rx,
            origin_m,
            local: None,
            attitude: None,
            heartbeat: None,
            vehicle_system: None,
            received: 0,
            setpoints_sent: 0,
            identity: None,
            home: None,
            version_asked: 0,
            home_asked: 0,
            home_wanted: true,
            armed_seen: false,
        };
        // A `udpout` link has to speak first for a `udpin` autopilot to answer.
        link.send_heartbeat();
        Ok(link)
    }

    /// Takes in everything that arrived.
    pub fn poll(&mut self) {
        while let Ok(inc) = self.rx.try_recv() {
            self.received += 1;
            let system = u8::try_from(inc.header.system_id).ok();
            match inc.message {
                MavMessage::LOCAL_POSITION_NED(m) => self.local = Some((inc.at, m)),
                MavMessage::ATTITUDE(m) => self.attitude = Some((inc.at, m)),
                MavMessage::HEARTBEAT(m)
                    if m.mavtype != mavlink::dialects::common::MavType::MAV_TYPE_GCS =>
                {
                    self.vehicle_system = self.vehicle_system.or(system);
                    self.heartbeat = Some((inc.at, m));
                }
                MavMessage::AUTOPILOT_VERSION(m) if self.is_vehicle(system) => {
                    let family = self
                        .heartbeat
                        .as_ref()
                        .map_or(MavAutopilot::MAV_AUTOPILOT_GENERIC, |(_, hb)| hb.autopilot);
                    self.identity = Some(identity::autopilot_identity(family, &m));
                }
                MavMessage::HOME_POSITION(m) if self.is_vehicle(system) => {
                    self.home = Some(identity::home_in_world(&m, &self.origin_m));
                    self.home_wanted = false;
                }
                _ => {}
            }
        }
        // Home is set at arming: ask again once the vehicle is armed (keeping
        // the one before until the new one comes).
        if self.vehicle_armed() && !self.armed_seen {
            self.armed_seen = true;
            self.home_asked = 0;
            self.home_wanted = true;
        }
    }

    /// Whether a message from `system` is the vehicle's (the first heartbeat
    /// named it; before that nothing is).
    fn is_vehicle(&self, system: Option<u8>) -> bool {
        self.vehicle_system.is_some() && system == self.vehicle_system
    }

    /// Asks for what has not come yet: AUTOPILOT_VERSION and HOME_POSITION, each
    /// at most [`IDENTITY_REQUESTS`] times (counted per call: call it once a
    /// second). Nothing before the vehicle's first heartbeat.
    pub fn ask_identity(&mut self) {
        let Some(target) = self.vehicle_system else {
            return;
        };
        let ask = |id: u32| {
            let c = identity::request_message(target, id);
            let _ = self
                .conn
                .send(&header(BRIDGE_SYSTEM_ID), &MavMessage::COMMAND_LONG(c));
        };
        if self.identity.is_none() && self.version_asked < IDENTITY_REQUESTS {
            self.version_asked += 1;
            ask(identity::AUTOPILOT_VERSION_ID);
        }
        if self.home_wanted && self.home_asked < IDENTITY_REQUESTS {
            self.home_asked += 1;
            ask(identity::HOME_POSITION_ID);
        }
    }

    /// The vehicle's latest state in Skein's frames, dead-reckoned to `now` with its
    /// reported velocity, and the age of the position report \[s\].
    pub fn state(&self, now: Instant) -> Option<(ExternalState, f64)> {
        let (at, local) = self.local.as_ref()?;
        let (_, att) = self.attitude.as_ref()?;
        let age = now.saturating_duration_since(*at).as_secs_f64();
        let mut s = external_state(local, att, &self.origin_m);
        s.position_m += s.velocity_mps * age;
        Some((s, age))
    }

    /// The mode the autopilot last reported (PX4 custom modes), if it is one of
    /// Skein's.
    pub fn vehicle_mode(&self) -> Option<VehicleMode> {
        let (_, hb) = self.heartbeat.as_ref()?;
        messages::mode_of_px4((hb.custom_mode >> 16) & 0xff, hb.custom_mode >> 24)
    }

    /// Whether the autopilot's last heartbeat said it is armed.
    pub fn vehicle_armed(&self) -> bool {
        self.heartbeat.as_ref().is_some_and(|(_, hb)| {
            hb.base_mode
                .contains(mavlink::dialects::common::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        })
    }

    pub fn send_heartbeat(&self) {
        let _ = self.conn.send(
            &header(BRIDGE_SYSTEM_ID),
            &MavMessage::HEARTBEAT(messages::companion_heartbeat()),
        );
    }

    /// The controller's command as an acceleration setpoint.
    pub fn send_setpoint(&mut self, cmd: &VehicleCommand) {
        let target = self.vehicle_system.unwrap_or(0);
        let m = messages::accel_setpoint(cmd.t_s, &cmd.accel_mps2, cmd.yaw_rad, target, 1);
        if self
            .conn
            .send(
                &header(BRIDGE_SYSTEM_ID),
                &MavMessage::SET_POSITION_TARGET_LOCAL_NED(m),
            )
            .is_ok()
        {
            self.setpoints_sent += 1;
        }
    }

    /// Arm, or a mode change (offboard, hold, land).
    pub fn request(&self, request: VehicleRequest) {
        let target = self.vehicle_system.unwrap_or(0);
        if let Some(c) = messages::command(target, request) {
            let _ = self
                .conn
                .send(&header(BRIDGE_SYSTEM_ID), &MavMessage::COMMAND_LONG(c));
        }
    }
}

/// What the bridge asks of the autopilot when it stops commanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailsafeAction {
    Hold,
    Land,
}

impl FailsafeAction {
    pub fn mode(self) -> VehicleMode {
        match self {
            FailsafeAction::Hold => VehicleMode::Hold,
            FailsafeAction::Land => VehicleMode::Land,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeConfig {
    pub action: FailsafeAction,
    /// Telemetry older than this means the autopilot is lost \[s\].
    pub telemetry_timeout_s: f64,
    /// Faster than this is divergence [m/s].
    pub max_speed_mps: f64,
    /// Farther than this from its slot is divergence \[m\].
    pub max_slot_distance_m: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            action: FailsafeAction::Hold,
            telemetry_timeout_s: 0.5,
            max_speed_mps: 15.0,
            max_slot_distance_m: 50.0,
        }
    }
}

/// Why the bridge stopped commanding.
#[derive(Debug, Clone, PartialEq)]
pub enum FailsafeCause {
    TelemetryLost {
        age_s: f64,
    },
    /// The formation controller's neighbours are overdue beyond its estimator's
    /// horizon: it no longer knows where the formation is.
    NeighboursStale,
    Divergent {
        reason: String,
    },
}

impl std::fmt::Display for FailsafeCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailsafeCause::TelemetryLost { age_s } => {
                write!(f, "autopilot telemetry lost ({age_s:.2} s old)")
            }
            FailsafeCause::NeighboursStale => {
                write!(f, "neighbour data stale beyond the estimator's horizon")
            }
            FailsafeCause::Divergent { reason } => write!(f, "divergent: {reason}"),
        }
    }
}

/// Latches the first reason to stop commanding. Pure: the caller gives it what it
/// sees each control step.
#[derive(Debug, Clone)]
pub struct Failsafe {
    pub config: FailsafeConfig,
    tripped: Option<(f64, FailsafeCause)>,
}

impl Failsafe {
    pub fn new(config: FailsafeConfig) -> Self {
        Self {
            config,
            tripped: None,
        }
    }

    pub fn tripped(&self) -> Option<&(f64, FailsafeCause)> {
        self.tripped.as_ref()
    }

    /// Checks the state at `t_s`; returns the cause when this call trips it.
    /// `telemetry_age_s` is `None` before the first report (not a failure: the
    /// bridge does not command before it).
    pub fn check(
        &mut self,
        t_s: f64,
        telemetry_age_s: Option<f64>,
        neighbours_stale: bool,
        state: Option<&ExternalState>,
        command: &VehicleCommand,
        slot_m: &Vector3<f64>,
    ) -> Option<FailsafeCause> {
        if self.tripped.is_some() {
            return None;
        }
        let c = &self.config;
        let cause = if let Some(age) = telemetry_age_s.filter(|&a| a > c.telemetry_timeout_s) {
            Some(FailsafeCause::TelemetryLost { age_s: age })
        } else if neighbours_stale {
            Some(FailsafeCause::NeighboursStale)
        } else if !(command.accel_mps2.iter().all(|x| x.is_finite()) && command.yaw_rad.is_finite())
        {
            Some(FailsafeCause::Divergent {
                reason: "non-finite command".into(),
            })
        } else if let Some(s) = state {
            let speed = s.velocity_mps.norm();
            let off = (s.position_m - slot_m).norm();
            if !(speed.is_finite() && off.is_finite()) {
                Some(FailsafeCause::Divergent {
                    reason: "non-finite state".into(),
                })
            } else if speed > c.max_speed_mps {
                Some(FailsafeCause::Divergent {
                    reason: format!("speed {speed:.1} m/s above {:.1} m/s", c.max_speed_mps),
                })
            } else if off > c.max_slot_distance_m {
                Some(FailsafeCause::Divergent {
                    reason: format!(
                        "{off:.1} m from its slot, above {:.1} m",
                        c.max_slot_distance_m
                    ),
                })
            } else {
                None
            }
        } else {
            None
        };
        if let Some(cause) = &cause {
            self.tripped = Some((t_s, cause.clone()));
        }
        cause
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn cmd(a: f64) -> VehicleCommand {
        VehicleCommand {
            t_s: 1.0,
            accel_mps2: Vector3::new(a, 0.0, 0.0),
            yaw_rad: 0.0,
            velocity_estimate_mps: Vector3::zeros(),
        }
    }

    fn state(p: Vector3<f64>, v: Vector3<f64>) -> ExternalState {
        ExternalState {
            position_m: p,
            velocity_mps: v,
            world_from_body: UnitQuaternion::identity(),
        }
    }

    #[test]
    fn each_cause_trips_once_and_latches() {
        let slot = Vector3::new(0.0, 0.0, 10.0);
        let ok = state(slot, Vector3::zeros());
        let mut f = Failsafe::new(FailsafeConfig::default());
        assert_eq!(f.check(0.0, None, false, None, &cmd(0.0), &slot), None);
        assert_eq!(
            f.check(0.1, Some(0.01), false, Some(&ok), &cmd(0.5), &slot),
            None
        );
        let c = f
            .check(0.2, Some(0.7), false, Some(&ok), &cmd(0.5), &slot)
            .unwrap();
        assert!(matches!(c, FailsafeCause::TelemetryLost { age_s } if age_s == 0.7));
        assert!(c.to_string().contains("telemetry lost"));
        // Latched: nothing new, the first cause kept.
        assert_eq!(
            f.check(0.3, Some(0.9), true, Some(&ok), &cmd(f64::NAN), &slot),
            None
        );
        assert_eq!(f.tripped().unwrap().0, 0.2);

        let cases: Vec<(bool, ExternalState, f64, &str)> = vec![
            (true, ok, 0.0, "neighbour data stale"),
            (false, ok, f64::NAN, "non-finite command"),
            (
                false,
                state(slot, Vector3::new(20.0, 0.0, 0.0)),
                0.0,
                "speed 20.0",
            ),
            (
                false,
                state(slot + Vector3::new(60.0, 0.0, 0.0), Vector3::zeros()),
                0.0,
                "60.0 m from its slot",
            ),
            (
                false,
                state(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()),
                0.0,
                "non-finite state",
            ),
        ];
        for (stale, s, a, text) in cases {
            let mut f = Failsafe::new(FailsafeConfig::default());
            let c = f
                .check(1.0, Some(0.01), stale, Some(&s), &cmd(a), &slot)
                .unwrap();
            assert!(c.to_string().contains(text), "{c} / {text}");
        }
    }
}
