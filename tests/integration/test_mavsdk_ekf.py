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
def ekf_emulator(tmp_path, request):
    """The emulator on the EKF; ``indirect`` parameters: more {name: value} to boot with."""
    params = ParamStore(build_specs(load_airframe("x500")))
    params.set("FC_EST_TYPE", 1)
    for name, value in getattr(request, "param", {}).items():
        params.set(name, value)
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


def test_mavsdk_failure_plugin_sees_failure_injection_disabled(ekf_emulator):
    """SYS_FAILURE_EN = 0 (PX4's default): MAVSDK reads it and refuses (DISABLED), or the
    vehicle does (DENIED, with its STATUSTEXT)."""
    from mavsdk.failure import FailureError, FailureResult, FailureType, FailureUnit

    async def run():
        drone = System(port=free_udp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{ekf_emulator.ports[0]}")
        await first(drone.telemetry.health(), lambda h: h.is_armable)
        with pytest.raises(FailureError) as exc:
            await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        assert exc.value._result.result in (FailureResult.Result.DENIED,
                                            FailureResult.Result.DISABLED)
    asyncio.run(run())


@pytest.mark.parametrize("ekf_emulator", [{"SYS_FAILURE_EN": 1}], indirect=True)
def test_mavsdk_failure_plugin_drives_failure_injection(ekf_emulator):
    """Unsupported units refused; GPS off in flight -> the health plugin loses global
    position, the vehicle lands (GPS-loss failsafe) and disarms."""
    from mavsdk.failure import FailureError, FailureResult, FailureType, FailureUnit

    async def run():
        drone = System(port=free_udp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{ekf_emulator.ports[0]}")
        await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and
                    h.is_armable)
        with pytest.raises(FailureError) as exc:
            await drone.failure.inject(FailureUnit.SENSOR_OPTICAL_FLOW, FailureType.OFF, 0)
        assert exc.value._result.result == FailureResult.Result.UNSUPPORTED
        await drone.action.set_takeoff_altitude(3.0)
        await drone.action.arm()
        await drone.action.takeoff()
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.7)
        await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        await first(drone.telemetry.health(), lambda h: not h.is_global_position_ok)
        await first(drone.telemetry.flight_mode(), lambda m: m.name == "LAND")
        await first(drone.telemetry.armed(), lambda armed: not armed)
    asyncio.run(run())
