//! What an autopilot says about itself, as the bridge reads it: its software and
//! capabilities (AUTOPILOT_VERSION) and its home (HOME_POSITION), asked for with
//! MAV_CMD_REQUEST_MESSAGE. Pure conversions; the bridge does the asking.

use crate::frames::enu_from_ned;
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavProtocolCapability, AUTOPILOT_VERSION_DATA, COMMAND_LONG_DATA,
    HOME_POSITION_DATA,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// MAVLink message ids the bridge asks for.
pub const AUTOPILOT_VERSION_ID: u32 = 148;
pub const HOME_POSITION_ID: u32 = 242;

/// The autopilot's AUTOPILOT_VERSION, readable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutopilotIdentity {
    /// The autopilot family from its heartbeat (`px4`, `ardupilotmega`, …).
    pub autopilot: String,
    /// `MAJOR.MINOR.PATCH TYPE` (`dev`, `alpha`, `beta`, `rc`, `official`), as
    /// MAVLink packs it into `flight_sw_version`.
    pub flight_sw_version: String,
    /// The 8 `flight_custom_version` bytes: text where they are printable ASCII
    /// (Skein sends `skein`), else hexadecimal in the order sent (PX4 sends its
    /// git hash there).
    pub flight_custom_version: String,
    pub middleware_sw_version: String,
    pub os_sw_version: String,
    pub board_version: u32,
    pub vendor_id: u16,
    pub product_id: u16,
    pub uid: u64,
    /// The MAV_PROTOCOL_CAPABILITY flags set, without the prefix
    /// (`MISSION_INT`, `SET_POSITION_TARGET_LOCAL_NED`, …).
    pub capabilities: Vec<String>,
    /// Whether the autopilot says it takes SET_POSITION_TARGET_LOCAL_NED, the
    /// message the bridge flies it with.
    pub takes_local_ned_setpoints: bool,
}

/// The autopilot's HOME_POSITION.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HomeReport {
    /// In Skein's world frame (ENU): the message's local x, y, z (NED from the
    /// vehicle's local origin) placed at the link's origin \[m\].
    pub position_m: [f64; 3],
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Above mean sea level \[m\].
    pub altitude_m: f64,
}

/// `flight_sw_version` and its kin: major, minor, patch in the high three bytes,
/// the release type (FIRMWARE_VERSION_TYPE) in the low one.
pub fn version_string(packed: u32) -> String {
    let kind = match packed & 0xff {
        0 => "dev".to_string(),
        64 => "alpha".to_string(),
        128 => "beta".to_string(),
        192 => "rc".to_string(),
        255 => "official".to_string(),
        other => format!("type {other}"),
    };
    format!(
        "{}.{}.{} {kind}",
        packed >> 24,
        (packed >> 16) & 0xff,
        (packed >> 8) & 0xff
    )
}

fn custom_version(bytes: &[u8; 8]) -> String {
    let text: Vec<u8> = bytes.iter().copied().take_while(|&b| b != 0).collect();
    let tail_is_nul = bytes[text.len()..].iter().all(|&b| b == 0);
    if !text.is_empty() && tail_is_nul && text.iter().all(|b| b.is_ascii_graphic()) {
        String::from_utf8_lossy(&text).into_owned()
    } else {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }
}

fn autopilot_name(a: MavAutopilot) -> String {
    let debug = format!("{a:?}");
    debug
        .strip_prefix("MAV_AUTOPILOT_")
        .unwrap_or(&debug)
        .to_ascii_lowercase()
}

/// AUTOPILOT_VERSION, with the autopilot family its heartbeat gave.
pub fn autopilot_identity(
    autopilot: MavAutopilot,
    m: &AUTOPILOT_VERSION_DATA,
) -> AutopilotIdentity {
    let capabilities = m
        .capabilities
        .iter_names()
        .map(|(name, _)| {
            name.strip_prefix("MAV_PROTOCOL_CAPABILITY_")
                .unwrap_or(name)
                .to_string()
        })
        .collect();
    AutopilotIdentity {
        autopilot: autopilot_name(autopilot),
        flight_sw_version: version_string(m.flight_sw_version),
        flight_custom_version: custom_version(&m.flight_custom_version),
        middleware_sw_version: version_string(m.middleware_sw_version),
        os_sw_version: version_string(m.os_sw_version),
        board_version: m.board_version,
        vendor_id: m.vendor_id,
        product_id: m.product_id,
        uid: m.uid,
        capabilities,
        takes_local_ned_setpoints: m
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED),
    }
}

/// HOME_POSITION in Skein's world, the vehicle's local origin being at `origin_m`.
pub fn home_in_world(m: &HOME_POSITION_DATA, origin_m: &Vector3<f64>) -> HomeReport {
    let local_ned = Vector3::new(f64::from(m.x), f64::from(m.y), f64::from(m.z));
    let p = enu_from_ned(&local_ned) + origin_m;
    HomeReport {
        position_m: [p.x, p.y, p.z],
        latitude_deg: f64::from(m.latitude) * 1e-7,
        longitude_deg: f64::from(m.longitude) * 1e-7,
        altitude_m: f64::from(m.altitude) * 1e-3,
    }
}

