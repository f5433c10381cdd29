"""The Gymnasium environments: the checker passes, ids are registered, seeds are honoured,
the vector API works, and the physics is the emulator's (a hover action holds)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fc.lab.gym_env  # noqa: F401 - registers the ids
from fc.lab.gym_env import CRASH_PENALTY, QuadrotorEnv


@pytest.mark.parametrize("env_id, action", [("quadfc/Hover-v0", "attitude"),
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


def test_vector_api():
    envs = gym.make_vec("quadfc/Hover-v0", num_envs=2, vectorization_mode="sync",
                        action="position", episode_s=0.5)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 13)
    assert not np.array_equal(obs[0], obs[1])
    obs, rew, term, trunc, _ = envs.step(np.zeros((2, 3), np.float32))
    assert obs.shape == (2, 13) and rew.shape == (2,) and not term.any()
    envs.close()
