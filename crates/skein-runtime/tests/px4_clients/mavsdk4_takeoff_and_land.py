#!/usr/bin/env python3
"""The calls of MAVSDK 4's published asyncio example takeoff_and_land.py
(github.com/mavlink/MAVSDK, py/mavsdk/examples/asyncio), in their order, on
the `mavsdk` 4 package (the native binding): connect with PX4 SITL's
connection string (the port is ours), wait for a connected autopilot, read the
take-off and RTL altitudes, arm, take off, fly 2 s, land. Written for Skein's
tests; prints one JSON line. Usage: mavsdk4_takeoff_and_land.py PORT."""

import asyncio
import json
import sys

from mavsdk.asyncio.plugins.action import ActionAsync

from mavsdk4_connect import first_autopilot

PORT = sys.argv[1] if len(sys.argv) > 1 else "14540"


async def main():
    _mavsdk, drone = await first_autopilot(PORT)
    if drone is None:
        print("no autopilot")
        return 1
    action = ActionAsync(drone)
    report = {
        "takeoff_altitude_m": await action.get_takeoff_altitude(),
        "rtl_altitude_m": await action.get_return_to_launch_altitude(),
    }
    await action.arm()
    await action.takeoff()
    await asyncio.sleep(2)
    await action.land()
    report["completed"] = True
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
