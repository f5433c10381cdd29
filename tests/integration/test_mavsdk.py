"""MAVSDK-Python (from PyPI, with its bundled mavsdk_server) flies the real emulator."""

import asyncio
import math
import socket
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # mavsdk<4 announces its rename
    from mavsdk import System
    from mavsdk.mission import MissionItem, MissionPlan
    from mavsdk.offboard import AttitudeRate, PositionNedYaw

from tests.emulator_process import free_udp_port

BOTH = pytest.mark.parametrize("emulator", ["quat", "lqr"], indirect=True)
TIMEOUT_S = 60


async def first(stream, predicate=lambda _v: True, timeout=TIMEOUT_S):
    async def scan():
        async for value in stream:
            if predicate(value):
                return value
    return await asyncio.wait_for(scan(), timeout)


async def connect(emulator) -> System:
    drone = System(port=free_udp_port())  # mavsdk_server's gRPC port, free per test
    await drone.connect(system_address=f"udpin://127.0.0.1:{emulator.ports[0]}")
    await first(drone.core.connection_state(), lambda s: s.is_connected)
    health = await first(drone.telemetry.health(),
                         lambda h: h.is_global_position_ok and h.is_home_position_ok)
    assert health.is_armable and health.is_local_position_ok
    return drone


async def take_off(drone, alt_m):
    await drone.action.set_takeoff_altitude(alt_m)
    assert await drone.action.get_takeoff_altitude() == pytest.approx(alt_m)
    await drone.action.arm()
    await drone.action.takeoff()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > alt_m - 0.2)


@BOTH
def test_connect_arm_takeoff_and_land(emulator):
    async def run():
        drone = await connect(emulator)
        await take_off(drone, 4.0)
        assert await first(drone.telemetry.in_air())
        await drone.action.land()
        await first(drone.telemetry.armed(), lambda armed: not armed)  # auto-disarm
        pos = await first(drone.telemetry.position())
        assert abs(pos.relative_altitude_m) < 0.1
    asyncio.run(run())


def plan_square(lat0, lon0):
    # ~15 m square at 8 m, 4 m/s; MAVSDK turns each into NAV_WAYPOINT + DO_CHANGE_SPEED
    d_lat, d_lon = 15 / 111_320, 15 / (111_320 * math.cos(math.radians(lat0)))
    corners = [(lat0 + d_lat, lon0), (lat0 + d_lat, lon0 + d_lon), (lat0, lon0 + d_lon),
               (lat0, lon0)]
    items = [MissionItem(lat, lon, 8.0, 4.0, True, math.nan, math.nan,
                         MissionItem.CameraAction.NONE, math.nan, math.nan, 1.0, math.nan,
                         math.nan, MissionItem.VehicleAction.NONE) for lat, lon in corners]
    return MissionPlan(items)


@BOTH
def test_mission_upload_download_start_finish_and_rtl(emulator):
    async def run():
        drone = await connect(emulator)
        home = await first(drone.telemetry.home())
        plan = plan_square(home.latitude_deg, home.longitude_deg)
        await drone.mission.set_return_to_launch_after_mission(False)
        await drone.param.set_param_float("RTL_RETURN_ALT", 10.0)  # PX4's 60 m: a long climb
        await drone.mission.upload_mission(plan)
        back = await drone.mission.download_mission()
        assert len(back.mission_items) == 4
        for a, b in zip(back.mission_items, plan.mission_items, strict=True):
            assert a.latitude_deg == pytest.approx(b.latitude_deg, abs=1e-7)
            assert a.longitude_deg == pytest.approx(b.longitude_deg, abs=1e-7)
            assert a.relative_altitude_m == pytest.approx(8.0)
            assert a.speed_m_s == pytest.approx(4.0)
        await drone.action.arm()
        await drone.mission.start_mission()
        progress = await first(drone.mission.mission_progress(), lambda p: p.current == p.total)
        assert progress.total == 4
        assert await asyncio.wait_for(drone.mission.is_mission_finished(), 5)
        await drone.action.return_to_launch()
        await first(drone.telemetry.armed(), lambda armed: not armed, timeout=90)
        pos = await first(drone.telemetry.position())
        assert abs(pos.latitude_deg - home.latitude_deg) < 1e-5
        assert abs(pos.longitude_deg - home.longitude_deg) < 1e-5
    asyncio.run(run())


