//! What a simulated vehicle does with each message it takes: commands (long and
//! int, one handler), setpoints, parameters, missions, message intervals,
//! TIMESYNC and PING. Replies go out on the link the request came in on,
//! addressed to the sender.

use super::mission::Step;
use super::{mission, params, partner, streams, ServerOptions, Vehicle};
use crate::link::Incoming;
use crate::messages::{mode_of_px4, parse_setpoint, px4, SetpointContext};
use mavlink::dialects::common::*;
use skein_math::rotation::EulerZyx;
use skein_sim::{Simulation, VehicleMode};

/// A COMMAND_LONG or COMMAND_INT, as one: seven parameters (COMMAND_INT's x and y
/// as degrees where its frame is global, NaN where marked unused) and the frame
/// (LONG: none).
struct Command {
    id: MavCmd,
    p: [f64; 7],
    frame: Option<MavFrame>,
}

/// COMMAND_INT's x or y in degrees; INT32_MAX (MAVLink's "unused") and the
/// NaN-pattern PX4 also takes as unused become NaN.
fn int_degrees(v: i32) -> f64 {
    if v == i32::MAX || v == 0x7ff8_0000 {
        f64::NAN
    } else {
        f64::from(v) / 1e7
    }
}

impl Command {
    fn long(c: &COMMAND_LONG_DATA) -> Self {
        let p = [
            c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
        ];
        Self {
            id: c.command,
            p: p.map(f64::from),
            frame: None,
        }
    }

    fn int(c: &COMMAND_INT_DATA) -> Self {
        Self {
            id: c.command,
            p: [
                c.param1 as f64,
                c.param2 as f64,
                c.param3 as f64,
                c.param4 as f64,
                int_degrees(c.x),
                int_degrees(c.y),
                c.z as f64,
            ],
            frame: Some(c.frame),
        }
    }
}

pub(super) fn handle(
    v: &mut Vehicle,
    li: usize,
    sim: &mut Simulation,
    inc: Incoming,
    options: &ServerOptions,
) {
    let from = partner(&inc);
    match &inc.message {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => setpoint(v, sim, m),
        MavMessage::COMMAND_LONG(c) => command(v, li, sim, from, &Command::long(c), options),
        MavMessage::COMMAND_INT(c) => command(v, li, sim, from, &Command::int(c), options),
        MavMessage::SET_MODE(m) => {
            // The deprecated message: as DO_SET_MODE, without an answer.
            let main = (m.custom_mode >> 16) & 0xff;
            let c = Command {
                id: MavCmd::MAV_CMD_DO_SET_MODE,
                p: [
                    1.0,
                    main as f64,
                    (m.custom_mode >> 24) as f64,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
                frame: None,
            };
            let _ = set_mode(v, sim, &c, from);
        }
        MavMessage::PARAM_REQUEST_LIST(_)
        | MavMessage::PARAM_REQUEST_READ(_)
        | MavMessage::PARAM_SET(_) => parameters(v, li, sim, &inc.message),
        MavMessage::MISSION_COUNT(m) => mission_count(v, li, sim, from, m),
        MavMessage::MISSION_ITEM_INT(m) => mission_item(v, li, sim, m.clone(), options),
        MavMessage::MISSION_ITEM(m) => mission_item(v, li, sim, mission::int_of_float(m), options),
        MavMessage::MISSION_REQUEST_LIST(m) => {
            let count = if m.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION {
                v.mission.items.len() as u16
            } else {
                0
            };
            let reply = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: from.0,
                target_component: from.1,
                mission_type: m.mission_type,
                ..Default::default()
            });
            v.send(li, &reply);
        }
        MavMessage::MISSION_REQUEST_INT(r) => {
            if let Some(item) = v.mission.download(r.seq, from) {
                v.send(li, &MavMessage::MISSION_ITEM_INT(item));
            }
        }
        MavMessage::MISSION_REQUEST(r) => {
            if let Some(item) = v.mission.download(r.seq, from) {
                v.send(li, &MavMessage::MISSION_ITEM(mission::float_of_int(&item)));
            }
        }
        MavMessage::MISSION_CLEAR_ALL(m) => {
            if m.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                || m.mission_type == MavMissionType::MAV_MISSION_TYPE_ALL
            {
                clear_mission(v, sim);
            }
            let ack = mission::ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, m.mission_type);
            v.send(li, &ack);
        }
        MavMessage::MISSION_SET_CURRENT(m) if sim.set_mission_current(v.uav, m.seq as usize) => {
            send_mission_current(v, sim, options);
        }
        MavMessage::TIMESYNC(m) if m.tc1 == 0 => {
            let reply = MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: (sim.time_s() * 1e9) as i64,
                ts1: m.ts1,
                target_system: from.0,
                target_component: from.1,
            });
            v.send(li, &reply);
        }
        MavMessage::PING(m) if m.target_system == 0 => {
            let reply = MavMessage::PING(PING_DATA {
                time_usec: m.time_usec,
                seq: m.seq,
                target_system: from.0,
                target_component: from.1,
            });
            v.send(li, &reply);
        }
        _ => {}
    }
}

