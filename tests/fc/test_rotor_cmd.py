"""Offboard rotor commands (FlightController.set_rotor_command): applied as they are only
in OFFBOARD and armed, flagged by ``direct_rotor_cmd``, handed back to the laws by the
next Setpoint within the same position tick, cleared on disarm."""

import numpy as np
import pytest

from fc import modes
from fc.control.setpoint import Setpoint
from fc.modes import Result
from fc.runner import Simulation


def hovering_sim():
    holder = {}
    sim = Simulation("x500", "quat", wall_clock=lambda: holder["sim"].time_s)
    holder["sim"] = sim
    fc = sim.fc
    assert fc.cmd_takeoff()[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    sim.run(until=lambda: fc.px4_mode == modes.HOLD and sim.time_s > 1.0)
    sim.run(2.0)
    return sim, fc


def test_rotor_commands_fly_only_in_offboard_and_hand_back_to_the_laws():
    sim, fc = hovering_sim()
    af = fc.airframe
    frac = af.hover_rotor_speed_rad_s / af.rotor_speed_max_rad_s
    assert fc.set_rotor_command([frac] * 4) == (True, "")
    sim.run(0.05)
    assert fc.direct_rotor_cmd is None and fc.controller_active  # Hold: the laws fly
    assert fc.cmd_set_mode(*modes.OFFBOARD)[0] == Result.ACCEPTED
    for _ in range(20):
        assert fc.set_rotor_command([frac] * 4)[0]
        sim.run(0.05)
    assert fc.direct_rotor_cmd is not None and not fc.controller_active
    np.testing.assert_allclose(fc.rotor_cmd_rad_s, af.hover_rotor_speed_rad_s)
    np.testing.assert_allclose(fc.actuator_outputs(), frac)
    pos = fc.pos_ned_m.copy()
    assert fc.set_position_target(Setpoint(pos_ned_m=pos, yaw_rad=0.0))[0]
    sim.run(1.0 / fc.params["FC_POS_RATE"])  # one position tick: the laws fly again
    assert fc.direct_rotor_cmd is None and fc.controller_active
    for _ in range(40):
        assert fc.set_position_target(Setpoint(pos_ned_m=pos, yaw_rad=0.0))[0]
        sim.run(0.05)
    assert np.linalg.norm(fc.pos_ned_m - pos) < 0.3
    assert fc.set_rotor_command([frac] * 4)[0]
    sim.run(0.05)
    assert fc.direct_rotor_cmd is not None
    assert fc.cmd_arm(False, force=True)[0] == Result.ACCEPTED
    assert fc.direct_rotor_cmd is None
    sim.run(0.01)
    assert not fc.rotor_cmd_rad_s.any()


@pytest.mark.parametrize("cmd, normalized, word", [
    ([0.5] * 3, True, "4 finite"), ([0.5, 0.5, 0.5, -0.1], True, "0..1"),
    ([0.5, 0.5, 0.5, np.inf], True, "finite"), ([0.0, 0.0, 0.0, 1e4], False, "rad/s")])
def test_bad_rotor_commands_are_refused_and_change_nothing(cmd, normalized, word):
    sim = Simulation("x500", "quat")
    fc = sim.fc
    ok, why = fc.set_rotor_command(cmd, normalized=normalized)
    assert not ok and word in why and fc.offboard_rotor_cmd is None