@BOTH
def test_offboard_position_setpoints(emulator):
    async def run():
        drone = await connect(emulator)
        await take_off(drone, 3.0)
        await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await drone.offboard.start()
        await drone.offboard.set_position_ned(PositionNedYaw(4.0, -2.0, -5.0, 90.0))
        pv = await first(drone.telemetry.position_velocity_ned(),
                         lambda p: abs(p.position.north_m - 4.0) < 0.1
                         and abs(p.position.east_m + 2.0) < 0.1
                         and abs(p.position.down_m + 5.0) < 0.1)
        assert pv is not None
        heading = await first(drone.telemetry.heading())
        assert heading.heading_deg == pytest.approx(90.0, abs=2.0)
        await drone.offboard.stop()
        mode = await first(drone.telemetry.flight_mode())
        assert str(mode) == "HOLD"
        await drone.action.land()
        await first(drone.telemetry.armed(), lambda armed: not armed)
    asyncio.run(run())


@BOTH
def test_offboard_attitude_rate_setpoints(emulator):
    """MAVSDK's set_attitude_rate (SET_ATTITUDE_TARGET, attitude ignored) flies the law's
    rate loop: a 40 deg/s yaw rate at hover thrust turns at 40 deg/s (the law's first-order
    rate loop settled: within 10 %), level at hover thrust, the height within 0.5 m (what
    starting at 5 cm/s of vertical speed leaves over the 2 s)."""
    from sim.airframe import load_airframe  # noqa: PLC0415

    af = load_airframe("x500")
    hover = af.mass_kg * af.gravity_m_s2 / af.max_thrust_n
    async def run():
        drone = await connect(emulator)
        await take_off(drone, 3.0)
        # Hold stops the takeoff's climb first: rate mode has no height loop
        await first(drone.telemetry.position_velocity_ned(),
                    lambda p: abs(p.velocity.down_m_s) < 0.05)
        alt0 = (await first(drone.telemetry.position())).relative_altitude_m
        await drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, hover))
        await drone.offboard.start()
        await drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 40.0, hover))
        await asyncio.sleep(1.5)  # ten time constants of the yaw rate loop
        rates = []
        for _ in range(5):
            w = await first(drone.telemetry.attitude_angular_velocity_body())
            rates.append(math.degrees(w.yaw_rad_s))
            await asyncio.sleep(0.1)
        assert sum(rates) / len(rates) == pytest.approx(40.0, rel=0.1)
        pos = await first(drone.telemetry.position())
        assert pos.relative_altitude_m == pytest.approx(alt0, abs=0.5)
        await drone.offboard.stop()
        mode = await first(drone.telemetry.flight_mode())
        assert str(mode) == "HOLD"
    asyncio.run(run())


def offset(lat0, lon0, north_m, east_m):
    return (lat0 + north_m / 111_320, lon0 + east_m / (111_320 * math.cos(math.radians(lat0))))


