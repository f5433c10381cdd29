"""Gymnasium environments over the emulator's Simulation (docs/LAB.md).

Registered ids (``gymnasium.make``; ``gymnasium.make_vec`` for the vector API):

- ``quadfc/Hover-v0``: hold a point 3 m up, from a random start near it.
- ``quadfc/Track-v0``: follow the ``circle`` reference trajectory (fc/lab/trajectories.py).

The agent is an in-process offboard program: each step its action becomes a setpoint,
sent through the flight controller's offboard entry point on the table's
``setpoint_source`` row (as fc.lab.flight's reference is), and the vehicle (plant,
battery, the real flight controller with its laws, mixer, land detector and failsafes)
flies ``1 / control_hz`` of simulated time in lockstep. Action levels (``action=``):

- ``"attitude"``: ``[roll, pitch, yaw, thrust]`` in [-1, 1]: roll and pitch times
  ``tilt_max_rad``, yaw times π, thrust (a + 1)/2 of the airframe's maximum; flown by the
  selected law's attitude loop (``Setpoint.attitude``).
- ``"rates"``: ``[roll rate, pitch rate, yaw rate, thrust]`` in [-1, 1]: body rates (FRD)
  times ``rate_max_rad_s``, thrust (a + 1)/2 of the maximum; flown by the selected law's
  rate loop (``Setpoint.rates``: ``τ = −K (ω − ω_d) + ω × I ω``, docs/CONTROL.md).
- ``"rotors"``: four rotor commands in [-1, 1], motor order of the frame: (a + 1)/2 of the
  maximum rotor speed, applied by the motors task as they are, bypassing the laws and the
  mixer (``FlightController.set_rotor_command``; the plant's motor lag and thrust
  ``k_T Σ ω²`` follow).
- ``"position"``: ``[north, east, down]`` in [-1, 1] times ``offset_m``: a position
  setpoint relative to the task's target, flown by the position loop.

Every level starts an episode hovering on the selected law (the first step's action takes
over) and keeps the flight controller's arming, failsafes and land detector.

Observation (float32, 13): position error to the target (NED, m), velocity error (NED,
m/s), the attitude quaternion (w x y z, FRD to NED), the body rates (FRD, rad/s), from the
flight controller's estimate (the plant's state: the ideal estimator).

Reward per step: ``-(|e_p| + 0.1 |e_v| + 0.05 |ω|) * dt`` with ``dt = 1 / control_hz``
(so an episode's return is minus the time-integral), and ``-CRASH_PENALTY`` on the step
that terminates. Terminated: the plant diverged, the vehicle touched the ground after
being airborne, or the position error exceeded ``max_error_m``. Truncated: ``episode_s``
of simulated time passed.

Seeds: ``reset(seed=...)`` seeds the start offset and the turbulence's seed (drawn from
the environment's ``np_random``), so an episode is a function of its seed and actions.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fc.control.setpoint import Setpoint
from fc.lab.flight import (
    DOWN,
    ReferenceRefused,
    ReferenceSource,
    build_simulation,
    start_offboard,
)
from fc.lab.trajectories import make_trajectory
from fc.waypoints import Trajectory
from sim import quat
from sim.airframe import load_airframe
from sim.layout import STATE, STATE_SLICES
from sim.quadrotor import PlantDiverged, Quadrotor

#: the observation is the rigid-body part of the state, laid out as sim/layout.py's STATE
#: (position, velocity, attitude, body rates), position and velocity as errors to the target
OBS_SIZE = STATE.rotor_rad_s
OBS = STATE_SLICES
#: reward of the step that ends an episode by a crash or a lost vehicle
CRASH_PENALTY = 100.0
ACTIONS = ("attitude", "rates", "rotors", "position")
#: action vector length per level
ACTION_SIZE = {"attitude": 4, "rates": 4, "rotors": 4, "position": 3}
TASKS = ("hover", "track")


class _Held(Trajectory):
    """The agent's latest setpoint, as the reference a ReferenceSource sends."""

    duration_s = math.inf

    def __init__(self, sp: Setpoint | np.ndarray):
        self.sp = sp

    def sample(self, t_s: float) -> Setpoint | np.ndarray:
        return self.sp


class _AgentSource(ReferenceSource):
    """The agent's latest action as the in-process offboard program sends it: a Setpoint
    through ``set_position_target``, rotor commands (0..1) through ``set_rotor_command``."""

    def send(self, t_s: float) -> None:
        sp = self.setpoint(t_s)
        fc = self.sim.fc
        ok, why = fc.set_position_target(sp) if isinstance(sp, Setpoint) else \
            fc.set_rotor_command(sp)
        if not ok:
            raise ReferenceRefused(f"t = {t_s:.3f} s: {why}")


