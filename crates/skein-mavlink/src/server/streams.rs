//! What a simulated vehicle streams on a link, and at what rate: PX4's
//! `mavlink_main.cpp` stream sets, "onboard" for the offboard API link (14540 + i)
//! and "normal" for the ground-station link (14550), each rate changeable with
//! SET_MESSAGE_INTERVAL; and every message it can send, built from the
//! simulation's telemetry.

use crate::frames::{euler_ned, frd_from_flu, ned_frd_from_enu_flu, ned_from_enu, GeoOrigin};
use crate::messages;
use mavlink::dialects::common::*;
use nalgebra::Vector3;
use skein_sim::{MissionProgress, VehicleMode, VehicleTelemetry};

/// Which of PX4's stream sets a link carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamSet {
    /// PX4's "onboard" mode: the offboard API link (MAVSDK, MAVROS, the bridge).
    Onboard,
    /// PX4's "normal" mode: the ground-station link.
    Normal,
}

/// Message id, name, normal-mode rate, onboard-mode rate (Hz; 0: not streamed).
/// PX4's rates, except GPS_RAW_INT on onboard (PX4 sends each GPS fix, here at
/// 10 Hz), and GPS_GLOBAL_ORIGIN and MISSION_CURRENT (PX4 sends them on change
/// and from its mission manager; here at fixed low rates as well).
pub const STREAMS: [(u32, &str, f64, f64); 16] = [
    (0, "HEARTBEAT", 1.0, 1.0),
    (1, "SYS_STATUS", 1.0, 5.0),
    (24, "GPS_RAW_INT", 1.0, 10.0),
    (30, "ATTITUDE", 15.0, 100.0),
    (31, "ATTITUDE_QUATERNION", 0.0, 50.0),
    (32, "LOCAL_POSITION_NED", 1.0, 30.0),
    (33, "GLOBAL_POSITION_INT", 5.0, 50.0),
    (42, "MISSION_CURRENT", 1.0, 1.0),
    (49, "GPS_GLOBAL_ORIGIN", 0.1, 0.1),
    (74, "VFR_HUD", 4.0, 10.0),
    (141, "ALTITUDE", 1.0, 10.0),
    (147, "BATTERY_STATUS", 0.5, 0.5),
    (230, "ESTIMATOR_STATUS", 0.5, 1.0),
    (242, "HOME_POSITION", 0.5, 0.5),
    (245, "EXTENDED_SYS_STATE", 1.0, 5.0),
    // Not streamed; sent on request (REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES).
    (148, "AUTOPILOT_VERSION", 0.0, 0.0),
];

#[derive(Debug, Clone)]
struct Entry {
    id: u32,
    default_ticks: Option<u64>,
    ticks: Option<u64>,
    next: u64,
}

/// The streams of one link, scheduled on plant ticks.
#[derive(Debug, Clone)]
pub struct Streams {
    entries: Vec<Entry>,
    plant_hz: f64,
}

fn ticks_of(plant_hz: f64, rate_hz: f64) -> Option<u64> {
    (rate_hz > 0.0).then(|| (plant_hz / rate_hz).round().max(1.0) as u64)
}

