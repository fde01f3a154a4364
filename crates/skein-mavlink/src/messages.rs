//! Skein's values as MAVLink messages (common dialect) and back: telemetry a
//! vehicle sends, the setpoints and commands a companion computer sends. PX4's
//! conventions where MAVLink leaves them open (custom modes, offboard setpoints).

use crate::frames::{
    enu_flu_from_ned_frd, enu_from_ned, euler_ned, frd_from_flu, ned_frd_from_enu_flu,
    ned_from_enu, yaw_enu_from_ned, yaw_ned_from_enu, GeoOrigin,
};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavModeFlag, MavState, MavSysStatusSensor, MavType,
    PositionTargetTypemask, ATTITUDE_DATA, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, SYS_STATUS_DATA,
};
use nalgebra::{UnitQuaternion, Vector3};
use skein_sim::{ExternalState, OffboardSetpoint, VehicleMode, VehicleTelemetry};

/// PX4's main modes (custom_mode bits 16–23) and AUTO sub-modes (bits 24–31).
pub mod px4 {
    pub const MAIN_ALTCTL: u32 = 2;
    pub const MAIN_POSCTL: u32 = 3;
    pub const MAIN_AUTO: u32 = 4;
    pub const MAIN_OFFBOARD: u32 = 6;
    pub const AUTO_TAKEOFF: u32 = 2;
    pub const AUTO_LOITER: u32 = 3;
    pub const AUTO_MISSION: u32 = 4;
    pub const AUTO_RTL: u32 = 5;
    pub const AUTO_LAND: u32 = 6;

    pub fn custom_mode(main: u32, sub: u32) -> u32 {
        (sub << 24) | (main << 16)
    }
}

/// The PX4 custom mode that stands for a Skein vehicle mode: the scenario's own
/// controller shows as AUTO.MISSION (its plan is its mission), as does an
/// uploaded mission; hold as AUTO.LOITER, land as AUTO.LAND, take-off as
/// AUTO.TAKEOFF, return as AUTO.RTL.
pub fn px4_custom_mode(mode: VehicleMode) -> u32 {
    use px4::*;
    match mode {
        VehicleMode::Auto => custom_mode(MAIN_AUTO, AUTO_MISSION),
        VehicleMode::Hold => custom_mode(MAIN_AUTO, AUTO_LOITER),
        VehicleMode::Offboard => custom_mode(MAIN_OFFBOARD, 0),
        VehicleMode::Land => custom_mode(MAIN_AUTO, AUTO_LAND),
        VehicleMode::Takeoff => custom_mode(MAIN_AUTO, AUTO_TAKEOFF),
        VehicleMode::Mission => custom_mode(MAIN_AUTO, AUTO_MISSION),
        VehicleMode::ReturnToLaunch => custom_mode(MAIN_AUTO, AUTO_RTL),
    }
}

/// The Skein vehicle mode of a PX4 main and sub mode, if it has one
/// (AUTO.MISSION: `Auto`; a simulated vehicle flies its uploaded mission then).
pub fn mode_of_px4(main: u32, sub: u32) -> Option<VehicleMode> {
    use px4::*;
    match (main, sub) {
        (MAIN_OFFBOARD, _) => Some(VehicleMode::Offboard),
        (MAIN_AUTO, AUTO_LOITER) => Some(VehicleMode::Hold),
        (MAIN_AUTO, AUTO_LAND) => Some(VehicleMode::Land),
        (MAIN_AUTO, AUTO_MISSION) => Some(VehicleMode::Auto),
        (MAIN_AUTO, AUTO_TAKEOFF) => Some(VehicleMode::Takeoff),
        (MAIN_AUTO, AUTO_RTL) => Some(VehicleMode::ReturnToLaunch),
        _ => None,
    }
}

/// A simulated vehicle's heartbeat: a PX4 quadrotor in `mode`.
pub fn vehicle_heartbeat(mode: VehicleMode, armed: bool) -> HEARTBEAT_DATA {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    match mode {
        VehicleMode::Offboard => base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
        _ => base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED,
    }
    HEARTBEAT_DATA {
        custom_mode: px4_custom_mode(mode),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: if armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    }
}

/// A companion computer's heartbeat (what the bridge sends).
pub fn companion_heartbeat() -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

fn boot_ms(t_s: f64) -> u32 {
    (t_s.max(0.0) * 1000.0) as u32
}