/// The parameter protocol: the list, one read, and a set answered with the value
/// now held (a refused value with a warning).
fn parameters(v: &mut Vehicle, li: usize, sim: &mut Simulation, message: &MavMessage) {
    match message {
        MavMessage::PARAM_REQUEST_LIST(_) => {
            let ap = sim.autopilot_params(v.uav).unwrap_or_default();
            for i in 0..params::PARAMS.len() {
                if let Some(p) = params::value(&ap, i) {
                    v.send(li, &MavMessage::PARAM_VALUE(p));
                }
            }
        }
        MavMessage::PARAM_REQUEST_READ(r) => {
            let ap = sim.autopilot_params(v.uav).unwrap_or_default();
            let index = if r.param_index >= 0 {
                Some(r.param_index as usize)
            } else {
                params::index_of(&params::name_of(&r.param_id))
            };
            if let Some(p) = index.and_then(|i| params::value(&ap, i)) {
                v.send(li, &MavMessage::PARAM_VALUE(p));
            }
        }
        MavMessage::PARAM_SET(s) => {
            let name = params::name_of(&s.param_id);
            let Some(i) = params::index_of(&name) else {
                v.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("Parameter {name} not found"),
                );
                return;
            };
            let ap = sim.autopilot_params(v.uav).unwrap_or_default();
            match params::set(&ap, i, s.param_value) {
                Ok(new) => {
                    let _ = sim.set_autopilot_params(v.uav, new);
                }
                Err(why) => v.say(MavSeverity::MAV_SEVERITY_WARNING, why),
            }
            let now = sim.autopilot_params(v.uav).unwrap_or_default();
            if let Some(p) = params::value(&now, i) {
                v.send(li, &MavMessage::PARAM_VALUE(p));
            }
        }
        _ => {}
    }
}

fn setpoint(v: &mut Vehicle, sim: &mut Simulation, m: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
    let Some(t) = sim.telemetry(v.uav) else {
        return;
    };
    let at = SetpointContext {
        position_m: t.position_m,
        yaw_rad: EulerZyx::from_quaternion(&t.world_from_body).yaw_rad,
        origin_m: v.origin_m,
    };
    match parse_setpoint(m, &at) {
        Ok(sp) => {
            if !v.armed && !t.airborne {
                v.counters.setpoints_disarmed += 1;
            } else {
                v.counters.setpoints += 1;
                sim.set_offboard_setpoint(v.uav, sp);
            }
        }
        Err(e) => {
            *v.counters
                .setpoints_refused
                .entry(e.to_string())
                .or_insert(0) += 1
        }
    }
}

fn command(
    v: &mut Vehicle,
    li: usize,
    sim: &mut Simulation,
    from: (u8, u8),
    c: &Command,
    options: &ServerOptions,
) {
    v.counters.commands += 1;
    let result = run_command(v, li, sim, from, c, options);
    if result != MavResult::MAV_RESULT_ACCEPTED {
        *v.counters
            .commands_refused
            .entry(format!("{:?}: {:?}", c.id, result))
            .or_insert(0) += 1;
    }
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: c.id,
        result,
        target_system: from.0,
        target_component: from.1,
        ..Default::default()
    });
    v.send(li, &ack);
    v.flush_after_ack();
}

