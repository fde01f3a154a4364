#!/usr/bin/env python3
"""The calls of MAVSDK 4's published asyncio example mission.py
(github.com/mavlink/MAVSDK, py/mavsdk/examples/asyncio), in their order, on
the `mavsdk` 4 package (the native binding): wait for a connected autopilot
and for every health check, upload its six waypoints (with their speeds,
fly-through flags, gimbal angles and camera actions), arm, start, pause once
progress reaches item 2, wait 5 s, continue, wait for the mission to finish,
return to launch, wait for the disarm. Written for Skein's tests; prints one
JSON line. Usage: mavsdk4_mission.py PORT."""

import asyncio
import json
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from mavsdk4_connect import first_autopilot

PORT = sys.argv[1] if len(sys.argv) > 1 else "14540"
CAMERA = MissionItem.CameraAction

# The example's waypoints: latitude, longitude [deg], speed [m/s], fly through,
# gimbal pitch and yaw [deg], camera action; all 10 m above home.
WAYPOINTS = [
    (47.398170327054473, 8.5456490218639658, 5.0, False, 20.0, 60.0, CAMERA.NONE),
    (47.398241338125118, 8.5455360114574432, 2.0, True, 0.0, -60.0, CAMERA.TAKE_PHOTO),
    (47.398139363821485, 8.5453846156597137, 5.0, True, -45.0, 0.0, CAMERA.START_VIDEO),
    (47.398058617228855, 8.5454618036746979, 2.0, False, -90.0, 30.0, CAMERA.STOP_VIDEO),
    (47.398100366082858, 8.5456969141960144, 5.0, False, -45.0, -30.0, CAMERA.START_PHOTO_INTERVAL),
    (47.398001890458097, 8.5455576181411743, 5.0, False, 0.0, 0.0, CAMERA.STOP_PHOTO_INTERVAL),
]


def item(lat, lon, speed, fly_through, pitch, yaw, camera):
    i = MissionItem()
    i.latitude_deg, i.longitude_deg, i.relative_altitude_m = lat, lon, 10.0
    i.speed_m_s, i.is_fly_through = speed, fly_through
    i.gimbal_pitch_deg, i.gimbal_yaw_deg, i.camera_action = pitch, yaw, camera
    i.loiter_time_s, i.camera_photo_interval_s = 0.0, 1.0
    i.acceptance_radius_m, i.yaw_deg, i.camera_photo_distance_m = 1.0, 0.0, 0.0
    i.vehicle_action = MissionItem.VehicleAction.NONE
    return i


async def main():
    _mavsdk, drone = await first_autopilot(PORT)
    action, mission, telemetry = ActionAsync(drone), MissionAsync(drone), TelemetryAsync(drone)
    while True:
        h = await telemetry.health()
        if (h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
                and h.is_magnetometer_calibration_ok and h.is_local_position_ok
                and h.is_global_position_ok and h.is_home_position_ok):
            break
        await asyncio.sleep(1)
    await mission.upload_mission(MissionPlan([item(*w) for w in WAYPOINTS]))
    await action.arm()

    reached_two = asyncio.Event()
    progress_seen = []

    async def watch():
        async for p in mission.subscribe_mission_progress():
            progress_seen.append(p.current)
            if p.current >= 2:
                reached_two.set()
                return

    watcher = asyncio.create_task(watch())
    await mission.start_mission()
    await reached_two.wait()
    await mission.pause_mission()
    await asyncio.sleep(5)
    await mission.start_mission()
    watcher.cancel()
    try:
        await watcher
    except asyncio.CancelledError:
        pass
    while not await mission.is_mission_finished():
        await asyncio.sleep(1)
    await action.return_to_launch()
    await asyncio.sleep(2)
    while await telemetry.armed():
        await asyncio.sleep(1)
    print(json.dumps({"progress_seen": progress_seen, "completed": True}))
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