/// LOCAL_POSITION_NED relative to the vehicle's local origin (`origin_m`, in Skein's
/// world frame: where the vehicle's autopilot initialised).
pub fn local_position_ned(
    t: &VehicleTelemetry,
    origin_m: &Vector3<f64>,
) -> LOCAL_POSITION_NED_DATA {
    let p = ned_from_enu(&(t.position_m - origin_m));
    let v = ned_from_enu(&t.velocity_mps);
    LOCAL_POSITION_NED_DATA {
        time_boot_ms: boot_ms(t.t_s),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    }
}

pub fn attitude(t: &VehicleTelemetry) -> ATTITUDE_DATA {
    let (roll, pitch, yaw) = euler_ned(&ned_frd_from_enu_flu(&t.world_from_body));
    let w = frd_from_flu(&t.body_rates_radps);
    ATTITUDE_DATA {
        time_boot_ms: boot_ms(t.t_s),
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
    }
}

/// GLOBAL_POSITION_INT: Skein's world origin at `geo` (the local tangent plane).
pub fn global_position_int(t: &VehicleTelemetry, geo: &GeoOrigin) -> GLOBAL_POSITION_INT_DATA {
    let (lat, lon, alt) = geo.geodetic(&t.position_m);
    let v = ned_from_enu(&t.velocity_mps) * 100.0;
    let (_, _, yaw) = euler_ned(&ned_frd_from_enu_flu(&t.world_from_body));
    let hdg = yaw.to_degrees().rem_euclid(360.0);
    GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms(t.t_s),
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (alt * 1000.0).round() as i32,
        relative_alt: (t.position_m.z * 1000.0).round() as i32,
        vx: v.x.round().clamp(-32767.0, 32767.0) as i16,
        vy: v.y.round().clamp(-32767.0, 32767.0) as i16,
        vz: v.z.round().clamp(-32767.0, 32767.0) as i16,
        hdg: ((hdg * 100.0).round() as u16) % 36000,
    }
}

/// SYS_STATUS with the energy model's battery: remaining charge in percent and a
/// pack voltage from a linear LiPo curve, `cells` × (3.5 V + 0.7 V · charge); the
/// sensors and controllers a PX4 quadrotor reports, all present, enabled and
/// healthy (the simulation has no sensor faults), pre-arm checks passed.
pub fn sys_status(t: &VehicleTelemetry, cells: u32) -> SYS_STATUS_DATA {
    use MavSysStatusSensor as S;
    let soc = t.battery_remaining.clamp(0.0, 1.0);
    let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: sensors,
        load: 0,
        voltage_battery: (cells as f64 * (3.5 + 0.7 * soc) * 1000.0).round() as u16,
        current_battery: -1,
        battery_remaining: (soc * 100.0).round() as i8,
        ..Default::default()
    }
}

/// The state a vehicle reports, in Skein's frames: LOCAL_POSITION_NED (relative to
/// its local origin `origin_m` in Skein's world) and ATTITUDE.
pub fn external_state(
    local: &LOCAL_POSITION_NED_DATA,
    att: &ATTITUDE_DATA,
    origin_m: &Vector3<f64>,
) -> ExternalState {
    let p = enu_from_ned(&Vector3::new(
        local.x as f64,
        local.y as f64,
        local.z as f64,
    ));
    let v = enu_from_ned(&Vector3::new(
        local.vx as f64,
        local.vy as f64,
        local.vz as f64,
    ));
    let q = UnitQuaternion::from_euler_angles(att.roll as f64, att.pitch as f64, att.yaw as f64);
    ExternalState {
        position_m: p + origin_m,
        velocity_mps: v,
        world_from_body: enu_flu_from_ned_frd(&q),
    }
}

/// What the bridge sends: an acceleration setpoint (position and velocity ignored)
/// with a heading, in the local NED frame.
pub fn accel_setpoint(
    t_s: f64,
    accel_mps2: &Vector3<f64>,
    yaw_rad: f64,
    target_system: u8,
    target_component: u8,
) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    let a = ned_from_enu(accel_mps2);
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: boot_ms(t_s),
        afx: a.x as f32,
        afy: a.y as f32,
        afz: a.z as f32,
        yaw: yaw_ned_from_enu(yaw_rad) as f32,
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system,
        target_component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    }
}

