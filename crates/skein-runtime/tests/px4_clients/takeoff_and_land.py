#!/usr/bin/env python3
# Re-typed from MAVSDK-Python's examples/takeoff_and_land.py (BSD-3-Clause, see
# LICENSE-MAVSDK-Python): import and connection string changed, nothing else.

import asyncio
import sys
from mavsdk_grpc import System

PORT = sys.argv[1] if len(sys.argv) > 1 else "14540"


async def run():

    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:" + PORT)

    status_text_task = asyncio.ensure_future(print_status_text(drone))

    print("Waiting for drone to connect...")
    async for state in drone.core.connection_state():
        if state.is_connected:
            print(f"-- Connected to drone!")
            break

    print("Waiting for drone to have a global position estimate...")
    async for health in drone.telemetry.health():
        if health.is_global_position_ok and health.is_home_position_ok:
            print("-- Global position estimate OK")
            break

    print("-- Arming")
    await drone.action.arm()

    print("-- Taking off")
    await drone.action.takeoff()

    await asyncio.sleep(10)

    print("-- Landing")
    await drone.action.land()

    status_text_task.cancel()


async def print_status_text(drone):
    try:
        async for status_text in drone.telemetry.status_text():
            print(f"Status: {status_text.type}: {status_text.text}")
    except asyncio.CancelledError:
        return


if __name__ == "__main__":
    # Run the asyncio loop
    asyncio.run(run())
