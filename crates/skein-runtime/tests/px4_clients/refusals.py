"""pymavlink as a PX4 client on the offboard link of `skein serve --links px4`
(listening on PORT, as MAVSDK does): the microservices and each refusal PX4
makes. Usage: refusals.py PORT. Prints one JSON line; exits non-zero on the
first check that fails."""

import json
import math
import sys
import time

from pymavlink import mavutil

m = mavutil.mavlink
port = int(sys.argv[1])
link = mavutil.mavlink_connection(f"udpin:0.0.0.0:{port}", source_system=245, source_component=190)
out = {}


def check(cond, what):
    if not cond:
        raise SystemExit(f"FAILED: {what}")


def recv(kind, timeout=10.0, cond=lambda msg: True):
    end = time.time() + timeout
    while time.time() < end:
        msg = link.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise SystemExit(f"FAILED: no {kind}")


def drain():
    """Drops what queued up while we were not reading: the next message is fresh."""
    while link.recv_match(blocking=False) is not None:
        pass


def command(cmd, *params, int_frame=None):
    p = list(params) + [0.0] * (7 - len(params))
    if int_frame is None:
        link.mav.command_long_send(1, 1, cmd, 0, *p)
    else:
        link.mav.command_int_send(1, 1, int_frame, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                  0 if math.isnan(p[4]) else int(p[4] * 1e7),
                                  0 if math.isnan(p[5]) else int(p[5] * 1e7), p[6])
    ack = recv("COMMAND_ACK", cond=lambda a: a.command == cmd)
    check(ack.target_system == 245 and ack.target_component == 190,
          f"COMMAND_ACK of {cmd} addressed to the sender ({ack.target_system}, {ack.target_component})")
    return ack.result


hb = recv("HEARTBEAT")
check(link.target_system == 1, "the first vehicle is system 1")
check(hb.autopilot == m.MAV_AUTOPILOT_PX4, "a PX4 autopilot")

# AUTOPILOT_VERSION, by REQUEST_MESSAGE and by the older command.
check(command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == m.MAV_RESULT_ACCEPTED, "REQUEST_MESSAGE")
v = recv("AUTOPILOT_VERSION")
check(v.capabilities & m.MAV_PROTOCOL_CAPABILITY_MISSION_INT, "MISSION_INT capability")
check(v.capabilities & m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, "COMMAND_INT capability")
out["flight_sw_version"] = [v.flight_sw_version >> 24, (v.flight_sw_version >> 16) & 0xff, (v.flight_sw_version >> 8) & 0xff]
check(command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == m.MAV_RESULT_ACCEPTED, "REQUEST_AUTOPILOT_CAPABILITIES")
recv("AUTOPILOT_VERSION")
# HOME_POSITION on request, by COMMAND_INT too.
check(command(m.MAV_CMD_GET_HOME_POSITION, int_frame=m.MAV_FRAME_GLOBAL) == m.MAV_RESULT_ACCEPTED, "GET_HOME_POSITION as COMMAND_INT")
home = recv("HOME_POSITION")
out["home_lat_deg"] = home.latitude / 1e7

# SYS_STATUS: everything MAVSDK's health looks at is present, enabled, healthy.
s = recv("SYS_STATUS")
need = (m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL | m.MAV_SYS_STATUS_SENSOR_3D_MAG
        | m.MAV_SYS_STATUS_SENSOR_GPS | m.MAV_SYS_STATUS_PREARM_CHECK)
check(s.onboard_control_sensors_health & need == need, "SYS_STATUS health bits")
for kind in ["EXTENDED_SYS_STATE", "ATTITUDE_QUATERNION", "BATTERY_STATUS", "GPS_RAW_INT", "VFR_HUD", "ALTITUDE",
             "ESTIMATOR_STATUS", "HOME_POSITION"]:
    recv(kind)
