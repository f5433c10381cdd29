"""Micro-benchmarks of the hot-path calls, in their own process.

    python benchmarks/bench_micro.py '{"repeat": 5, "number": 20000}'

Each figure is ``timeit`` of one call, ``number`` calls per repeat; a repeat's figure is the
mean per call, and ``repeat`` of them are returned (the caller reports median and spread).
The kernels are warmed (compiled or loaded from numba's cache) before timing.

- ``plant_step``: ``Quadrotor.step(state, rotor_cmd, 0.001)`` near hover (x500), the call
  ``Simulation.tick`` makes once per base tick.
- ``<ctrl>_update``: ``update_position`` then ``update_attitude`` on the same state (the
  controller's ``update``), ``<ctrl>_attitude`` and ``<ctrl>_position`` alone, for each
  controller of the table, a 1 m position error and a small attitude error.
- ``mixer``: ``Mixer.mix(thrust, torque)`` near hover.
- ``tx_<MESSAGE>``: one telemetry message built from the flight controller's state and
  framed for one destination, as the telemetry task does it (``fc.time_us`` advanced every
  call, so the per-tick geodetic cache never hits, as in the loop where every stream due
  at a tick is a different tick).
- ``rx_command_long``: one COMMAND_LONG datagram split and decoded by the endpoint's
  ``Decoder`` (the receive path before the handler).
- ``wind_sample``: ``WindEstimator.sample(imu)`` (fc/estimator/wind.py), the call the EKF
  estimator makes once per IMU sample, in the air: amortised over its drag step every
  50 samples (``wind_step``: that step alone, predict + bias follow + two fusions).
"""

from __future__ import annotations

import json
import math
import sys
import timeit
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


#: batches per repeat; a repeat's figure is its fastest batch (timeit's advice: slower
#: batches are other processes' interference, not the code)
BATCHES = 5


def measure(fn, number: int, repeat: int) -> list[float]:
    fn()  # warm
    per = max(1, number // BATCHES)
    return [min(timeit.repeat(fn, number=per, repeat=BATCHES)) / per * 1e6
            for _ in range(repeat)]


def import_times() -> dict:
    """``python -X importtime -c "import fc.emulator"``: cumulative µs of the big imports."""
    import os  # noqa: PLC0415
    import subprocess  # noqa: PLC0415

    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", "import fc.emulator"],
                          capture_output=True, text=True, env=env, cwd=str(REPO), timeout=120)
    cum = {}
    for line in proc.stderr.splitlines():
        parts = line.replace("import time:", "").split("|")
        if not line.startswith("import time:") or len(parts) != 3 or "cumulative" in line:
            continue
        cum.setdefault(parts[2].strip(), int(parts[1]))
    keys = ("fc.emulator", "control", "scipy.signal", "matplotlib.pyplot", "scipy.stats",
            "numba", "pymavlink.dialects.v20.common", "pyproj", "numpy", "scipy")
    return {k: cum[k] / 1e6 for k in keys if k in cum}


