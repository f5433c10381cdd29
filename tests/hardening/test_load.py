"""Load: three clients at once, a mission flying, and a 2000 commands/s flood from a fourth.

The real emulator (tests/hardening/run_emulator.py: ``python -m fc``'s code plus its own
counters at the end) at ``--speedup 4``, one output per client:

* a pymavlink script (255/190): uploads and starts a mission, then asks a command every
  0.1 s and measures each one's latency in vehicle time (TimedGcs);
* a second pymavlink client behaving as MAVProxy does on a PX4 vehicle (255/230):
  HEARTBEAT 1 Hz, REQUEST_DATA_STREAM 4 Hz, GET_HOME_POSITION with target component 0
  every 2 s, PARAM_REQUEST_READ — a real MAVProxy is driven in test_signing.py and
  tests/mavlink; here what matters is traffic of its kind whose effect can be measured;
* MAVSDK-Python (mavsdk_server): attitude stream and parameter/rate calls (each an ACK'd
  exchange);
* a flooder process sending 2000 COMMAND_LONG/s for 10 s (20 000, each answered) to the
  *same socket* as the pymavlink script.

Checked: every task of the vehicle ran exactly as often as its rate says over the whole
run (simulated time, the vehicle's counters); each client got ATTITUDE at 50 Hz and
HEARTBEAT at 1 Hz of vehicle time throughout the flood; every command of the clients was
answered; the mission kept flying.
"""

from __future__ import annotations

import asyncio
import math
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.emulator_process import free_udp_port

from .conftest import EmulatorRun, TimedGcs

M = mavlink
ROOT = Path(__file__).resolve().parents[2]
FLOOD_S = 10.0
FLOOD_RATE = 2000




