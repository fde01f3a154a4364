//! The bridge asks a vehicle on a real UDP link for AUTOPILOT_VERSION and
//! HOME_POSITION: not before its first heartbeat, at most IDENTITY_REQUESTS
//! times, addressed to it, again for home once it arms; it takes the answers
//! of that vehicle only.

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavProtocolCapability, MavType,
    AUTOPILOT_VERSION_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA,
};
use mavlink::MavConnection;
use nalgebra::Vector3;
use skein_mavlink::bridge::{AutopilotLink, IDENTITY_REQUESTS};
use skein_mavlink::link::{header, open, Connection, Incoming};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

const VEHICLE: u8 = 3;

mod common;

use common::free_port;

fn heartbeat(armed: bool) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        ..Default::default()
    })
}

fn version(flight_sw_version: u32) -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        flight_sw_version,
        flight_custom_version: [0x9f, 0x3c, 0x12, 0x00, 0xab, 0x01, 0x02, 0x03],
        uid: 77,
        ..Default::default()
    })
}

fn home(north_m: f32, east_m: f32) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: 473_977_420,
        longitude: 85_455_940,
        altitude: 488_000,
        x: north_m,
        y: east_m,
        ..Default::default()
    })
}

/// The REQUEST_MESSAGE ids that reach the vehicle within `wait`, with their
/// target system.
fn requests(rx: &Receiver<Incoming>, wait: Duration) -> Vec<(u32, u8)> {
    let until = Instant::now() + wait;
    let mut got = Vec::new();
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(Incoming {
                message: MavMessage::COMMAND_LONG(c),
                ..
            }) if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                got.push((c.param1 as u32, c.target_system));
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    got
}

/// Polls the bridge until `done` or 2 s.
fn poll_until(bridge: &mut AutopilotLink, done: impl Fn(&AutopilotLink) -> bool) {
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        bridge.poll();
        if done(bridge) {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("the bridge did not get there in 2 s");
}

fn send(vehicle: &Connection, system: u8, m: &MavMessage) {
    vehicle.send(&header(system), m).unwrap();
}

#[test]
fn the_bridge_asks_the_vehicle_for_its_identity_and_home_and_takes_only_its_answers() {
    let port = free_port();
    let (vehicle, vehicle_rx) = open(&format!("udpin:127.0.0.1:{port}"), None).unwrap();
    let origin = Vector3::new(-2.0, 1.0, 0.0);
    let mut bridge = AutopilotLink::open(&format!("udpout:127.0.0.1:{port}"), None, origin)
        .expect("bridge link");
    // The bridge's first heartbeat tells the udpin vehicle where it is.
    vehicle_rx.recv_timeout(Duration::from_secs(2)).unwrap();

    // Nobody to ask before a vehicle has spoken.
    bridge.ask_identity();
    assert_eq!(requests(&vehicle_rx, Duration::from_millis(200)), []);

    send(&vehicle, VEHICLE, &heartbeat(false));
    poll_until(&mut bridge, |b| b.vehicle_system == Some(VEHICLE));
    bridge.ask_identity();
    assert_eq!(
        requests(&vehicle_rx, Duration::from_millis(300)),
        [(148, VEHICLE), (242, VEHICLE)]
    );

    // Another system's answers are not the vehicle's.
    send(&vehicle, 9, &version(0x0102_03FF));
    send(&vehicle, 9, &home(50.0, 50.0));
    send(&vehicle, VEHICLE, &heartbeat(false));
    std::thread::sleep(Duration::from_millis(200));
    bridge.poll();
    assert!(bridge.identity.is_none() && bridge.home.is_none());

    send(&vehicle, VEHICLE, &version(0x010F_02FF));
    send(&vehicle, VEHICLE, &home(0.5, -0.25));
    poll_until(&mut bridge, |b| b.identity.is_some() && b.home.is_some());
    let id = bridge.identity.clone().unwrap();
    assert_eq!(id.autopilot, "px4");
    assert_eq!(id.flight_sw_version, "1.15.2 official");
    assert_eq!(id.flight_custom_version, "9f3c1200ab010203");
    assert_eq!(id.uid, 77);
    assert!(id.takes_local_ned_setpoints);
    assert_eq!(
        id.capabilities,
        ["MISSION_INT", "SET_POSITION_TARGET_LOCAL_NED"]
    );
    let h = bridge.home.clone().unwrap();
    // 0.5 m north, 0.25 m west of the local origin, which is at the UAV's start.
    assert_eq!(h.position_m, [-2.25, 1.5, 0.0]);
    assert!((h.latitude_deg - 47.397742).abs() < 1e-9);

    // Both came: nothing more is asked.
    bridge.ask_identity();
    assert_eq!(requests(&vehicle_rx, Duration::from_millis(200)), []);

    // Armed: home again, at most IDENTITY_REQUESTS times, the old one kept
    // until a new one comes.
    send(&vehicle, VEHICLE, &heartbeat(true));
    poll_until(&mut bridge, |b| b.vehicle_armed());
    for _ in 0..IDENTITY_REQUESTS + 3 {
        bridge.ask_identity();
    }
    let again = requests(&vehicle_rx, Duration::from_millis(300));
    assert_eq!(again, vec![(242, VEHICLE); IDENTITY_REQUESTS as usize]);
    assert_eq!(bridge.home, Some(h));
    send(&vehicle, VEHICLE, &home(0.0, 0.0));
    poll_until(&mut bridge, |b| {
        b.home
            .as_ref()
            .is_some_and(|h| h.position_m == [-2.0, 1.0, 0.0])
    });
}

#[test]
fn an_autopilot_that_never_answers_is_asked_a_bounded_number_of_times() {
    let port = free_port();
    let (vehicle, vehicle_rx) = open(&format!("udpin:127.0.0.1:{port}"), None).unwrap();
    let mut bridge =
        AutopilotLink::open(&format!("udpout:127.0.0.1:{port}"), None, Vector3::zeros()).unwrap();
    vehicle_rx.recv_timeout(Duration::from_secs(2)).unwrap();
    send(&vehicle, VEHICLE, &heartbeat(false));
    poll_until(&mut bridge, |b| b.vehicle_system.is_some());
    for _ in 0..2 * IDENTITY_REQUESTS {
        bridge.ask_identity();
    }
    let asked = requests(&vehicle_rx, Duration::from_millis(300));
    let n = IDENTITY_REQUESTS as usize;
    assert_eq!(asked.iter().filter(|r| r.0 == 148).count(), n);
    assert_eq!(asked.iter().filter(|r| r.0 == 242).count(), n);
    assert!(bridge.identity.is_none() && bridge.home.is_none());
}