fn run_command(
    v: &mut Vehicle,
    li: usize,
    sim: &mut Simulation,
    from: (u8, u8),
    c: &Command,
    options: &ServerOptions,
) -> MavResult {
    use MavResult::*;
    let Some(t) = sim.telemetry(v.uav) else {
        return MAV_RESULT_FAILED;
    };
    let reason = format!("MAVLink command from system {}", from.0);
    match c.id {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => arm_disarm(v, sim, &t, c.p[0] > 0.5),
        MavCmd::MAV_CMD_NAV_TAKEOFF => take_off(v, sim, c, &t, options, &reason),
        MavCmd::MAV_CMD_NAV_LAND => {
            sim.set_mode(v.uav, VehicleMode::Land, &reason);
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
            if !t.airborne {
                return MAV_RESULT_DENIED;
            }
            sim.set_mode(v.uav, VehicleMode::ReturnToLaunch, &reason);
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_NAV_LOITER_UNLIM => {
            sim.set_mode(v.uav, VehicleMode::Hold, &reason);
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_DO_SET_MODE => set_mode(v, sim, c, from),
        MavCmd::MAV_CMD_MISSION_START => {
            let first = c.p[0].max(0.0) as usize;
            if sim.mission(v.uav).is_none_or(|m| m.0.is_empty()) {
                return MAV_RESULT_DENIED;
            }
            sim.set_mission_current(v.uav, first);
            sim.set_mode(v.uav, VehicleMode::Mission, &reason);
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
            if sim.set_mission_current(v.uav, c.p[0].max(0.0) as usize) {
                send_mission_current(v, sim, options);
                MAV_RESULT_ACCEPTED
            } else {
                MAV_RESULT_DENIED
            }
        }
        MavCmd::MAV_CMD_DO_CHANGE_SPEED if c.p[1] > 0.0 => {
            let mut ap = sim.autopilot_params(v.uav).unwrap_or_default();
            ap.cruise_speed_mps = c.p[1];
            match sim.set_autopilot_params(v.uav, ap) {
                Ok(()) => MAV_RESULT_ACCEPTED,
                Err(_) => MAV_RESULT_DENIED,
            }
        }
        MavCmd::MAV_CMD_DO_REPOSITION => reposition(v, sim, c, &t, options, &reason),
        MavCmd::MAV_CMD_DO_SET_HOME => {
            let home = if c.p[0] > 0.5 {
                t.position_m
            } else if c.p[4].is_finite() && c.p[5].is_finite() && c.p[6].is_finite() {
                options.geo.local_enu(c.p[4], c.p[5], c.p[6])
            } else {
                return MAV_RESULT_DENIED;
            };
            sim.set_home(v.uav, home);
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            if v.links[li].streams.set_interval(c.p[0] as u32, c.p[1]) {
                MAV_RESULT_ACCEPTED
            } else {
                MAV_RESULT_UNSUPPORTED
            }
        }
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
            let id = c.p[0] as u32;
            let interval = v.links[li].streams.interval_us(id).unwrap_or(0);
            let m = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                interval_us: interval,
                message_id: id as u16,
            });
            v.after_ack.push((li, m));
            MAV_RESULT_ACCEPTED
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE => send_requested(v, li, sim, c.p[0] as u32, options),
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => send_requested(v, li, sim, 148, options),
        MavCmd::MAV_CMD_GET_HOME_POSITION => send_requested(v, li, sim, 242, options),
        _ => MAV_RESULT_UNSUPPORTED,
    }
}

/// COMPONENT_ARM_DISARM: arming sets home where the vehicle is (as PX4);
/// disarming is denied in the air.
fn arm_disarm(
    v: &mut Vehicle,
    sim: &mut Simulation,
    t: &skein_sim::VehicleTelemetry,
    arm: bool,
) -> MavResult {
    use MavResult::*;
    if arm {
        if !v.armed {
            v.armed = true;
            v.armed_at_s = sim.time_s();
            v.flew_since_arming = t.airborne;
            v.on_ground_since_s = None;
            // PX4 sets home where it arms.
            sim.set_home(v.uav, t.position_m);
            v.say(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command");
        }
        MAV_RESULT_ACCEPTED
    } else if t.airborne {
        v.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "Disarming denied: not landed",
        );
        MAV_RESULT_DENIED
    } else {
        v.armed = false;
        MAV_RESULT_ACCEPTED
    }
}