/// Why a setpoint was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetpointError {
    #[error(
        "coordinate frame {0:?}: MAV_FRAME_LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED and BODY_FRD are supported"
    )]
    Frame(MavFrame),
    #[error("force setpoints (FORCE_SET) are not supported")]
    Force,
    #[error("the setpoint holds a NaN or an infinity")]
    NonFinite,
    #[error("nothing to follow: position, velocity and acceleration are all ignored")]
    Empty,
}

/// Where the vehicle is when a setpoint comes: what the relative frames are
/// relative to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointContext {
    /// The vehicle's position in Skein's world.
    pub position_m: Vector3<f64>,
    /// The vehicle's heading in Skein's world (ENU yaw).
    pub yaw_rad: f64,
    /// The local NED frame's origin in Skein's world.
    pub origin_m: Vector3<f64>,
}

/// A SET_POSITION_TARGET_LOCAL_NED as an offboard setpoint in Skein's world, as
/// PX4 reads the frames: LOCAL_NED (position from the local origin), LOCAL_OFFSET_NED
/// (position from where the vehicle is; vectors in NED), BODY_NED, BODY_OFFSET_NED
/// and BODY_FRD (position from where the vehicle is and every vector in the
/// vehicle's heading frame: x forward, y right, z down). BODY_NED and
/// BODY_OFFSET_NED are deprecated but MAVSDK and MAVROS users still send them.
#[allow(deprecated)]
pub fn parse_setpoint(
    m: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    at: &SetpointContext,
) -> Result<OffboardSetpoint, SetpointError> {
    use PositionTargetTypemask as T;
    let heading = match m.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => None,
        MavFrame::MAV_FRAME_BODY_NED
        | MavFrame::MAV_FRAME_BODY_OFFSET_NED
        | MavFrame::MAV_FRAME_BODY_FRD => Some(yaw_ned_from_enu(at.yaw_rad)),
        other => return Err(SetpointError::Frame(other)),
    };
    let mask = m.type_mask;
    let ignores = |bits: T| mask.contains(bits);
    if ignores(T::POSITION_TARGET_TYPEMASK_FORCE_SET) {
        return Err(SetpointError::Force);
    }
    // A vector of the message in NED: rotated from the heading frame where the
    // frame is the body's.
    let ned = |v: Vector3<f64>| match heading {
        Some(yaw) => nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * v,
        None => v,
    };
    let vector = |x: f32, y: f32, z: f32, bits: T| -> Result<Option<Vector3<f64>>, SetpointError> {
        if ignores(bits) {
            return Ok(None);
        }
        let v = Vector3::new(x as f64, y as f64, z as f64);
        if !v.iter().all(|c| c.is_finite()) {
            return Err(SetpointError::NonFinite);
        }
        Ok(Some(enu_from_ned(&ned(v))))
    };
    let position = vector(
        m.x,
        m.y,
        m.z,
        T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Z_IGNORE,
    )?
    .map(|p| match m.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => p + at.origin_m,
        _ => p + at.position_m,
    });
    let velocity = vector(
        m.vx,
        m.vy,
        m.vz,
        T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
    )?;
    let accel = vector(
        m.afx,
        m.afy,
        m.afz,
        T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
    )?;
    if position.is_none() && velocity.is_none() && accel.is_none() {
        return Err(SetpointError::Empty);
    }
    let yaw = if ignores(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE) {
        None
    } else if (m.yaw as f64).is_finite() {
        Some(yaw_enu_from_ned(m.yaw as f64))
    } else {
        return Err(SetpointError::NonFinite);
    };
    Ok(OffboardSetpoint {
        position_m: position,
        accel_mps2: accel,
        velocity_mps: velocity,
        yaw_rad: yaw,
    })
}

/// What a COMMAND_LONG asks of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleRequest {
    Arm(bool),
    Mode(VehicleMode),
    /// A command or mode Skein's vehicles do not have.
    Unsupported,
}

/// The request in a COMMAND_LONG (PX4's DO_SET_MODE convention: param2 the main
/// mode, param3 the sub-mode).
pub fn parse_command(c: &COMMAND_LONG_DATA) -> VehicleRequest {
    match c.command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => VehicleRequest::Arm(c.param1 > 0.5),
        MavCmd::MAV_CMD_NAV_LAND => VehicleRequest::Mode(VehicleMode::Land),
        MavCmd::MAV_CMD_NAV_LOITER_UNLIM => VehicleRequest::Mode(VehicleMode::Hold),
        MavCmd::MAV_CMD_DO_SET_MODE => mode_of_px4(c.param2 as u32, c.param3 as u32)
            .map_or(VehicleRequest::Unsupported, VehicleRequest::Mode),
        _ => VehicleRequest::Unsupported,
    }
}

