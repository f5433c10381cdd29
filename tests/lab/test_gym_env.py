"""The Gymnasium environments: the checker passes, ids are registered, seeds are honoured,
the vector API works, and the physics is the emulator's (a hover action holds)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fc.lab.gym_env  # noqa: F401 - registers the ids
from fc import modes
from fc.lab.gym_env import ACTION_SIZE, CRASH_PENALTY, QuadrotorEnv
from sim.layout import STATE_SLICES as S


@pytest.mark.parametrize("env_id, action", [("quadfc/Hover-v0", "attitude"),
                                            ("quadfc/Hover-v0", "rates"),
                                            ("quadfc/Hover-v0", "rotors"),
                                            ("quadfc/Track-v0", "position")])
def test_check_env_passes(env_id, action):
    env = gym.make(env_id, action=action, episode_s=1.0)
    check_env(env.unwrapped, skip_render_check=True)


def test_make_by_module_path():
    env = gym.make("fc.lab.gym_env:quadfc/Hover-v0", episode_s=0.2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13,) and obs.dtype == np.float32


def test_seeds_make_episodes_repeatable():
    disturbances = {"params": {"SIM_WIND_SPD": 3.0, "SIM_WIND_TURB": 2.0}}

    def episode(seed):
        env = QuadrotorEnv(action="position", episode_s=1.0, disturbances=disturbances)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(10):
            obs, *_ = env.step(np.zeros(3, np.float32))
            out.append(obs)
        return np.array(out)

    assert np.array_equal(episode(4), episode(4))
    assert not np.array_equal(episode(4), episode(5))


def test_position_action_zero_flies_to_the_target():
    env = QuadrotorEnv(action="position", episode_s=6.0)
    obs, _ = env.reset(seed=1)
    assert 0.0 < np.linalg.norm(obs[0:3]) <= 0.5 * 3 ** 0.5
    ret, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        ret += r
        done = terminated or truncated
    assert truncated and not terminated and info["time_s"] == pytest.approx(6.0)
    assert np.linalg.norm(obs[0:3]) < 0.05  # the law held the point
    assert -6.0 * 1.0 < ret < 0.0


def test_attitude_action_hover_thrust_holds_and_zero_thrust_falls():
    env = QuadrotorEnv(action="attitude", episode_s=2.0, start_spread_m=0.0)
    env.reset(seed=0)
    af = env.airframe
    hover = 2.0 * af.mass_kg * af.gravity_m_s2 / af.max_thrust_n - 1.0
    for _ in range(50):  # 1 s level at hover thrust: stays within a few cm
        obs, r, terminated, *_ = env.step(np.array([0, 0, 0, hover], np.float32))
    assert not terminated and np.linalg.norm(obs[0:3]) < 0.1
    env.reset(seed=0)
    for _ in range(100):  # no thrust: free fall from 3 m hits the ground in ~0.8 s
        obs, r, terminated, truncated, info = env.step(np.array([0, 0, 0, -1], np.float32))
        if terminated:
            break
    assert terminated and r == -CRASH_PENALTY and info["terminated_because"] == \
        "touched the ground"
    assert 0.7 < info["time_s"] < 1.2


def test_rates_action_flies_the_body_rate_and_hover_thrust_holds():
    env = QuadrotorEnv(action="rates", episode_s=2.0, start_spread_m=0.0)
    env.reset(seed=0)
    af = env.airframe
    hover = 2.0 * af.mass_kg * af.gravity_m_s2 / af.max_thrust_n - 1.0
    for _ in range(25):  # 0.5 s of zero rates at hover thrust: level, in place
        obs, r, terminated, *_ = env.step(np.array([0, 0, 0, hover], np.float32))
    assert not terminated and np.linalg.norm(obs[0:3]) < 0.1
    assert env.sim.fc.setpoint.is_rate and env.sim.fc.controller_active  # the law flies it
    # a roll rate of 0.3 rate_max for 0.4 s: 5 time constants of the law and the motors
    # (x500 quaternion law: I/K_d = 52 ms, motors 30 ms)
    for _ in range(20):
        obs, *_ = env.step(np.array([0.3, 0, 0, hover], np.float32))
    assert obs[S.rate_frd_rad_s][0] == pytest.approx(0.3 * env.rate_max_rad_s, rel=0.05)
    assert abs(obs[S.rate_frd_rad_s][1]) < 0.02 * env.rate_max_rad_s


def test_rotor_action_is_the_rotor_speed_and_the_plant_thrust_is_kt_sum_w2():
    """Rotor commands bypass the laws and the mixer: the flight controller commands
    (a + 1)/2 of the maximum speed, the plant's motors reach it (first-order lag), the
    output it reports is k_T Σ ω², and the vertical acceleration is that thrust's
    (level, equal rotors: no torque) minus gravity and the body's vertical drag."""
    env = QuadrotorEnv(action="rotors", episode_s=2.0, start_spread_m=0.0)
    env.reset(seed=0)
    af, fc = env.airframe, env.sim.fc
    frac = 1.08 * af.hover_rotor_speed_rad_s / af.rotor_speed_max_rad_s  # climbs: 1.17 mg
    a = np.full(4, 2.0 * frac - 1.0, np.float32)
    for _ in range(15):  # 0.3 s = 10 motor time constants
        obs, r, terminated, *_ = env.step(a)
    assert fc.direct_rotor_cmd is not None and not fc.controller_active
    w_cmd = 0.5 * (float(a[0]) + 1.0) * af.rotor_speed_max_rad_s
    np.testing.assert_allclose(fc.rotor_cmd_rad_s, w_cmd, rtol=1e-6)
    thrust = af.k_thrust * 4 * w_cmd**2
    assert fc.output.thrust_n == pytest.approx(thrust, rel=1e-9)
    x0 = env.sim.state.copy()
    np.testing.assert_allclose(x0[S.rotor_rad_s], w_cmd, rtol=1e-5)  # exp(-10) of the lag
    obs, *_ = env.step(a)
    x1 = env.sim.state
    dt = 1.0 / env.control_hz
    vz = 0.5 * (x0[S.vel_ned_m_s][2] + x1[S.vel_ned_m_s][2])
    want = af.gravity_m_s2 - thrust / af.mass_kg - af.drag_n_s_m[2] * vz / af.mass_kg
    got = (x1[S.vel_ned_m_s][2] - x0[S.vel_ned_m_s][2]) / dt
    assert got == pytest.approx(want, rel=0.02)
    assert want < -1.0  # a real climb, not a zero compared with a zero