/// NAV_TAKEOFF: denied when disarmed; param7 the altitude (NaN: MIS_TAKEOFF_ALT).
fn take_off(
    v: &mut Vehicle,
    sim: &mut Simulation,
    c: &Command,
    t: &skein_sim::VehicleTelemetry,
    options: &ServerOptions,
    reason: &str,
) -> MavResult {
    use MavResult::*;
    if !v.armed {
        v.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "Takeoff denied: disarmed",
        );
        return MAV_RESULT_DENIED;
    }
    let Some(height) = height_m(c, home_z_m(v, sim, t), options) else {
        return MAV_RESULT_UNSUPPORTED;
    };
    sim.take_off(v.uav, height.is_finite().then_some(height), reason);
    MAV_RESULT_ACCEPTED
}

/// Home's height, the reference of a relative-altitude frame (where the vehicle
/// is, before a home is set).
fn home_z_m(v: &Vehicle, sim: &Simulation, t: &skein_sim::VehicleTelemetry) -> f64 {
    sim.home_m(v.uav).unwrap_or(t.position_m).z
}

/// A command's param7 as a height in Skein's world (NaN stays NaN): above mean
/// sea level for COMMAND_LONG and the global frames, above home (at
/// `home_z_m`) for the relative-altitude frames; None for any other frame.
fn height_m(c: &Command, home_z_m: f64, options: &ServerOptions) -> Option<f64> {
    match c.frame {
        None | Some(MavFrame::MAV_FRAME_GLOBAL) | Some(MavFrame::MAV_FRAME_GLOBAL_INT) => {
            Some(c.p[6] - options.geo.alt_m)
        }
        Some(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT)
        | Some(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) => Some(home_z_m + c.p[6]),
        Some(_) => None,
    }
}

/// PX4's DO_REPOSITION: fly to param5–7 (latitude, longitude; altitude AMSL,
/// or above home in a relative-altitude frame; each NaN: where the vehicle is)
/// at param1 m/s (−1: the cruise speed), facing param4 (radians, as PX4 reads
/// it; NaN: keep the heading), then hold there. Taken in hold, or with param2's
/// CHANGE_MODE flag (which switches to hold, as MAVSDK's `goto_location` and
/// QGroundControl's "go to location" ask); denied on the ground.
fn reposition(
    v: &mut Vehicle,
    sim: &mut Simulation,
    c: &Command,
    t: &skein_sim::VehicleTelemetry,
    options: &ServerOptions,
    reason: &str,
) -> MavResult {
    use MavResult::*;
    let flags = c.p[1].max(0.0) as u16;
    let change_mode = flags & MavDoRepositionFlags::MAV_DO_REPOSITION_FLAGS_CHANGE_MODE.bits() != 0;
    if !change_mode && t.mode != VehicleMode::Hold {
        v.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            "Reposition ignored: not in hold and no change-mode flag",
        );
        return MAV_RESULT_DENIED;
    }
    if !t.airborne {
        v.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "Reposition denied: not in the air",
        );
        return MAV_RESULT_DENIED;
    }
    let Some(z_m) = height_m(c, home_z_m(v, sim, t), options) else {
        return MAV_RESULT_UNSUPPORTED;
    };
    let (lat, lon) = (c.p[4], c.p[5]);
    let mut target = t.position_m;
    if lat.is_finite() && lon.is_finite() {
        let at = options.geo.local_enu(lat, lon, options.geo.alt_m);
        target.x = at.x;
        target.y = at.y;
    }
    if z_m.is_finite() {
        target.z = z_m;
    }
    let speed = (c.p[0] > 0.0).then_some(c.p[0]);
    let yaw = c.p[3]
        .is_finite()
        .then(|| crate::frames::yaw_enu_from_ned(c.p[3]));
    if sim.reposition(v.uav, target, speed, yaw, reason) {
        MAV_RESULT_ACCEPTED
    } else {
        MAV_RESULT_FAILED
    }
}