check(recv("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND, "on the ground")

# SET_MESSAGE_INTERVAL: VFR_HUD at 1 Hz instead of 10.
check(command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_VFR_HUD, 1e6) == m.MAV_RESULT_ACCEPTED, "SET_MESSAGE_INTERVAL")
recv("VFR_HUD")
t0, n = time.time(), 0
while time.time() - t0 < 3.0:
    if link.recv_match(type="VFR_HUD", blocking=True, timeout=0.2) is not None:
        n += 1
out["vfr_hud_in_3_s_at_1_hz"] = n
check(1 <= n <= 4, f"VFR_HUD at 1 Hz ({n} in 3 s)")
check(command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e6) == m.MAV_RESULT_UNSUPPORTED, "an unknown message's interval")

# TIMESYNC and PING are answered.
link.mav.timesync_send(0, 123456789)
ts = recv("TIMESYNC", cond=lambda t: t.ts1 == 123456789 and t.tc1 != 0)
link.mav.ping_send(42, 7, 0, 0)
recv("PING", cond=lambda p: p.seq == 7 and p.target_system == 245)

# Parameters: read, set (changes the vehicle), refuse an impossible value.
link.mav.param_request_read_send(1, 1, b"MPC_LAND_SPEED", -1)
p = recv("PARAM_VALUE", cond=lambda p: p.param_id == "MPC_LAND_SPEED")
check(abs(p.param_value - 0.7) < 1e-6 and p.param_count == 14, "MPC_LAND_SPEED = 0.7 of 14")
link.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.0, m.MAV_PARAM_TYPE_REAL32)
check(abs(recv("PARAM_VALUE", cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT").param_value - 4.0) < 1e-6, "MIS_TAKEOFF_ALT set")
link.mav.param_set_send(1, 1, b"MPC_LAND_SPEED", -1.0, m.MAV_PARAM_TYPE_REAL32)
check(abs(recv("PARAM_VALUE", cond=lambda p: p.param_id == "MPC_LAND_SPEED").param_value - 0.7) < 1e-6, "a negative land speed refused")

# Refusals on the ground, disarmed.
out["refused"] = {}
out["refused"]["takeoff_disarmed"] = command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
out["refused"]["rtl_on_ground"] = command(m.MAV_CMD_NAV_RETURN_TO_LAUNCH)
out["refused"]["offboard_without_setpoints"] = command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
out["refused"]["unknown_command"] = command(m.MAV_CMD_DO_SET_SERVO, 1, 1500)
here = recv("GLOBAL_POSITION_INT")
out["refused"]["reposition_on_ground"] = command(m.MAV_CMD_DO_REPOSITION, -1, m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
                                                 math.nan, here.lat / 1e7, here.lon / 1e7, 10.0,
                                                 int_frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
check(out["refused"]["reposition_on_ground"] == m.MAV_RESULT_DENIED, "reposition on the ground denied")
check(out["refused"]["takeoff_disarmed"] == m.MAV_RESULT_DENIED, f"takeoff while disarmed denied {out}")
check(out["refused"]["rtl_on_ground"] == m.MAV_RESULT_DENIED, "RTL on the ground denied")
check(out["refused"]["offboard_without_setpoints"] == m.MAV_RESULT_DENIED, "offboard without setpoints denied")
check(out["refused"]["unknown_command"] == m.MAV_RESULT_UNSUPPORTED, "an unknown command unsupported")

# A mission with an item the vehicle cannot fly is refused whole.
link.mav.mission_count_send(1, 1, 2, m.MAV_MISSION_TYPE_MISSION)
for seq, cmd in [(0, m.MAV_CMD_NAV_TAKEOFF), (1, m.MAV_CMD_DO_SET_SERVO)]:
    recv("MISSION_REQUEST_INT", cond=lambda r: r.seq == seq)
    link.mav.mission_item_int_send(1, 1, seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0, 0, 0, 0,
                                   473977420, 85455940, 5.0, m.MAV_MISSION_TYPE_MISSION)
ack = recv("MISSION_ACK")
check(ack.type == m.MAV_MISSION_UNSUPPORTED, f"a DO_SET_SERVO item refused ({ack.type})")
out["refused"]["mission_with_do_set_servo"] = ack.type

# Take-off (MIS_TAKEOFF_ALT now 4 m) by COMMAND_INT, then a body-frame velocity
# setpoint stream and OFFBOARD (accepted now), then land; PX4 disarms after it.
check(command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED, "arm")
check(command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan,
              int_frame=m.MAV_FRAME_GLOBAL) == m.MAV_RESULT_ACCEPTED, "takeoff as COMMAND_INT")
recv("EXTENDED_SYS_STATE", 10, lambda e: e.landed_state == m.MAV_LANDED_STATE_TAKEOFF)
top = recv("LOCAL_POSITION_NED", 20, lambda p: p.z < -3.8)
out["takeoff_height_m"] = -top.z
out["refused"]["disarm_in_air"] = command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
check(out["refused"]["disarm_in_air"] == m.MAV_RESULT_DENIED, "disarm in the air denied")
# DO_REPOSITION as MAVSDK's goto_location sends it (COMMAND_INT, change-mode
# flag): 6 m north of where it took off, 6 m above home, at 2 m/s; it flies
# there in hold (AUTO.LOITER) and stays.
recv("HEARTBEAT", 10, lambda h: (h.custom_mode >> 16) & 0xff == 4 and h.custom_mode >> 24 == 3)
north = math.degrees(6.0 / 6378137.0)
check(command(m.MAV_CMD_DO_REPOSITION, 2.0, m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
              here.lat / 1e7 + north, here.lon / 1e7, 6.0,
              int_frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == m.MAV_RESULT_ACCEPTED, "reposition")
t0 = time.time()
there = recv("LOCAL_POSITION_NED", 20, lambda p: abs(p.x - 6.0) < 0.1 and abs(p.z + 6.0) < 0.1 and abs(p.vx) + abs(p.vz) < 0.1)
out["reposition_s"] = time.time() - t0
out["reposition_at_m"] = [there.x, there.y, -there.z]
check(abs(there.y) < 0.3, f"reposition straight north ({there.y:.2f} m east)")
hb = recv("HEARTBEAT")
check((hb.custom_mode >> 16) & 0xff == 4 and hb.custom_mode >> 24 == 3, "still in AUTO.LOITER after the reposition")
body_mask = 0b0000_1101_1100_0111  # velocity only
# UAV 1 faces east (UAV 2 stands 2.5 m ahead of it): 1 m/s to its right is south.
def body_forward():
    link.mav.set_position_target_local_ned_send(0, 1, 1, m.MAV_FRAME_BODY_NED, body_mask, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0)
for _ in range(5):
    body_forward()
    time.sleep(0.05)
check(command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0) == m.MAV_RESULT_ACCEPTED, "offboard with setpoints")
drain()
start = recv("LOCAL_POSITION_NED")
t0 = time.time()
while time.time() - t0 < 3.0:
    body_forward()
    time.sleep(0.05)
drain()
end = recv("LOCAL_POSITION_NED")
att = recv("ATTITUDE")
moved = end.x - start.x
out["body_right_moved_north_m"] = moved
check(moved < -1.5 and abs(end.y - start.y) < 0.5, f"flew right (south) in the body frame ({moved:.2f} m)")
# Land: two stages, then PX4's disarm after landing.
check(command(m.MAV_CMD_NAV_LAND) == m.MAV_RESULT_ACCEPTED, "land")
descent = []
drain()
t0 = time.time()
landed = False
while time.time() - t0 < 40 and not landed:
    msg = link.recv_match(type=["LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"], blocking=True, timeout=0.5)
    if msg is None:
        continue
    if msg.get_type() == "LOCAL_POSITION_NED":
        descent.append(msg.vz)
    else:
        landed = msg.landed_state == m.MAV_LANDED_STATE_ON_GROUND
check(landed, "landed")
out["landing_max_descent_mps"] = max(descent)
check(max(descent) < 1.6, f"landing no faster than MPC_Z_VEL_MAX_DN ({max(descent):.2f} m/s)")
recv("HEARTBEAT", 6, lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
out["disarmed_after_landing"] = True
print(json.dumps(out))