def test_stale_rotor_commands_time_out_to_the_offboard_loss_failsafe():
    env = QuadrotorEnv(action="rotors", episode_s=5.0, start_spread_m=0.0)
    env.reset(seed=0)
    af, fc, sim = env.airframe, env.sim.fc, env.sim
    frac = af.hover_rotor_speed_rad_s / af.rotor_speed_max_rad_s
    env.step(np.full(4, 2.0 * frac - 1.0, np.float32))
    assert fc.direct_rotor_cmd is not None
    sim.scheduler.task("setpoint_source").fn = lambda: None  # the agent stops sending
    sim.run(fc.params["COM_OF_LOSS_T"] + 0.1)
    # COM_OBL_RC_ACT 0 without sticks: Hold; the laws took the motors back
    assert fc.px4_mode == modes.HOLD and fc.direct_rotor_cmd is None
    assert fc.controller_active and fc.failsafe is not None
    sim.run(1.0)
    assert not fc.landed and abs(fc.vel_ned_m_s[2]) < 0.5  # held in the air


def test_rotor_commands_are_refused_clearly():
    env = QuadrotorEnv(action="rotors", episode_s=1.0)
    env.reset(seed=0)
    fc = env.sim.fc
    for bad, word in (([0.5, 0.5, 0.5], "4 finite"), ([0.5, 0.5, 0.5, float("nan")], "finite"),
                      ([0.5, 0.5, 0.5, 1.2], "0..1"), ("abcd", "4")):
        ok, why = fc.set_rotor_command(bad)
        assert not ok and word in why
    ok, why = fc.set_rotor_command([0, 0, 0, 2000.0], normalized=False)
    assert not ok and "rad/s" in why
    assert ACTION_SIZE == {"attitude": 4, "rates": 4, "rotors": 4, "position": 3}


@pytest.mark.parametrize("action", ["position", "rates", "rotors"])
def test_vector_api(action):
    envs = gym.make_vec("quadfc/Hover-v0", num_envs=2, vectorization_mode="sync",
                        action=action, episode_s=0.5)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 13)
    assert not np.array_equal(obs[0], obs[1])
    n = ACTION_SIZE[action]
    assert envs.action_space.shape == (2, n)
    obs, rew, term, trunc, _ = envs.step(np.zeros((2, n), np.float32))
    assert obs.shape == (2, 13) and rew.shape == (2,) and not term.any()
    envs.close()
