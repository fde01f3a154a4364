"""What the MAVSDK 4 clients share: the connection and the wait for an
autopilot, as MAVSDK 4's examples make them (a ground station on PX4 SITL's
offboard port; the port is the test's)."""

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk


async def first_autopilot(port):
    """The first connected system with an autopilot on udpin://0.0.0.0:PORT, and
    the Mavsdk instance that holds the connection (keep it alive)."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://0.0.0.0:{port}")
    async for _ in mavsdk.on_new_system():
        for system in await mavsdk.get_systems():
            if await system.has_autopilot() and await system.is_connected():
                return mavsdk, system
    return mavsdk, None
