"""The emulator process: one vehicle (Simulation) with its MAVLink endpoint and files.

This is the edge where sockets and files meet the loop: the endpoint's tasks are bound into
the task table, parameters and the mission are loaded from the data directory at start and
saved when they change (in the background, fc/storage.py), and on exit (Ctrl-C, SIGTERM,
``--duration``) everything is flushed.

Instances (``--instance N``, as ArduPilot's ``-I``): sysid 1 + N, the vehicle's own UDP
ports 18570 + N and 14580 + N, outputs 14550 (the ground station's, shared: QGC shows
several vehicles on one link) and 14540 + N (one MAVSDK/offboard port each), as PX4's
multi-vehicle SITL. N is 0..9, so the API ports (14540..14549) never reach 14550.
Explicit outputs (``--out``) are sent from ephemeral local ports instead.
"""

from __future__ import annotations

import gc
import select
import time
from pathlib import Path

from fc.clock import tune_pacing_thread
from fc.control import controller_index
from fc.params import ParamStore, build_specs
from fc.runner import Simulation
from fc.storage import Storage
from fc.vehicle import DEFAULT_HOME
from sim.airframe import load_airframe

GCS_PORT = 14550
API_PORT = 14540
LOCAL_GCS_PORT = 18570
LOCAL_API_PORT = 14580
MAX_INSTANCE = 9  # 14540 + 10 would be the ground station's port


def default_outputs(instance: int) -> list[tuple[str, int]]:
    return [("127.0.0.1", GCS_PORT), ("127.0.0.1", API_PORT + instance)]