/// A COMMAND_LONG from the bridge to `target`.
pub fn command(target_system: u8, request: VehicleRequest) -> Option<COMMAND_LONG_DATA> {
    let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    let (command, p1, p2, p3) = match request {
        VehicleRequest::Arm(arm) => (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            f32::from(u8::from(arm)),
            0.0,
            0.0,
        ),
        VehicleRequest::Mode(VehicleMode::Land) => (MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0),
        VehicleRequest::Mode(mode) => {
            let c = px4_custom_mode(mode);
            (
                MavCmd::MAV_CMD_DO_SET_MODE,
                base,
                ((c >> 16) & 0xff) as f32,
                (c >> 24) as f32,
            )
        }
        VehicleRequest::Unsupported => return None,
    };
    Some(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        param3: p3,
        command,
        target_system,
        target_component: 1,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn telemetry() -> VehicleTelemetry {
        VehicleTelemetry {
            uav: 1,
            t_s: 12.345,
            position_m: Vector3::new(3.0, 4.0, 10.0),
            velocity_mps: Vector3::new(1.0, -2.0, 0.5),
            world_from_body: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
            body_rates_radps: Vector3::new(0.01, 0.02, 0.03),
            mode: VehicleMode::Offboard,
            battery_remaining: 0.8,
            energy_j: 1000.0,
            airborne: true,
        }
    }

    #[test]
    fn telemetry_round_trips_through_the_autopilot_frames() {
        let t = telemetry();
        let origin = Vector3::new(1.0, 1.0, 0.0);
        let local = local_position_ned(&t, &origin);
        assert_eq!((local.x, local.y, local.z), (3.0, 2.0, -10.0));
        assert_eq!((local.vx, local.vy, local.vz), (-2.0, 1.0, -0.5));
        let att = attitude(&t);
        let back = external_state(&local, &att, &origin);
        assert!((back.position_m - t.position_m).norm() < 1e-5);
        assert!((back.velocity_mps - t.velocity_mps).norm() < 1e-5);
        assert!(back.world_from_body.angle_to(&t.world_from_body) < 1e-5);
        let g = global_position_int(&t, &GeoOrigin::default());
        assert_eq!(g.relative_alt, 10_000);
        assert_eq!((g.vx, g.vy, g.vz), (-200, 100, -50));
        let s = sys_status(&t, 3);
        assert_eq!(s.battery_remaining, 80);
        assert_eq!(s.voltage_battery, 12_180);
    }

    #[test]
    #[allow(deprecated)] // BODY_NED: what clients still send
    fn accel_setpoints_round_trip_and_bad_ones_are_refused() {
        let a = Vector3::new(0.5, -1.0, 2.0);
        let m = accel_setpoint(1.0, &a, 0.3, 2, 1);
        let at = SetpointContext {
            position_m: Vector3::new(10.0, 20.0, 5.0),
            // Facing north in Skein: heading 0 in NED.
            yaw_rad: std::f64::consts::FRAC_PI_2,
            origin_m: Vector3::new(1.0, 2.0, 0.0),
        };
        let sp = parse_setpoint(&m, &at).unwrap();
        assert!((sp.accel_mps2.unwrap() - a).norm() < 1e-6);
        assert_eq!(sp.velocity_mps, None);
        assert_eq!(sp.position_m, None);
        assert!((sp.yaw_rad.unwrap() - 0.3).abs() < 1e-6);
        // A position in the local frame: from the local origin.
        let mut p = m.clone();
        p.type_mask = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        (p.x, p.y, p.z) = (3.0, 4.0, -5.0);
        let sp = parse_setpoint(&p, &at).unwrap();
        assert!((sp.position_m.unwrap() - Vector3::new(5.0, 5.0, 5.0)).norm() < 1e-9);
        // From where it is.
        p.coordinate_frame = MavFrame::MAV_FRAME_LOCAL_OFFSET_NED;
        let sp = parse_setpoint(&p, &at).unwrap();
        assert!((sp.position_m.unwrap() - Vector3::new(14.0, 23.0, 10.0)).norm() < 1e-9);
        // Body frame, facing north: forward is north, right is east.
        let mut b = m.clone();
        b.coordinate_frame = MavFrame::MAV_FRAME_BODY_NED;
        b.type_mask = PositionTargetTypemask::from_bits_truncate(0b0000_1101_1100_0111);
        (b.vx, b.vy, b.vz) = (1.0, 2.0, -0.5);
        let sp = parse_setpoint(&b, &at).unwrap();
        assert!((sp.velocity_mps.unwrap() - Vector3::new(2.0, 1.0, 0.5)).norm() < 1e-6);
        // Facing east: forward is east, right is south.
        let east = SetpointContext { yaw_rad: 0.0, ..at };
        let sp = parse_setpoint(&b, &east).unwrap();
        assert!((sp.velocity_mps.unwrap() - Vector3::new(1.0, -2.0, 0.5)).norm() < 1e-6);
        let mut f = m.clone();
        f.coordinate_frame = MavFrame::MAV_FRAME_GLOBAL;
        assert!(matches!(
            parse_setpoint(&f, &at),
            Err(SetpointError::Frame(_))
        ));
        let mut n = m.clone();
        n.afx = f32::NAN;
        assert_eq!(parse_setpoint(&n, &at), Err(SetpointError::NonFinite));
        let mut e = m.clone();
        e.type_mask |= PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
        assert_eq!(parse_setpoint(&e, &at), Err(SetpointError::Empty));
    }

    proptest::proptest! {
        /// Whatever a sender puts in a setpoint or a command, parsing gives a value
        /// or a reason, never a panic, and a taken setpoint is finite.
        #[test]
        fn arbitrary_setpoints_and_commands_never_panic(
            v in proptest::array::uniform12(proptest::num::f32::ANY),
            mask in 0u16..4096,
            frame in 0u32..25,
            cmd in 0u32..600,
            params in proptest::array::uniform3(proptest::num::f32::ANY),
        ) {
            let m = SET_POSITION_TARGET_LOCAL_NED_DATA {
                x: v[0], y: v[1], z: v[2], vx: v[3], vy: v[4], vz: v[5],
                afx: v[6], afy: v[7], afz: v[8], yaw: v[9], yaw_rate: v[10],
                time_boot_ms: v[11].to_bits(),
                type_mask: PositionTargetTypemask::from_bits_truncate(mask),
                coordinate_frame: num_traits::FromPrimitive::from_u32(frame)
                    .unwrap_or(MavFrame::MAV_FRAME_LOCAL_NED),
                ..Default::default()
            };
            let at = SetpointContext {
                position_m: Vector3::zeros(),
                yaw_rad: 0.3,
                origin_m: Vector3::zeros(),
            };
            if let Ok(sp) = parse_setpoint(&m, &at) {
                for x in sp.accel_mps2.iter().chain(sp.velocity_mps.iter()).chain(sp.position_m.iter()).flat_map(|v| v.iter()) {
                    proptest::prop_assert!(x.is_finite());
                }
                proptest::prop_assert!(sp.yaw_rad.is_none_or(f64::is_finite));
            }
            let c = COMMAND_LONG_DATA {
                command: num_traits::FromPrimitive::from_u32(cmd).unwrap_or(MavCmd::MAV_CMD_NAV_LAND),
                param1: params[0], param2: params[1], param3: params[2],
                ..Default::default()
            };
            let _ = parse_command(&c);
        }
    }

    #[test]
    fn commands_and_modes_round_trip() {
        for mode in [
            VehicleMode::Auto,
            VehicleMode::Hold,
            VehicleMode::Offboard,
            VehicleMode::Land,
        ] {
            let c = command(3, VehicleRequest::Mode(mode)).unwrap();
            assert_eq!(parse_command(&c), VehicleRequest::Mode(mode), "{mode:?}");
            let hb = vehicle_heartbeat(mode, true);
            let main = (hb.custom_mode >> 16) & 0xff;
            assert_eq!(mode_of_px4(main, hb.custom_mode >> 24), Some(mode));
        }
        for arm in [true, false] {
            assert_eq!(
                parse_command(&command(1, VehicleRequest::Arm(arm)).unwrap()),
                VehicleRequest::Arm(arm)
            );
        }
        assert_eq!(command(1, VehicleRequest::Unsupported), None);
    }
}
