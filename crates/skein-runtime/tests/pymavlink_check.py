"""pymavlink against Skein's simulated vehicles (`skein-runtime serve`): see every
vehicle's heartbeat and telemetry, then take vehicle 1 over in OFFBOARD and fly it
north with velocity setpoints. Usage: pymavlink_check.py BASE_PORT COUNT.
Prints one JSON line."""

import json
import sys
import time

from pymavlink import mavutil

base, count = int(sys.argv[1]), int(sys.argv[2])
links = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{base + i}", source_system=255)
         for i in range(count)]


def drain(link):
    """Drops what queued up while we were not reading: the next message is fresh."""
    while link.recv_match(blocking=False) is not None:
        pass


def wait(link, kind, timeout=20.0, condition=lambda m: True, fresh=True):
    """The next `kind` message meeting `condition`. `fresh` drops what queued up
    first; a reply to something just sent must not be dropped (fresh=False, with
    a drain before sending)."""
    if fresh:
        drain(link)
    end = time.time() + timeout
    while time.time() < end:
        link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = link.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and condition(m):
            return m
    raise SystemExit(f"no {kind} from port {link.address}")


systems, vehicles = [], []
for link in links:
    hb = wait(link, "HEARTBEAT")
    systems.append(link.target_system)
    # Airborne under its scenario controller (the formation takes off).
    pos = wait(link, "GLOBAL_POSITION_INT", 30.0, lambda m: m.relative_alt > 3000)
    status = wait(link, "SYS_STATUS")
    wait(link, "ATTITUDE")
    vehicles.append({
        "system": link.target_system,
        "autopilot": "PX4" if hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 else str(hb.autopilot),
        "battery_remaining": status.battery_remaining,
        "relative_alt_m": pos.relative_alt / 1000.0,
    })

# Vehicle 2, which has had no setpoint: OFFBOARD is refused, as PX4 refuses it.
w = links[1]
drain(w)
w.mav.command_long_send(w.target_system, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)
refused = wait(w, "COMMAND_ACK", fresh=False)

# Vehicle 1: OFFBOARD (PX4 wants setpoints first), then 1 m/s north for 4 s,
# from a steady hover: taken over in the middle of its scenario's hard climb,
# the velocity loop spends its first seconds on the climb's transient.
v = links[0]
wait(v, "LOCAL_POSITION_NED", 30.0,
     lambda m: abs(m.vz) < 0.3 and abs(m.vx) < 0.5 and abs(m.vy) < 0.5 and m.z < -5.0)
start = wait(v, "LOCAL_POSITION_NED")
mask = 0b1101_1100_0111  # ignore position, acceleration, yaw, yaw rate (not FORCE_SET)
def setpoint():
    v.mav.set_position_target_local_ned_send(0, v.target_system, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED,
                                             mask, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
for _ in range(5):
    setpoint()
    time.sleep(0.05)
drain(v)
v.mav.command_long_send(v.target_system, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)
# The ACK may be back before we read again: do not drain it away.
ack = wait(v, "COMMAND_ACK", fresh=False)
def mode(hb):
    main, sub = (hb.custom_mode >> 16) & 0xFF, hb.custom_mode >> 24
    return {(6, 0): "OFFBOARD", (4, 3): "LOITER", (4, 4): "MISSION", (4, 6): "LAND"}.get((main, sub), str(hb.custom_mode))


end = time.time() + 4.0
modes_seen = set()
while time.time() < end:
    setpoint()
    hb = v.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
    if hb is not None:
        modes_seen.add(mode(hb))
now = wait(v, "LOCAL_POSITION_NED")
# Setpoints stopped: the vehicle falls back to hold (LOITER) by itself.
time.sleep(1.0)
after = wait(v, "HEARTBEAT")
print(json.dumps({
    "systems": systems,
    "vehicles": vehicles,
    "ack": ack.result,
    "ack_without_setpoints": refused.result,
    "moved_north_m": now.x - start.x,
    "modes_while_streaming": sorted(modes_seen),
    "mode_after_stop": mode(after),
}))