class Emulator:
    """Simulation + MAVLink endpoint + persistence, ready to :meth:`run`."""

    def __init__(self, airframe: str = "x500", controller: str | None = None,
                 base_rate_hz: int = 1000, home=None, instance: int = 0,
                 outputs: list[tuple[str, int]] | None = None,
                 data_dir: Path | None = None, log_dir: Path | None = None, log: bool = True,
                 bind_ports: list[int] | None = None, wall_clock=time.monotonic,
                 signing_key_file: Path | None = None, autopilot: str = "px4"):
        from fc.mavlink import MavlinkEndpoint  # noqa: PLC0415 - pymavlink import is slow

        if not 0 <= instance <= MAX_INSTANCE:
            raise ValueError(f"instance {instance} outside 0..{MAX_INSTANCE}")
        self.instance = instance
        # MAVLink 2 signing (docs/SECURITY.md): the key file must be private (mode 0600)
        self.signing_key = None
        if signing_key_file is not None:
            from fc.mavlink.signing import load_key_file  # noqa: PLC0415

            self.signing_key = load_key_file(signing_key_file)
        af = load_airframe(airframe)
        params = ParamStore(build_specs(af))
        self.storage = Storage(data_dir or Path("quadfc-data") / f"vehicle{instance}")
        self.problems = self.storage.load_params(params)
        if instance:
            params.set("MAV_SYS_ID", 1 + instance)
        if controller is not None:
            params.set("CTRL_TYPE", controller_index(controller))
        self.sim = Simulation(af, base_rate_hz=base_rate_hz, home=home or DEFAULT_HOME,
                              params=params, wall_clock=wall_clock)
        fc = self.sim.fc
        for kind in ("mission", "fence", "rally"):
            store = getattr(fc, kind)
            items, problem = self.storage.load_mission(kind)
            problem = problem or _invalid_fence_or_rally(kind, items)
            if problem:
                self.problems.append(problem)
            elif items:
                store.replace(items)
            store.listeners.append(lambda its, k=kind: self.storage.queue_mission(its, k))
        params.subscribe(None, lambda _n, _v: self.storage.queue_params(params))
        for text in self.problems:
            fc.statustext(4, f"Storage: {text}"[:50])
        if bind_ports is None:
            # PX4 SITL's local ports for its two default links; explicit --out links get
            # ephemeral ones (clients answer whatever source address the vehicle sends from)
            bind_ports = [LOCAL_GCS_PORT + instance, LOCAL_API_PORT + instance] \
                if outputs is None else [0] * len(outputs)
        outputs = outputs or default_outputs(instance)
        self.link = MavlinkEndpoint(fc, outputs=outputs, bind_ports=bind_ports,
                                    wall_clock=wall_clock, signing_key=self.signing_key,
                                    autopilot=autopilot)
        self.sim.attach_link(self.link)
        self.link.params.persistence = self.storage  # PARAM_SET echoed once on disk
        self.outputs = outputs
        self.ulog = None
        #: what :meth:`run` changed in its thread's scheduling when paced (fc/clock.py)
        self.pacing_tuning: dict[str, int] = {}
        if log:
            from fc.ulog import ULogRecorder  # noqa: PLC0415

            self.ulog = ULogRecorder(self.sim, Path(log_dir or self.storage.dir / "logs"))
            self.sim.scheduler.task("flight_log").fn = self.ulog.task_flight_log
            fc.text_listeners.append(self.ulog.log_statustext)
            self.link.text_listeners.append(self.ulog.log_statustext)
        # what the ground may read (LOG_* and FTP, read-only): the flight logs, the one
        # being written left out, and the saved parameters, mission, fence and rally points
        from fc.mavlink.files import ExposedFiles  # noqa: PLC0415

        ulog = self.ulog
        self.link.files = ExposedFiles(
            {"log": (Path(log_dir or self.storage.dir / "logs"), "*.ulg"),
             "params": (self.storage.dir, "*.json")},
            busy=lambda: {ulog.writer.path} if ulog is not None and ulog.writer else set())

    def banner(self, clock) -> str:
        from fc.mavlink.signing import fingerprint  # noqa: PLC0415

        fc = self.sim.fc
        pace = "lockstep, free-running" if not clock.paced else (
            "real time" if clock.speedup == 1 else f"lockstep at {clock.speedup:g}x")
        outs = ", ".join(f"{h}:{p}" for h, p in self.outputs)
        who = "ArduCopter" if self.link.dialect.name == "ardupilot" else "PX4"
        return (f"quadfc: {self.sim.airframe.name}, {who} identity, "
                f"controller {fc.controller.name}, "
                f"sysid {fc.sysid}, {self.sim.base_rate_hz} Hz, {pace}; MAVLink to {outs}; "
                f"home {fc.home[0]:.6f},{fc.home[1]:.6f},{fc.home[2]:.1f}"
                + (f"; MAVLink signing on (key {fingerprint(self.signing_key)})"
                   if self.signing_key is not None else ""))

    def _idle(self, timeout_s: float) -> None:
        """Wait for a datagram instead of sleeping; handle it at once if one comes.

        Between ticks the loop is idle, so a command, a mission item or a parameter request
        answered here costs the loop nothing and the ground sees a sub-millisecond round
        trip instead of waiting for the next tick's receive task.
        """
        readable, _, _ = select.select(self.link.sockets, [], [], timeout_s)
        if readable:
            self.link.receive_waiting()

    def run(self, clock, duration_s: float | None = None) -> None:
        # The first tick compiles or loads the numba kernels (tens of ms): run it unpaced,
        # then start the clock, so boot is not counted as slipped ticks.
        if clock.paced:
            clock.idle = self._idle
            # this thread paces the loop: precise timed waits (no spin needed) and a short
            # scheduler slice, so a busy machine delays its wake-ups less (fc/clock.py)
            self.pacing_tuning = tune_pacing_thread()
        if self.sim.scheduler.tick == 0:
            self.sim.fc.warm_up()
            self.link.warm_up()
            self.sim.tick()
            self.sim.scheduler.reset_stats()
            # everything built so far lives for the whole run: keep it out of the garbage
            # collector's sweeps, so a full collection does not stall a tick for milliseconds
            gc.collect()
            gc.freeze()
            clock.restart()
            if duration_s is not None:
                duration_s -= self.sim.dt_s
        self.sim.run(duration_s, clock=clock)

    def close(self) -> None:
        self.link.close()
        if self.ulog is not None:
            self.ulog.close()
        self.storage.queue_params(self.sim.fc.params)
        self.storage.close()


def _invalid_fence_or_rally(kind: str, items) -> str | None:
    """Saved fence/rally items are checked as an upload is (a hand-edited file must not
    leave a half polygon in force); missions are checked when they fly."""
    from fc.mavlink.fence import validate_fence_item, validate_rally_item  # noqa: PLC0415

    for i, it in enumerate(items):
        if kind == "fence":
            result = validate_fence_item(it, list(items[:i]), len(items))
        elif kind == "rally":
            result = validate_rally_item(it)
        else:
            return None
        if result:
            return f"{kind}.json item {i} refused ({result}); not loaded"
    return None
