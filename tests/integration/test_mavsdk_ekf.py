"""MAVSDK-Python against the emulator flying on the EKF (FC_EST_TYPE = 1): the health
plugin reads the SYS_STATUS bits (global position ok, armable) once the estimate has
converged, and the vehicle takes off and lands on its estimate."""

import asyncio
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)  # mavsdk<4 announces its rename
    from mavsdk import System

from fc.params import ParamStore, build_specs
from sim.airframe import load_airframe
from tests.emulator_process import EmulatorProcess, free_udp_port
from tests.integration.test_mavsdk import first


@pytest.fixture
def ekf_emulator(tmp_path):
    params = ParamStore(build_specs(load_airframe("x500")))
    params.set("FC_EST_TYPE", 1)
    (tmp_path / "data").mkdir()
    params.save(tmp_path / "data" / "params.json")
    emu = EmulatorProcess(tmp_path, [free_udp_port()])
    yield emu
    rc = emu.stop()
    assert rc == 0, emu.output[-2000:]


def test_mavsdk_health_and_flight_on_the_ekf(ekf_emulator):
    async def run():
        drone = System(port=free_udp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{ekf_emulator.ports[0]}")
        await first(drone.core.connection_state(), lambda s: s.is_connected)
        health = await first(drone.telemetry.health(),
                             lambda h: h.is_global_position_ok and h.is_armable)
        assert health.is_local_position_ok and health.is_gyrometer_calibration_ok
        assert (await drone.param.get_param_int("FC_EST_TYPE")) == 1
        gps = await first(drone.telemetry.gps_info())
        assert gps.num_satellites == 10
        await drone.action.set_takeoff_altitude(3.0)
        await drone.action.arm()
        await drone.action.takeoff()
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.7)
        await drone.action.land()
        await first(drone.telemetry.armed(), lambda armed: not armed)
    asyncio.run(run())