class QuadrotorEnv(gym.Env):
    """One vehicle; see the module docstring for spaces, reward and termination."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "hover", action: str = "attitude", airframe: str = "x500",
                 controller: str = "quat", control_hz: int = 50, episode_s: float = 10.0,
                 disturbances: dict | None = None, start_spread_m: float = 0.5,
                 tilt_max_rad: float = math.radians(30.0), offset_m: float = 5.0,
                 max_error_m: float = 10.0, rate_max_rad_s: float = math.radians(100.0)):
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        self.task, self.action_level = task, action
        self.airframe = load_airframe(airframe)
        self.controller = controller
        self.control_hz = int(control_hz)
        self.episode_s = float(episode_s)
        self.disturbances = dict(disturbances or {})
        self.start_spread_m = float(start_spread_m)
        self.tilt_max_rad, self.offset_m = float(tilt_max_rad), float(offset_m)
        self.max_error_m = float(max_error_m)
        self.rate_max_rad_s = float(rate_max_rad_s)  # PX4's MC_ACRO_*_MAX default, 100 deg/s
        n = ACTION_SIZE[action]
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)
        if task == "track":
            self.reference = make_trajectory("circle", mass_kg=self.airframe.mass_kg,
                                             gravity_m_s2=self.airframe.gravity_m_s2)
        else:
            self.reference = None
        self.sim = None

    # -- the task's target -------------------------------------------------------------
    def _target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        if self.reference is None:
            return np.array([0.0, 0.0, -3.0]), np.zeros(3)
        sp = self.reference.sample(t_s)
        return np.array(sp.pos_ned_m, float), np.nan_to_num(np.array(sp.vel_ned_m_s, float))

    def _observation(self) -> np.ndarray:
        obs = self.sim.fc.est[:OBS_SIZE].copy()
        pos_t, vel_t = self._target(self.sim.time_s)
        obs[OBS.pos_ned_m] -= pos_t
        obs[OBS.vel_ned_m_s] -= vel_t
        return obs.astype(np.float32)

    def _setpoint(self, action) -> Setpoint | np.ndarray:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if self.action_level == "attitude":
            q = quat.from_euler(a[0] * self.tilt_max_rad, a[1] * self.tilt_max_rad,
                                a[2] * math.pi)
            return Setpoint.attitude(q, 0.5 * (a[3] + 1.0) * self.airframe.max_thrust_n)
        if self.action_level == "rates":
            return Setpoint.rates(a[:3] * self.rate_max_rad_s,
                                  0.5 * (a[3] + 1.0) * self.airframe.max_thrust_n)
        if self.action_level == "rotors":
            return 0.5 * (a + 1.0)  # fractions of the maximum rotor speed
        pos_t, _ = self._target(self.sim.time_s + 1.0 / self.control_hz)
        return Setpoint(pos_ned_m=pos_t + a * self.offset_m, yaw_rad=0.0)

    # -- gymnasium ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        pos_t, _ = self._target(0.0)
        start = pos_t + rng.uniform(-self.start_spread_m, self.start_spread_m, 3)
        state = Quadrotor(self.airframe).hover_state(start)
        schedule = dict(self.disturbances)
        schedule["seed"] = int(rng.integers(2**31))
        self.sim, _ = build_simulation(self.airframe, self.controller, state,
                                       disturbances=schedule)
        hold = Setpoint(pos_ned_m=start, vel_ned_m_s=np.zeros(3), yaw_rad=0.0)
        self._held = _Held(hold)
        self._source = _AgentSource(self.sim, self._held)
        self.sim.attach(self._source)
        start_offboard(self.sim, self._source)
        self._airborne = True
        return self._observation(), {"time_s": 0.0}

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        self._held.sp = self._setpoint(action)
        dt = 1.0 / self.control_hz
        terminated, why = False, ""
        try:
            self.sim.run(dt)
        except PlantDiverged as exc:
            terminated, why = True, f"plant diverged: {exc.reason}"
        if self._source.error is not None:
            raise self._source.error
        obs = self._observation()
        if not terminated:
            if self.sim.state[DOWN] >= 0.0:
                terminated, why = True, "touched the ground"
            elif not np.all(np.isfinite(obs)) or \
                    np.linalg.norm(obs[OBS.pos_ned_m]) > self.max_error_m:
                terminated, why = True, "lost: position error too large"
        if terminated:
            reward = -CRASH_PENALTY
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        else:
            reward = -(float(np.linalg.norm(obs[OBS.pos_ned_m]))
                       + 0.1 * float(np.linalg.norm(obs[OBS.vel_ned_m_s]))
                       + 0.05 * float(np.linalg.norm(obs[OBS.rate_frd_rad_s]))) * dt
        truncated = not terminated and self.sim.time_s >= self.episode_s - 1e-9
        info = {"time_s": self.sim.time_s}
        if why:
            info["terminated_because"] = why
        return obs, reward, terminated, truncated, info


def register_envs() -> None:
    """Register the ids (gymnasium calls this through the ``gymnasium.envs`` entry point
    in pyproject.toml; importing this module does it too)."""
    ids = {"quadfc/Hover-v0": {"task": "hover"}, "quadfc/Track-v0": {"task": "track"}}
    for env_id, kwargs in ids.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="fc.lab.gym_env:QuadrotorEnv", kwargs=kwargs,
                         max_episode_steps=None)


register_envs()