/// A home this far (horizontally) from the UAV's start in the scenario means
/// the vehicle's local origin is not where the scenario starts it \[m\].
pub const HOME_FROM_START_WARN_M: f64 = 2.0;

/// What is wrong with an autopilot for the bridge, if anything: it does not
/// list the setpoint message the bridge flies it with.
pub fn capability_warning(id: &AutopilotIdentity) -> Option<String> {
    (!id.takes_local_ned_setpoints).then(|| {
        format!(
            "the autopilot ({} {}) does not list SET_POSITION_TARGET_LOCAL_NED among its capabilities; the bridge flies it with that message",
            id.autopilot, id.flight_sw_version
        )
    })
}

/// What is wrong with a home, if anything: it is more than
/// [`HOME_FROM_START_WARN_M`] from where the scenario starts the UAV.
pub fn home_warning(home: &HomeReport, start_m: &Vector3<f64>) -> Option<String> {
    let [x, y, _] = home.position_m;
    let off_m = (x - start_m.x).hypot(y - start_m.y);
    (off_m > HOME_FROM_START_WARN_M).then(|| {
        format!(
            "the autopilot's home is {off_m:.1} m from the UAV's start in the scenario ({:.1}, {:.1}): is its local origin where the scenario starts it (--local-origin)?",
            start_m.x, start_m.y
        )
    })
}

/// MAV_CMD_REQUEST_MESSAGE for message `id` from `target_system`'s autopilot.
pub fn request_message(target_system: u8, id: u32) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: id as f32,
        target_system,
        target_component: 1,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_unpack_as_mavlink_packs_them() {
        // PX4 v1.15.2 release: 0x010F02FF.
        assert_eq!(version_string(0x010F_02FF), "1.15.2 official");
        assert_eq!(version_string(0x010E_0040), "1.14.0 alpha");
        assert_eq!(version_string(0x0401_0000), "4.1.0 dev");
        assert_eq!(version_string(0x0000_0007), "0.0.0 type 7");
    }

    #[test]
    fn custom_versions_are_text_or_hex() {
        assert_eq!(custom_version(b"skein\0\0\0"), "skein");
        assert_eq!(
            custom_version(&[0x9f, 0x3c, 0x12, 0x00, 0xab, 0x01, 0x02, 0x03]),
            "9f3c1200ab010203"
        );
        assert_eq!(custom_version(&[0; 8]), "0000000000000000");
        // Text followed by more bytes after a NUL is not text.
        assert_eq!(custom_version(b"ab\0cd\0\0\0"), "6162006364000000");
    }

    #[test]
    fn capabilities_by_name() {
        let m = AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
            flight_sw_version: 0x010F_02FF,
            ..Default::default()
        };
        let id = autopilot_identity(MavAutopilot::MAV_AUTOPILOT_PX4, &m);
        assert_eq!(id.autopilot, "px4");
        assert_eq!(id.capabilities, ["MISSION_INT", "MAVLINK2"]);
        assert!(!id.takes_local_ned_setpoints);
        let w = capability_warning(&id).unwrap();
        assert!(w.contains("px4 1.15.2 official"), "{w}");
        let with = AUTOPILOT_VERSION_DATA {
            capabilities:
                MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
            ..m
        };
        let id = autopilot_identity(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, &with);
        assert_eq!(id.autopilot, "ardupilotmega");
        assert!(id.takes_local_ned_setpoints);
        assert_eq!(capability_warning(&id), None);
    }

    #[test]
    fn a_home_away_from_the_start_is_warned_about() {
        let home = |x: f64, y: f64| HomeReport {
            position_m: [x, y, 0.0],
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            altitude_m: 0.0,
        };
        let start = Vector3::new(-2.0, 1.0, 0.0);
        assert_eq!(home_warning(&home(-2.0, 1.0), &start), None);
        assert_eq!(home_warning(&home(-0.5, 2.0), &start), None);
        // A vehicle whose local origin is the world's, taken as at its start.
        let w = home_warning(&home(0.0, 0.0), &start).unwrap();
        assert!(w.contains("2.2 m from the UAV's start"), "{w}");
    }

    #[test]
    fn home_lands_in_the_world_frame() {
        let m = HOME_POSITION_DATA {
            latitude: 473_977_420,
            longitude: 85_455_940,
            altitude: 488_000,
            // 2 m north, 3 m east, 1 m up of the local origin.
            x: 2.0,
            y: 3.0,
            z: -1.0,
            ..Default::default()
        };
        let h = home_in_world(&m, &Vector3::new(10.0, 20.0, 0.5));
        assert_eq!(h.position_m, [13.0, 22.0, 1.5]);
        assert!((h.latitude_deg - 47.397742).abs() < 1e-9);
        assert!((h.longitude_deg - 8.545594).abs() < 1e-9);
        assert_eq!(h.altitude_m, 488.0);
    }
}