class MavsdkClient(threading.Thread):
    """MAVSDK in its own thread and event loop: attitude updates (timestamped on arrival)
    and periodic ACK'd calls, until stopped."""

    def __init__(self, port: int):
        super().__init__(daemon=True, name="mavsdk")
        self.port = port
        self.attitude_us: list[int] = []  # vehicle time of each attitude update
        self.calls_ok = 0
        self.calls_failed: list[str] = []
        self.connected = threading.Event()
        self.stop_event = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc

    async def _main(self) -> None:
        from mavsdk import System  # noqa: PLC0415

        drone = System(port=free_tcp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{self.port}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        self.connected.set()

        async def attitude():
            async for angle in drone.telemetry.attitude_euler():
                self.attitude_us.append(angle.timestamp_us)  # ATTITUDE's vehicle time
                if self.stop_event.is_set():
                    return

        task = asyncio.ensure_future(attitude())
        while not self.stop_event.is_set():
            try:
                await asyncio.wait_for(drone.param.get_param_float("MIS_TAKEOFF_ALT"), 5)
                await asyncio.wait_for(drone.telemetry.set_rate_battery(1.0), 5)
                self.calls_ok += 2
            except Exception as exc:  # noqa: BLE001
                self.calls_failed.append(repr(exc))
            await asyncio.sleep(0.5)
        task.cancel()


def free_tcp_port() -> int:
    import socket  # noqa: PLC0415

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.filterwarnings("ignore::FutureWarning")
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_three_clients_mission_and_command_flood(tmp_path):
    ports = [free_udp_port() for _ in range(3)]
    emu = EmulatorRun(tmp_path, ports, duration_s=200.0, speedup=4.0)
    script = TimedGcs(ports[0], 255, 190)
    proxy = TimedGcs(ports[1], 255, 230)
    sdk = MavsdkClient(ports[2])
    flooder = None
    try:
        assert script.recv_match("HEARTBEAT", timeout=10) is not None
        assert proxy.recv_match("HEARTBEAT", timeout=10) is not None
        sdk.start()
        assert sdk.connected.wait(20), sdk.error
        # the script: a mission of 6 waypoints, armed and started
        home = script.recv_match("GLOBAL_POSITION_INT", timeout=5)
        n = 6
        script.send(script.mav.mission_count_encode(1, 1, n, 0))
        sent = set()
        while True:
            m = script.recv_match(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout=3)
            assert m is not None
            if m.get_type() == "MISSION_ACK":
                assert m.type == 0
                break
            s = m.seq
            script.send(script.mav.mission_item_int_encode(
                1, 1, s, 6, 16, 0, 1, 0, 2.0, 0, math.nan, home.lat + 900 * (s % 3),
                home.lon + 1300 * (s // 3), 10.0, 0))
            sent.add(s)
        script.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, *[math.nan] * 6)
        assert script.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == 0
        script.command_long(M.MAV_CMD_MISSION_START, 0, 0)
        assert script.ack(M.MAV_CMD_MISSION_START).result == 0
        # the flood, to the script's socket
        flooder = subprocess.Popen(
            [sys.executable, "-m", "tests.hardening.junk", "--kind", "commands", "--port",
             str(script.vehicle[1]), "--rate", str(FLOOD_RATE), "--count",
             str(int(FLOOD_RATE * FLOOD_S)), "--max-s", str(FLOOD_S + 5)],
            cwd=ROOT, stdout=subprocess.PIPE, text=True)
        for g in (proxy, script):  # its start-up (imports); the script's clock freshest
            g.pump(0.4)
        t_start = time.monotonic()
        w0 = (script.last_ms, proxy.last_ms)
        sent_script: dict[int, float] = {}
        sent_proxy: list[int] = []
        key = 1
        next_cmd = next_hb = next_rds = next_home = time.monotonic()
        while time.monotonic() - t_start < FLOOD_S - 1.0:
            now = time.monotonic()
            if now >= next_cmd:
                sent_script[key] = script.timed_command(key)
                key += 1
                next_cmd = now + 0.1
            if now >= next_hb:  # MAVProxy-like: heartbeat, and a parameter read
                proxy.send(proxy.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID,
                                                      0, 0, 0))
                proxy.send(proxy.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
                next_hb = now + 1.0
            if now >= next_rds:
                proxy.send(proxy.mav.request_data_stream_encode(1, 1, 0, 4, 1))
                next_rds = now + 0.25
            if now >= next_home:
                proxy.command_long(M.MAV_CMD_GET_HOME_POSITION, target_component=0)
                sent_proxy.append(1)
                next_home = now + 2.0
            readable, _, _ = select.select([script.sock, proxy.sock], [], [], 0.005)
            for g in (script, proxy):
                if g.sock in readable:
                    g.recv(0)
        w1 = (script.last_ms, proxy.last_ms)
        # MAVSDK's updates stamped inside the window of vehicle time (wall time would say
        # how fast this loaded machine ran the vehicle, not what the vehicle sent)
        sdk_att = len({t for t in sdk.attitude_us if w0[0] * 1000 <= t <= w1[0] * 1000})
        window_s = (w1[0] - w0[0]) / 1000
        t_window = time.monotonic() - t_start
        for g in (script, proxy):
            g.pump(0.5)
        out, _ = flooder.communicate(timeout=15)
        assert out.startswith("sent "), out
        sdk.stop_event.set()
        sdk.join(10)
        # every command of the clients answered (in vehicle time: latency bound)
        missing = [k for k in sent_script if k not in script.handled]
        latencies = sorted(script.handled[k] - t for k, t in sent_script.items()
                           if k in script.handled)
        homes = proxy.acks.get(M.MAV_CMD_GET_HOME_POSITION, [])
        params = [m for m in proxy.collect(0.01)]  # drain
        del params
        p95 = latencies[int(0.95 * (len(latencies) - 1))]
        print(f"\nflood: {out.strip()}; script: {len(sent_script)} commands, "
              f"{len(missing)} unanswered, vehicle-time latency p50 "
              f"{latencies[len(latencies) // 2]:.0f} ms, p95 {p95:.0f} ms, max "
              f"{latencies[-1]:.0f} ms; proxy: {len(homes)}/{len(sent_proxy)} home ACKs; "
              f"MAVSDK: {sdk_att} attitude updates in {window_s:.1f} s of vehicle time "
              f"({t_window:.1f} s wall), {sdk.calls_ok} calls "
              f"ok, {len(sdk.calls_failed)} failed")
        assert not missing, missing
        assert p95 <= 50.0
        assert len(homes) == len(sent_proxy)
        assert sdk.error is None and not sdk.calls_failed and sdk.calls_ok >= 8
        assert sdk_att >= 0.5 * window_s * 50  # MAVSDK: >= half of the 50 Hz stream
        # ATTITUDE at 50 Hz and HEARTBEAT at 1 Hz of vehicle time, for both clients
        for g, a, b in ((script, w0[0], w1[0]), (proxy, w0[1], w1[1])):
            ms = sorted(t for t in set(g.attitude_ms) if a <= t <= b)
            gaps = [y - x for x, y in zip(ms, ms[1:], strict=False)]
            # 20 ms apart (19 once where a client's SET_MESSAGE_INTERVAL restarted the
            # stream's phase), at most one message missed by this busy client in a row
            assert gaps and min(gaps) >= 19 and max(gaps) <= 40, (min(gaps), max(gaps))
            assert len(ms) >= 0.9 * (ms[-1] - ms[0]) / 20
            hbs = [t for t, _m in g.heartbeats if a <= t <= b]
            assert abs(len(hbs) - (b - a) / 1000) <= 2, (len(hbs), b - a)
        # the mission kept flying through it
        assert any(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                   for _t, m in script.heartbeats[-3:])
    finally:
        sdk.stop_event.set()
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
        script.close()
        proxy.close()
        result = emu.finish(timeout_s=30, now=True)
    ticks = result["ticks"]
    for name, t in result["tasks"].items():
        assert ticks // t["interval_ticks"] <= t["runs"] <= -(-ticks // t["interval_ticks"]), \
            name
    s = result["stats"]
    assert s["handler_errors"] == 0
    print(f"vehicle: {ticks} ticks, slipped {result['slipped']}, rx {s['rx_msgs']} msgs, "
          f"tx {s['tx_msgs']}, shed {s['rx_shed']}")