/// PX4's DO_SET_MODE: param2 the main mode, param3 the AUTO sub-mode.
fn set_mode(v: &mut Vehicle, sim: &mut Simulation, c: &Command, from: (u8, u8)) -> MavResult {
    use MavResult::*;
    let (main, sub) = (c.p[1] as u32, c.p[2] as u32);
    let reason = format!("MAVLink command from system {}", from.0);
    let Some(t) = sim.telemetry(v.uav) else {
        return MAV_RESULT_FAILED;
    };
    let mode = match (main, sub) {
        (px4::MAIN_AUTO, px4::AUTO_TAKEOFF) => {
            if !v.armed {
                return MAV_RESULT_DENIED;
            }
            sim.take_off(v.uav, None, &reason);
            return MAV_RESULT_ACCEPTED;
        }
        (px4::MAIN_AUTO, px4::AUTO_RTL) if !t.airborne => return MAV_RESULT_DENIED,
        (px4::MAIN_AUTO, px4::AUTO_RTL) => VehicleMode::ReturnToLaunch,
        // POSCTL and ALTCTL need sticks; without them PX4 holds, as here.
        (px4::MAIN_POSCTL | px4::MAIN_ALTCTL, _) => VehicleMode::Hold,
        _ => match mode_of_px4(main, sub) {
            Some(m) => m,
            None => return MAV_RESULT_UNSUPPORTED,
        },
    };
    let mode = match mode {
        // AUTO.MISSION flies the uploaded mission; without one it hands the UAV
        // back to the scenario's own controller (its plan is its mission).
        VehicleMode::Mission | VehicleMode::Auto => {
            if sim.mission(v.uav).is_some_and(|m| !m.0.is_empty()) {
                if !v.armed {
                    v.say(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "Mission denied: disarmed",
                    );
                    return MAV_RESULT_DENIED;
                }
                VehicleMode::Mission
            } else {
                VehicleMode::Auto
            }
        }
        VehicleMode::Offboard => {
            let fresh = sim.offboard_setpoint_fresh(v.uav);
            if !fresh {
                // As PX4: no offboard without a setpoint stream.
                v.say(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Switching to Offboard is currently not available",
                );
                return MAV_RESULT_DENIED;
            }
            VehicleMode::Offboard
        }
        m => m,
    };
    sim.set_mode(v.uav, mode, &reason);
    MAV_RESULT_ACCEPTED
}

fn send_requested(
    v: &mut Vehicle,
    li: usize,
    sim: &Simulation,
    id: u32,
    options: &ServerOptions,
) -> MavResult {
    let Some(t) = sim.telemetry(v.uav) else {
        return MavResult::MAV_RESULT_FAILED;
    };
    match streams::build(id, &v.snapshot(&t, sim, options)) {
        Some(m) => {
            v.after_ack.push((li, m));
            MavResult::MAV_RESULT_ACCEPTED
        }
        None => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

fn send_mission_current(v: &mut Vehicle, sim: &Simulation, options: &ServerOptions) {
    for li in 0..v.links.len() {
        send_requested(v, li, sim, 42, options);
    }
    v.flush_after_ack();
}

/// No mission, as uploaded or as flown.
fn clear_mission(v: &mut Vehicle, sim: &mut Simulation) {
    v.mission.items.clear();
    sim.set_mission(v.uav, Vec::new());
}

fn mission_count(
    v: &mut Vehicle,
    li: usize,
    sim: &mut Simulation,
    from: (u8, u8),
    m: &MISSION_COUNT_DATA,
) {
    if m.mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
        let ack = mission::ack(
            from,
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            m.mission_type,
        );
        v.send(li, &ack);
        return;
    }
    if m.count == 0 {
        clear_mission(v, sim);
        let ack = mission::ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, m.mission_type);
        v.send(li, &ack);
        return;
    }
    if sim
        .telemetry(v.uav)
        .is_some_and(|t| t.mode == VehicleMode::Mission)
    {
        // PX4 takes a new mission in flight; here too, flown from its start.
        v.say(
            MavSeverity::MAV_SEVERITY_INFO,
            "New mission while flying one",
        );
    }
    let request = v.mission.begin(m.count, li, from, sim.time_s());
    v.send(li, &request);
}

fn mission_item(
    v: &mut Vehicle,
    li: usize,
    sim: &mut Simulation,
    item: MISSION_ITEM_INT_DATA,
    options: &ServerOptions,
) {
    if !v.mission.uploading_on(li) || item.mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION
    {
        return;
    }
    let home = sim.home_m(v.uav).unwrap_or(v.origin_m);
    match v.mission.item(item, sim.time_s(), &options.geo, &home) {
        Some(Step::Reply(m)) => v.send(li, &m),
        Some(Step::Refused(ack, why)) => {
            v.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                format!("Mission rejected: {why}"),
            );
            v.send(li, &ack);
        }
        Some(Step::Finished(flown, ack)) => {
            sim.set_mission(v.uav, flown);
            v.send(li, &ack);
            send_mission_current(v, sim, options);
        }
        None => {}
    }
}