impl Streams {
    /// `set`'s rates; `pose_rate_hz` (if given) replaces the rate of
    /// LOCAL_POSITION_NED, ATTITUDE and ATTITUDE_QUATERNION.
    pub fn new(set: StreamSet, plant_hz: f64, pose_rate_hz: Option<f64>) -> Self {
        let entries = STREAMS
            .iter()
            .map(|&(id, _, normal, onboard)| {
                let mut rate = match set {
                    StreamSet::Normal => normal,
                    StreamSet::Onboard => onboard,
                };
                if let (Some(r), 30..=32) = (pose_rate_hz, id) {
                    rate = r;
                }
                let ticks = ticks_of(plant_hz, rate);
                Entry {
                    id,
                    default_ticks: ticks,
                    ticks,
                    next: 0,
                }
            })
            .collect();
        Self { entries, plant_hz }
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` −1 stops the message, 0 restores its
    /// default, more sets it. `false` for a message this vehicle cannot send.
    pub fn set_interval(&mut self, id: u32, interval_us: f64) -> bool {
        let plant_hz = self.plant_hz;
        let Some(e) = self.entries.iter_mut().find(|e| e.id == id) else {
            return false;
        };
        e.ticks = if interval_us < -0.5 {
            None
        } else if interval_us < 0.5 {
            e.default_ticks
        } else {
            ticks_of(plant_hz, 1e6 / interval_us)
        };
        true
    }

    /// MESSAGE_INTERVAL's value: µs, −1 when not streamed, None when unknown.
    pub fn interval_us(&self, id: u32) -> Option<i32> {
        let e = self.entries.iter().find(|e| e.id == id)?;
        Some(
            e.ticks
                .map_or(-1, |t| (t as f64 * 1e6 / self.plant_hz).round() as i32),
        )
    }

    /// The messages due at plant tick `tick`.
    pub fn due(&mut self, tick: u64) -> Vec<u32> {
        let mut out = Vec::new();
        for e in &mut self.entries {
            if let Some(t) = e.ticks {
                if tick >= e.next {
                    out.push(e.id);
                    e.next = tick + t;
                }
            }
        }
        out
    }
}

/// What the messages are built from.
pub struct Snapshot<'a> {
    pub t: &'a VehicleTelemetry,
    pub geo: &'a GeoOrigin,
    /// The local NED frame's origin and home, in Skein's world.
    pub origin_m: Vector3<f64>,
    pub home_m: Vector3<f64>,
    pub armed: bool,
    pub landed: MavLandedState,
    pub battery_cells: u32,
    pub mission: MissionProgress,
    pub system_id: u8,
}

fn time_usec(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e6) as u64
}

/// Skein's version as MAVLink's `flight_sw_version`: major, minor, patch, and
/// the release type in the low byte (FIRMWARE_VERSION_TYPE_OFFICIAL).
pub fn flight_sw_version() -> u32 {
    let v = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xff;
    let mut parts = env!("CARGO_PKG_VERSION").split(['.', '-']);
    let (major, minor, patch) = (
        v(parts.next().unwrap_or("0")),
        v(parts.next().unwrap_or("0")),
        v(parts.next().unwrap_or("0")),
    );
    (major << 24) | (minor << 16) | (patch << 8) | 255
}

/// Message `id` now, if this vehicle sends such a message.
pub fn build(id: u32, s: &Snapshot<'_>) -> Option<MavMessage> {
    let t = s.t;
    let (lat, lon, alt_amsl) = s.geo.geodetic(&t.position_m);
    let ms = (t.t_s.max(0.0) * 1000.0) as u32;
    Some(match id {
        0 => MavMessage::HEARTBEAT(messages::vehicle_heartbeat(t.mode, s.armed)),
        1 => MavMessage::SYS_STATUS(messages::sys_status(t, s.battery_cells)),
        24 => {
            let speed = t.velocity_mps.xy().norm();
            let v = ned_from_enu(&t.velocity_mps);
            let cog = v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
            MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: time_usec(t.t_s),
                lat: (lat * 1e7).round() as i32,
                lon: (lon * 1e7).round() as i32,
                alt: (alt_amsl * 1000.0).round() as i32,
                eph: 100,
                epv: 100,
                vel: (speed * 100.0).round().min(65534.0) as u16,
                cog: if speed > 0.1 {
                    ((cog * 100.0).round() as u16) % 36000
                } else {
                    u16::MAX
                },
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                satellites_visible: 16,
                alt_ellipsoid: (alt_amsl * 1000.0).round() as i32,
                ..Default::default()
            })
        }
        30 => MavMessage::ATTITUDE(messages::attitude(t)),
        31 => {
            let q = ned_frd_from_enu_flu(&t.world_from_body);
            let w = frd_from_flu(&t.body_rates_radps);
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: ms,
                q1: q.w as f32,
                q2: q.i as f32,
                q3: q.j as f32,
                q4: q.k as f32,
                rollspeed: w.x as f32,
                pitchspeed: w.y as f32,
                yawspeed: w.z as f32,
                ..Default::default()
            })
        }
        32 => MavMessage::LOCAL_POSITION_NED(messages::local_position_ned(t, &s.origin_m)),
        33 => MavMessage::GLOBAL_POSITION_INT(messages::global_position_int(t, s.geo)),
        42 => MavMessage::MISSION_CURRENT(mission_current(s)),
        49 => {
            let (lat, lon, alt) = s.geo.geodetic(&s.origin_m);
            MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
                latitude: (lat * 1e7).round() as i32,
                longitude: (lon * 1e7).round() as i32,
                altitude: (alt * 1000.0).round() as i32,
                time_usec: time_usec(t.t_s),
            })
        }
        74 => {
            let (_, _, yaw) = euler_ned(&ned_frd_from_enu_flu(&t.world_from_body));
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: t.velocity_mps.xy().norm() as f32,
                groundspeed: t.velocity_mps.xy().norm() as f32,
                alt: alt_amsl as f32,
                climb: t.velocity_mps.z as f32,
                heading: (yaw.to_degrees().rem_euclid(360.0).round() as i16) % 360,
                // The simulation reports no throttle.
                throttle: 0,
            })
        }
        141 => MavMessage::ALTITUDE(ALTITUDE_DATA {
            time_usec: time_usec(t.t_s),
            altitude_monotonic: alt_amsl as f32,
            altitude_amsl: alt_amsl as f32,
            altitude_local: (t.position_m.z - s.origin_m.z) as f32,
            altitude_relative: (t.position_m.z - s.home_m.z) as f32,
            altitude_terrain: (alt_amsl - t.position_m.z) as f32,
            // Flat ground at z = 0.
            bottom_clearance: t.position_m.z.max(0.0) as f32,
        }),
        147 => MavMessage::BATTERY_STATUS(battery_status(t, s.battery_cells)),
        148 => MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
            uid: u64::from(s.system_id),
            flight_sw_version: flight_sw_version(),
            middleware_sw_version: flight_sw_version(),
            flight_custom_version: *b"skein\0\0\0",
            ..Default::default()
        }),
        230 => MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
            time_usec: time_usec(t.t_s),
            flags: EstimatorStatusFlags::ESTIMATOR_ATTITUDE
                | EstimatorStatusFlags::ESTIMATOR_VELOCITY_HORIZ
                | EstimatorStatusFlags::ESTIMATOR_VELOCITY_VERT
                | EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_REL
                | EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_ABS
                | EstimatorStatusFlags::ESTIMATOR_POS_VERT_ABS
                | EstimatorStatusFlags::ESTIMATOR_PRED_POS_HORIZ_REL
                | EstimatorStatusFlags::ESTIMATOR_PRED_POS_HORIZ_ABS,
            ..Default::default()
        }),
        242 => MavMessage::HOME_POSITION(home_position(s)),
        245 => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_MC,
            landed_state: s.landed,
        }),
        _ => return None,
    })
}

fn mission_current(s: &Snapshot<'_>) -> MISSION_CURRENT_DATA {
    let m = s.mission;
    let state = if m.count == 0 {
        MissionState::MISSION_STATE_NO_MISSION
    } else if m.current >= m.count {
        MissionState::MISSION_STATE_COMPLETE
    } else if s.t.mode == VehicleMode::Mission {
        MissionState::MISSION_STATE_ACTIVE
    } else if m.current == 0 {
        MissionState::MISSION_STATE_NOT_STARTED
    } else {
        MissionState::MISSION_STATE_PAUSED
    };
    MISSION_CURRENT_DATA {
        seq: m.current.min(m.count.saturating_sub(1)) as u16,
        total: m.count as u16,
        mission_state: state,
        mission_mode: u8::from(s.t.mode == VehicleMode::Mission),
        ..Default::default()
    }
}

fn home_position(s: &Snapshot<'_>) -> HOME_POSITION_DATA {
    let (lat, lon, alt) = s.geo.geodetic(&s.home_m);
    let local = ned_from_enu(&(s.home_m - s.origin_m));
    HOME_POSITION_DATA {
        latitude: (lat * 1e7).round() as i32,
        longitude: (lon * 1e7).round() as i32,
        altitude: (alt * 1000.0).round() as i32,
        x: local.x as f32,
        y: local.y as f32,
        z: local.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        time_usec: time_usec(s.t.t_s),
        ..Default::default()
    }
}

/// BATTERY_STATUS from the energy model: the pack voltage of
/// [`messages::sys_status`], the charge left and the energy drawn (hJ).
fn battery_status(t: &VehicleTelemetry, cells: u32) -> BATTERY_STATUS_DATA {
    let sys = messages::sys_status(t, cells);
    let mut voltages = [u16::MAX; 10];
    voltages[0] = sys.voltage_battery;
    BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: (t.energy_j / 100.0).round() as i32,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: sys.battery_remaining,
        charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_follow_the_set_and_set_message_interval() {
        let mut s = Streams::new(StreamSet::Onboard, 1000.0, None);
        assert_eq!(s.interval_us(30), Some(10_000));
        assert_eq!(s.interval_us(148), Some(-1));
        let mut n = Streams::new(StreamSet::Normal, 1000.0, None);
        assert_eq!(n.interval_us(32), Some(1_000_000));
        assert!(n.set_interval(32, 20_000.0));
        assert_eq!(n.interval_us(32), Some(20_000));
        assert!(n.set_interval(32, -1.0));
        assert_eq!(n.interval_us(32), Some(-1));
        assert!(n.set_interval(32, 0.0));
        assert_eq!(n.interval_us(32), Some(1_000_000));
        assert!(!n.set_interval(9999, 0.0));
        // 100 Hz on 1 kHz ticks: every tenth, first at once.
        let count = (0..1000).filter(|&k| s.due(k).contains(&30)).count();
        assert_eq!(count, 100);
        let pose = Streams::new(StreamSet::Onboard, 1000.0, Some(50.0));
        assert_eq!(pose.interval_us(32), Some(20_000));
    }

    #[test]
    fn the_version_is_skeins() {
        let v = flight_sw_version();
        let mut parts = env!("CARGO_PKG_VERSION").split('.');
        assert_eq!(v >> 24, parts.next().unwrap().parse::<u32>().unwrap());
        assert_eq!(
            (v >> 16) & 0xff,
            parts.next().unwrap().parse::<u32>().unwrap()
        );
        assert_eq!(v & 0xff, 255);
        // As the bridge reads it back.
        assert_eq!(
            crate::identity::version_string(v),
            format!("{} official", env!("CARGO_PKG_VERSION"))
        );
    }
}