@pytest.mark.parametrize("emulator", ["quat"], indirect=True)
def test_geofence_and_rally_a_mission_across_the_fence_returns_to_a_rally_point(emulator):
    """MAVSDK's geofence plugin uploads a 60 m inclusion square and an exclusion circle,
    mission_raw two rally points; a mission that leaves the square breaches it, GF_ACTION 3
    (Return) flies to the closer rally point and lands there."""
    from mavsdk.geofence import Circle, FenceType, GeofenceData, Point, Polygon  # noqa: PLC0415
    from mavsdk.mission_raw import MissionItem as RawItem  # noqa: PLC0415

    async def run():
        drone = await connect(emulator)
        home = await first(drone.telemetry.home())
        lat0, lon0 = home.latitude_deg, home.longitude_deg
        square = [Point(*offset(lat0, lon0, n, e))
                  for n, e in ((-30, -30), (30, -30), (30, 30), (-30, 30))]
        hole = Circle(Point(*offset(lat0, lon0, -20, -20)), 5.0, FenceType.EXCLUSION)
        await drone.geofence.upload_geofence(
            GeofenceData([Polygon(square, FenceType.INCLUSION)], [hole]))
        back = await drone.geofence.download_geofence()
        assert len(back.polygons) == 1 and len(back.polygons[0].points) == 4
        assert back.polygons[0].fence_type == FenceType.INCLUSION
        assert back.circles[0].radius == pytest.approx(5.0)
        assert back.polygons[0].points[2].latitude_deg == pytest.approx(square[2].latitude_deg,
                                                                        abs=1e-7)
        rally = [offset(lat0, lon0, 20, 10), offset(lat0, lon0, -25, 0)]
        await drone.mission_raw.upload_rally_points([
            RawItem(i, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
                    10.0, 2) for i, (lat, lon) in enumerate(rally)])
        assert len(await drone.mission_raw.download_rallypoints()) == 2
        await drone.param.set_param_int("GF_ACTION", 3)
        await drone.param.set_param_float("RTL_RETURN_ALT", 10.0)
        items = [MissionItem(*offset(lat0, lon0, n, 0), 8.0, 5.0, True, math.nan, math.nan,
                             MissionItem.CameraAction.NONE, math.nan, math.nan, 1.0, math.nan,
                             math.nan, MissionItem.VehicleAction.NONE) for n in (10, 60)]
        await drone.mission.set_return_to_launch_after_mission(False)
        await drone.mission.upload_mission(MissionPlan(items))
        texts = []

        async def collect():
            async for t in drone.telemetry.status_text():
                texts.append(t.text)
        collector = asyncio.ensure_future(collect())
        await drone.action.arm()
        await drone.mission.start_mission()
        await first(drone.telemetry.flight_mode(), lambda m: m.name == "RETURN_TO_LAUNCH")
        pos = await first(drone.telemetry.position_velocity_ned())
        assert 29.0 < pos.position.north_m < 34.0  # caught at the fence, not at 60 m
        await first(drone.telemetry.armed(), lambda armed: not armed, timeout=90)
        pos = await first(drone.telemetry.position_velocity_ned())
        assert math.hypot(pos.position.north_m - 20, pos.position.east_m - 10) < 1.0
        collector.cancel()
        assert any("geofence" in t.lower() for t in texts), texts
    asyncio.run(run())


def test_mavsdk_rate_change_leaves_another_ground_station_alone(tmp_path):
    """Two links (two outputs): MAVSDK sets GLOBAL_POSITION_INT to 1 Hz on its own; a
    pymavlink ground station on the other link still gets the default 10 Hz (intervals in
    the vehicle's time_boot_ms, exact)."""
    from pymavlink import mavutil  # noqa: PLC0415

    from tests.emulator_process import EmulatorProcess  # noqa: PLC0415

    mavsdk_port, gcs_port = free_udp_port(), free_udp_port()
    emu = EmulatorProcess(tmp_path, [mavsdk_port, gcs_port])
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255,
                                     source_component=190)
    # the vehicle's messages queue in this socket from boot until the reads below, which
    # begin after MAVSDK has connected (~1.2 s of wall, ~5 s simulated at 4x): room for
    # them (Linux's default 208 KiB holds ~4 simulated s of the default streams)
    gcs.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)

    def gcs_positions(duration_s):
        import time  # noqa: PLC0415
        end, stamps = time.monotonic() + duration_s, []
        while time.monotonic() < end:
            m = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
            if m is not None:
                stamps.append(m.time_boot_ms)
        return stamps

    async def run():
        class Emu:  # what connect() reads
            ports = [mavsdk_port]
        drone = await connect(Emu)
        await drone.telemetry.set_rate_position(1.0)
        stamps = [t for t in await asyncio.to_thread(gcs_positions, 2.0) if t >= 100]
        gaps = {b - a for a, b in zip(stamps, stamps[1:], strict=False)}  # after boot
        assert gaps == {100} and len(stamps) >= 5, stamps  # 10 Hz, untouched
        mine = []

        async def count():
            async for p in drone.telemetry.position():
                mine.append(p)
        task = asyncio.ensure_future(count())
        await asyncio.sleep(3.5)  # the emulator runs at 4x real time: 14 simulated s
        task.cancel()
        # MAVSDK's position() follows GLOBAL_POSITION_INT: at 1 Hz of simulated time
        assert 8 <= len(mine) <= 20, len(mine)

    try:
        asyncio.run(run())
    finally:
        gcs.close()
        assert emu.stop() == 0, emu.output[-2000:]
