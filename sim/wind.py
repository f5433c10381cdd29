"""Wind: a steady wind with ArduPilot's conventions, Dryden turbulence, discrete 1−cos gusts.

Everything here is a velocity of the air over the ground, NED [m/s] (the ``w`` of the plant's
drag, sim/quadrotor.py); the plant turns it into force through the airframe's linear and
quadratic drag. The models are plain objects stepped by sim/disturbances.py; none of them
touches the state.

Steady wind (ArduPilot SITL, libraries/SITL/SIM_Aircraft.cpp ``Aircraft::update_wind`` and
SITL.cpp's SIM_WIND_* table; the profile is SIM_JSON/SITL_State's ``SIM_WIND_T`` switch):

* ``SIM_WIND_SPD`` speed [m/s], ``SIM_WIND_DIR`` the direction the wind comes **from**
  [deg true], ``SIM_WIND_DIR_Z`` its elevation [deg], 90 = pure updraft. ArduPilot builds
  ``(cos d cos z, sin d cos z, sin z) · S`` and negates it ("the AHRS wants wind with
  opposite sense"), so the air moves towards ``d + 180°`` and, with ``z > 0``, upwards
  (−z NED). :func:`steady_wind_ned` is that vector.
* ``SIM_WIND_T`` the profile with height ``h`` above home: 0 = square law (below
  ``SIM_WIND_T_ALT``, speed × √(h / SIM_WIND_T_ALT)), 1 = none, 2 = linear (speed +
  (h − SIM_WIND_T_ALT) · SIM_WIND_T_COEF); never negative. ArduPilot's default is the square
  law with 60 m, kept here: a vehicle at 10 m in SIM_WIND_SPD = 5 feels 2.0 m/s.
* ``SIM_WIND_TC`` [s]: a change of the three wind parameters reaches the vehicle through a
  first-order lag of this time constant (ArduPilot low-passes the parameters, "the EKF does
  not like step inputs"); 0 = at once. The wind a flight starts with is in force at once.

Turbulence: the Dryden forms of MIL-F-8785C §3.7.2 (the same spectra as MIL-HDBK-1797's,
which writes them with ``L_v`` and ``L_w`` halved and the factors 2 moved in), low-altitude
model (h < 1000 ft), in the wind axes (u along the mean horizontal wind, v across it, w
vertical), with Taylor's frozen-field hypothesis at the airspeed ``V``::

    Φ_u(ω) = σ_u² (2 L_u / π V) / (1 + (L_u ω / V)²)
    Φ_v(ω) = σ_v² (L_v / π V) (1 + 3 (L_v ω / V)²) / (1 + (L_v ω / V)²)²      (w alike)

one-sided in ω [rad/s] (each integrates to σ² over 0..∞). Low-altitude scales and intensities
(h in ft, clamped to 10..1000 ft, the model's range)::

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    σ_w = 0.1 W20,  σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4

``W20`` is the mean wind at 20 ft (6.1 m): MIL-F-8785C's light / moderate / severe
turbulence are 15 / 30 / 45 kt (7.7 / 15.4 / 23.2 m/s). ``SIM_WIND_TURB`` is W20 here
(ArduPilot's SIM_WIND_TURB scales a filtered random walk that follows no standard; the name
and unit are kept, the meaning is the standard's). ``V`` is the vehicle's speed through the
steady wind, at least :data:`MIN_AIRSPEED_M_S` (a vehicle hovering in calm air would
otherwise see a frozen field that never moves past it).

Each filter is discretised exactly for the update interval (the sampled process has the
continuous one's autocorrelation at every lag, whatever the step): ``u`` is first order,
``v`` and ``w`` the double pole ``1/(1 + τ s)²`` with the zero ``1 + √3 τ s``, written as two
cascaded first-order states ``z1, z2`` and the output ``(√3 z1 + (1 − √3) z2) σ / √2``. The
states are kept at unit variance, so a change of σ, L or V takes effect at once without a
transient. Noise comes from ``numpy.random.Generator(PCG64(seed))``: a seed gives the same
turbulence on every machine.

Gusts: the discrete 1−cos gust of MIL-F-8785C §3.7.3, in time: over ``[t0, t0 + T]`` the
wind adds ``A (1 − cos(2π (t − t0) / T)) / 2`` (peak ``A`` at ``t0 + T/2``, zero velocity and
slope at both ends). With ``hold`` it is the standard's ramp form, rising over ``T`` to ``A``
(``A (1 − cos(π (t − t0) / T)) / 2``) and staying there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FT = 0.3048  # m
#: MIL-F-8785C low-altitude model range, 10..1000 ft above ground [m]
LOW_ALT_MIN_M, LOW_ALT_MAX_M = 10.0 * FT, 1000.0 * FT
#: Taylor's frozen field needs the air to move past the vehicle; below this it is taken to
#: (hovering in calm air with turbulence set) [m/s]
MIN_AIRSPEED_M_S = 1.0
#: MIL-F-8785C §3.7.2.1 W20 of light / moderate / severe turbulence [m/s] (15 / 30 / 45 kt)
W20_LIGHT_M_S, W20_MODERATE_M_S, W20_SEVERE_M_S = 15 * 0.514444, 30 * 0.514444, 45 * 0.514444

#: SIM_WIND_T values (ArduPilot SITL::WindType)
PROFILE_SQRT, PROFILE_NONE, PROFILE_LINEAR = 0, 1, 2

_SQRT3 = math.sqrt(3.0)


def steady_wind_ned(speed_m_s: float, from_deg: float, elevation_deg: float) -> np.ndarray:
    """ArduPilot's wind vector: the air's velocity [m/s NED] for a wind of ``speed_m_s``
    coming from ``from_deg`` (true) at ``elevation_deg`` (90 = updraft)."""
    d, z = math.radians(from_deg), math.radians(elevation_deg)
    return -speed_m_s * np.array([math.cos(d) * math.cos(z), math.sin(d) * math.cos(z),
                                  math.sin(z)])


def profile_factor(profile: int, height_m: float, alt_m: float, coef: float,
                   speed_m_s: float) -> float:
    """The wind speed at ``height_m`` above home for SIM_WIND_T = ``profile`` (module
    docstring), as a factor on ``speed_m_s`` (1 when the speed is 0)."""
    if speed_m_s <= 0.0:
        return 1.0
    if profile == PROFILE_SQRT:
        if height_m < alt_m:
            return math.sqrt(max(height_m / alt_m, 0.0)) if alt_m > 0.0 else 1.0
        return 1.0
    if profile == PROFILE_LINEAR:
        return max(speed_m_s + (height_m - alt_m) * coef, 0.0) / speed_m_s
    return 1.0


def dryden_low_altitude_floats(height_m: float, w20_m_s: float) -> tuple[tuple, tuple]:
    """MIL-F-8785C low-altitude ``(σ_u, σ_v, σ_w)`` [m/s] and ``(L_u, L_v, L_w)`` [m] at
    ``height_m`` (clamped to the model's 10..1000 ft), as tuples of floats."""
    h_ft = min(max(height_m, LOW_ALT_MIN_M), LOW_ALT_MAX_M) / FT
    k = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_m_s
    sigma_uv = sigma_w / k**0.4
    l_uv = h_ft / k**1.2 * FT
    return (sigma_uv, sigma_uv, sigma_w), (l_uv, l_uv, h_ft * FT)


def dryden_low_altitude(height_m: float, w20_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`dryden_low_altitude_floats` as arrays."""
    sigma, scale = dryden_low_altitude_floats(height_m, w20_m_s)
    return np.array(sigma), np.array(scale)


def dryden_psd(omega_rad_s, sigma_m_s: float, scale_m: float, airspeed_m_s: float,
               axis: str) -> np.ndarray:
    """The Dryden one-sided PSD ``Φ(ω)`` [(m/s)² / (rad/s)] of axis ``"u"``, ``"v"`` or
    ``"w"`` (module docstring), for the tests and the docs."""
    w = np.asarray(omega_rad_s, dtype=np.float64)
    tau = scale_m / airspeed_m_s
    x2 = (tau * w) ** 2
    if axis == "u":
        return sigma_m_s**2 * 2.0 * tau / math.pi / (1.0 + x2)
    return sigma_m_s**2 * tau / math.pi * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2


class DrydenTurbulence:
    """The three Dryden filters, exactly discretised for a step ``dt_s``.

    :meth:`step` advances by one step with the intensities, scales and airspeed given and
    returns the turbulence ``(u, v, w)`` [m/s] in the wind axes. The filter states are kept
    at unit variance, so new σ take effect at once and new L/V change only the dynamics.
    """

    NOISE_BLOCK = 2048  # rows of 5 standard normals drawn at a time

    def __init__(self, dt_s: float, seed: int | None = 0):
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.dt_s = float(dt_s)
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self._noise = np.empty((0, 5))
        self._row = 0
        # states: u; v: z1, z2; w: z1, z2 -- started from the stationary distribution, so
        # the first samples are already turbulence of the set intensity
        n = self._next_noise()
        self.u = n[0]
        self.v1, self.v2 = self._stationary_pair(n[1], n[2])
        self.w1, self.w2 = self._stationary_pair(n[3], n[4])

    @staticmethod
    def _stationary_pair(n1: float, n2: float) -> tuple[float, float]:
        # unit-variance z1 and z2 of the cascade have covariance [[1, 1/2], [1/2, 1/2]]
        # (Lyapunov equation of A = [[-1, 0], [1, -1]]/τ, scaled); Cholesky of it
        return n1, 0.5 * n1 + 0.5 * n2

    def _next_noise(self) -> np.ndarray:
        if self._row >= len(self._noise):
            self._noise = self.rng.standard_normal((self.NOISE_BLOCK, 5))
            self._row = 0
        row = self._noise[self._row]
        self._row += 1
        return row

    def step(self, sigma_m_s, scale_m, airspeed_m_s: float) -> tuple[float, float, float]:
        """One step; ``sigma_m_s`` and ``scale_m`` are ``(u, v, w)`` triples."""
        n0, n1, n2, n3, n4 = self._next_noise().tolist()
        v_air = max(float(airspeed_m_s), MIN_AIRSPEED_M_S)
        dt = self.dt_s
        # u: first order, x' = -x/τ + noise, unit variance: x ← e^{-a} x + √(1 − e^{-2a}) n
        e = math.exp(-dt * v_air / scale_m[0])
        self.u = e * self.u + math.sqrt(max(1.0 - e * e, 0.0)) * n0
        self.v1, self.v2 = self._pair_step(self.v1, self.v2, dt * v_air / scale_m[1], n1, n2)
        self.w1, self.w2 = self._pair_step(self.w1, self.w2, dt * v_air / scale_m[2], n3, n4)
        c = 1.0 / math.sqrt(2.0)  # var(√3 z1 + (1 − √3) z2) = 2 for the unit-variance pair
        return (sigma_m_s[0] * self.u,
                sigma_m_s[1] * c * (_SQRT3 * self.v1 + (1.0 - _SQRT3) * self.v2),
                sigma_m_s[2] * c * (_SQRT3 * self.w1 + (1.0 - _SQRT3) * self.w2))

    @staticmethod
    def _pair_step(z1: float, z2: float, a: float, n1: float, n2: float) -> tuple[float, float]:
        """Exact step of the unit-variance cascade z1' = (−z1 + ν)/τ, z2' = (z1 − z2)/τ over
        ``a = dt/τ``: transition ``e^{-a} [[1, 0], [a, 1]]``, noise covariance
        ``Q = P − Φ P Φᵀ`` with the stationary ``P = [[1, ½], [½, ½]]``."""
        e = math.exp(-a)
        p1 = e * z1
        p2 = e * (a * z1 + z2)
        e2 = e * e
        q11 = 1.0 - e2
        q12 = 0.5 - e2 * (a + 0.5)
        q22 = 0.5 - e2 * (a * a + a + 0.5)
        l11 = math.sqrt(max(q11, 0.0))
        l21 = q12 / l11 if l11 > 0.0 else 0.0
        l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
        return p1 + l11 * n1, p2 + l21 * n1 + l22 * n2


@dataclass(frozen=True)
class Gust:
    """A discrete 1−cos gust (module docstring): starts at ``t_s``, lasts ``duration_s``,
    peak ``amplitude_ned_m_s`` (the air's velocity added, NED); ``hold``: the ramp form."""

    t_s: float
    duration_s: float
    amplitude_ned_m_s: tuple[float, float, float]
    hold: bool = False

    def factor(self, t_s: float) -> float:
        """The gust's shape at ``t_s``: 0..1 of the amplitude."""
        s = (t_s - self.t_s) / self.duration_s
        if s <= 0.0:
            return 0.0
        if self.hold:
            return 1.0 if s >= 1.0 else 0.5 * (1.0 - math.cos(math.pi * s))
        return 0.0 if s >= 1.0 else 0.5 * (1.0 - math.cos(2.0 * math.pi * s))

    def ends_s(self) -> float:
        """When the gust stops changing the wind (``inf`` for a held one)."""
        return math.inf if self.hold else self.t_s + self.duration_s
