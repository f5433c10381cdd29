"""MAVSDK-Python's manual_control plugin flies Position mode by sticks over UDP: take-off on
the throttle, a box on the pitch/roll stick, landing on the throttle.

Sticks are streamed at 20 Hz (wall) from a task; each leg holds its stick until the vehicle
has gone the leg's distance, and checks on the way that it goes where the stick says: the
along-track speed reaches MPC_VEL_MANUAL * expo_deadzone(stick) (docs/MAVLINK.md), the
cross-track offset stays under 1.5 m. Positions are the vehicle's own (telemetry), so the
checks do not depend on wall-clock pacing.
"""

import asyncio
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # mavsdk<4 announces its rename
    from mavsdk import System

from fc.manual import expo_deadzone
from tests.emulator_process import free_udp_port
from tests.integration.test_mavsdk import first

STICK = 0.6
LEG_M = 10.0
ALT_M = 5.0


@pytest.mark.parametrize("emulator", ["quat", "lqr"], indirect=True)
def test_position_mode_takeoff_box_and_land_by_mavsdk_sticks(emulator):
    async def run():
        drone = System(port=free_udp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{emulator.ports[0]}")
        await first(drone.core.connection_state(), lambda s: s.is_connected)
        await first(drone.telemetry.health(),
                    lambda h: h.is_global_position_ok and h.is_home_position_ok)
        sticks = [0.0, 0.0, 0.5, 0.0]

        async def stream():
            while True:
                await drone.manual_control.set_manual_control_input(*sticks)
                await asyncio.sleep(0.05)

        sender = asyncio.ensure_future(stream())
        try:
            await asyncio.sleep(0.5)
            await drone.manual_control.start_position_control()
            mode = await first(drone.telemetry.flight_mode(), lambda m: str(m) == "POSCTL")
            assert mode is not None
            await drone.action.arm()
            sticks[2] = 1.0  # full throttle: climb
            await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > ALT_M)
            sticks[2] = 0.5
            await first(drone.telemetry.velocity_ned(), lambda v: abs(v.down_m_s) < 0.1)
            p0 = (await first(drone.telemetry.position_velocity_ned())).position
            v_expect = 10.0 * expo_deadzone(STICK, 0.6, 0.1)  # PX4 defaults
            n0, e0 = p0.north_m, p0.east_m
            # heading 0 (north): +x north, +y east
            for (x, y), (dn, de) in (((STICK, 0), (1, 0)), ((0, STICK), (0, 1)),
                                     ((-STICK, 0), (-1, 0)), ((0, -STICK), (0, -1))):
                sticks[0], sticks[1] = x, y
                start = (await first(drone.telemetry.position_velocity_ned())).position
                top_speed = 0.0
                async for pv in drone.telemetry.position_velocity_ned():
                    along = (pv.position.north_m - start.north_m) * dn + \
                        (pv.position.east_m - start.east_m) * de
                    cross = (pv.position.north_m - start.north_m) * de - \
                        (pv.position.east_m - start.east_m) * dn
                    assert abs(cross) < 1.5, (x, y, cross)
                    assert abs(pv.position.down_m - p0.down_m) < 1.0  # altitude held
                    top_speed = max(top_speed, pv.velocity.north_m_s * dn +
                                    pv.velocity.east_m_s * de)
                    if along >= LEG_M:
                        break
                assert top_speed == pytest.approx(v_expect, abs=0.4)
                sticks[0], sticks[1] = 0.0, 0.0
                await first(drone.telemetry.velocity_ned(),
                            lambda v: abs(v.north_m_s) < 0.1 and abs(v.east_m_s) < 0.1)
            end = (await first(drone.telemetry.position_velocity_ned())).position
            # the box closes: 4 legs of LEG_M plus their braking distance each
            assert abs(end.north_m - n0) < 3.0 and abs(end.east_m - e0) < 3.0
            assert abs(end.down_m - p0.down_m) < 1.0  # altitude held through the box
            sticks[2] = 0.0  # throttle down: land, auto-disarm
            await first(drone.telemetry.armed(), lambda armed: not armed)
            pos = await first(drone.telemetry.position())
            assert abs(pos.relative_altitude_m) < 0.1
        finally:
            sender.cancel()
    asyncio.run(run())