def main() -> int:
    cfg = {"repeat": 5, "number": 20000, "airframe": "x500"}
    if len(sys.argv) > 1:
        cfg.update(json.loads(sys.argv[1]))
    number, repeat = int(cfg["number"]), int(cfg["repeat"])
    import numpy as np  # noqa: PLC0415
    from pymavlink.dialects.v20 import common as mavlink  # noqa: PLC0415

    from fc.control import CONTROLLERS, Setpoint, make_controller  # noqa: PLC0415
    from fc.mavlink.codec import Decoder, frame  # noqa: PLC0415
    from fc.mavlink.streams import STREAMS, P, Telemetry  # noqa: PLC0415
    from fc.mixer import Mixer  # noqa: PLC0415
    from fc.vehicle import FlightController  # noqa: PLC0415
    from sim._jit import JIT_ENABLED  # noqa: PLC0415
    from sim.airframe import load_airframe  # noqa: PLC0415
    from sim.quadrotor import QUAT, RATE, ROTOR, Quadrotor  # noqa: PLC0415

    af = load_airframe(cfg["airframe"])
    out: dict[str, list[float]] = {}
    quad = Quadrotor(af)
    x = quad.hover_state((0.0, 0.0, -5.0))
    x[RATE] = (0.05, -0.03, 0.01)
    cmd = x[ROTOR] * np.array([1.01, 0.99, 1.0, 1.0])
    out["plant_step"] = measure(lambda: quad.step(x, cmd, 0.001), number, repeat)

    sp = Setpoint.position((1.0, 0.0, -5.0), yaw_rad=0.0)
    xs = x.copy()
    half = 0.05
    xs[QUAT] = (math.cos(half), math.sin(half), 0.0, 0.0)
    for entry in CONTROLLERS.values():
        ctrl = make_controller(entry.name, af)
        ctrl.reset(xs)
        ctrl.update_position(xs, sp)
        out[f"{entry.name}_update"] = measure(lambda c=ctrl: c.update(xs, sp), number, repeat)
        out[f"{entry.name}_attitude"] = measure(lambda c=ctrl: c.update_attitude(xs), number,
                                                repeat)
        out[f"{entry.name}_position"] = measure(lambda c=ctrl: c.update_position(xs, sp),
                                                number, repeat)
    mixer = Mixer(af)
    torque = np.array([0.01, -0.02, 0.005])
    thrust = af.mass_kg * af.gravity_m_s2
    out["mixer"] = measure(lambda: mixer.mix(thrust, torque), number, repeat)

    fc = FlightController(af)
    fc.est[:] = xs
    fc.landed = False
    fc.armed = True
    tel = Telemetry(fc)
    n_tx = max(1000, number // 10)
    for spec in STREAMS:
        packer = P[spec.name]

        def tx(spec=spec, packer=packer):
            fc.time_us += 1000
            frame(packer.msg_id, packer.crc_extra, spec.build(tel), 0, 1, 1)

        out[f"tx_{spec.name}"] = measure(tx, n_tx, repeat)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    datagram = bytes(mav.command_long_encode(1, 1, 178, 0, 1.0, -1.0, 0, 0, 0, 0, 0).pack(mav))
    dec = Decoder()
    out["rx_command_long"] = measure(lambda: list(dec.split_datagram(datagram)), n_tx, repeat)
    from fc.estimator.ekf import Ekf  # noqa: PLC0415
    from fc.estimator.wind import WindEstimator  # noqa: PLC0415

    ekf = Ekf(None, (0.2, 0.0, 0.4), af.gravity_m_s2, 0.001)
    ekf.align((0.0, 0.0, -af.gravity_m_s2), (0.2, 0.0, 0.4))
    ekf.nom[4:6] = (1.0, -0.5)  # drifting in a wind: a drag to fuse
    wind = WindEstimator(ekf, {"EKF2_DRAG_CTRL": 1, "EKF2_WIND_NSD": 0.05,
                               "EKF2_ACC_B_NOISE": 3e-3, "EKF2_BCOEF_X": 100.0,
                               "EKF2_BCOEF_Y": 100.0, "EKF2_MCOEF": 0.125,
                               "EKF2_DRAG_NOISE": 2.5}, 0.001)
    wind.in_air = lambda: True
    imu = np.array([0.0, 0.0, 0.0, -0.12, 0.06, -af.gravity_m_s2])
    out["wind_sample"] = measure(lambda: wind.sample(imu), number, repeat)
    out["wind_step"] = measure(lambda: wind.step(-0.12, 0.06, 0.05), n_tx, repeat)
    try:
        imports = import_times()
    except Exception as exc:  # noqa: BLE001 - a detail, not a figure
        imports = {"error": str(exc)}
    print("BENCH_RESULT " + json.dumps({"jit": JIT_ENABLED, "us": out,
                                        "import_s": imports}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
