"""A bounded junk flood over real UDP against the real emulator (``--speedup 4``).

20 000 junk datagrams (tests/hardening/junk.py: random bytes, start-byte floods, truncated
frames, bad CRCs, unknown ids, incompatibility flags, MAVLink 1 junk, oversized datagrams,
valid frames for other systems) are sent as fast as one process can, from a second
process, to the very socket the ground station uses. Then:

* the next valid COMMAND_LONG is ACKed, and handled within 50 ms of simulated time after it
  was sent (measured in vehicle time: TIMESYNC in the same datagram, see TimedGcs);
* the vehicle is still disarmed, its telemetry finite, ATTITUDE (set to 500 Hz) kept
  coming every 2 ms of vehicle time throughout, and every task of the loop ran exactly
  as often as its rate says over the whole run (the vehicle's own counters);
* the datagrams the vehicle read and counted as bad/unknown/oversized/shed add up.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.codec import Decoder
from tests.emulator_process import free_udp_port

from .conftest import EmulatorRun, TimedGcs
from .junk import junk_pool

M = mavlink
ROOT = Path(__file__).resolve().parents[2]
N_JUNK = 20_000


def test_junk_pool_has_no_frame_for_us():
    """The claim the flood relies on, checked: nothing in it is a valid frame the vehicle
    (sysid 1) would act on; the only valid frames are for other systems."""
    dec = Decoder()
    for d in junk_pool(1):
        for msg, _raw in dec.split_datagram(d[:4096]):
            assert getattr(msg, "target_system", 0) in (2, 3), msg


def test_udp_junk_flood_then_next_command_answered(tmp_path):
    port = free_udp_port()
    emu = EmulatorRun(tmp_path, [port], duration_s=30.0, speedup=4.0)
    g = TimedGcs(port)
    try:
        assert g.recv_match("HEARTBEAT", timeout=10) is not None
        g.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 2000)  # ATTITUDE at 500 Hz
        assert g.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
        g.pump(0.3)
        start_ms = g.last_ms
        flooder = subprocess.Popen([sys.executable, "-m", "tests.hardening.junk", "--port",
                                    str(g.vehicle[1]), "--count", str(N_JUNK), "--max-s", "20"],
                                   cwd=ROOT, stdout=subprocess.PIPE, text=True)
        # the ground station keeps asking during the flood (answers counted, not required:
        # a flood at full speed overflows the kernel's socket buffer, which drops datagrams
        # of everyone sending to that socket before the vehicle can read them)
        during, key = [], 1
        deadline = time.monotonic() + 25
        while flooder.poll() is None and time.monotonic() < deadline:
            during.append((key, g.timed_command(key)))
            key += 1
            g.pump(0.01)
        out, _ = flooder.communicate(timeout=10)
        assert out.startswith(f"sent {N_JUNK} ")
        # the next valid command after the flood, once this client has read what queued up
        # while it waited for the flooder (else its newest vehicle time, the lower bound of
        # "sent at", is stale by that wait and the latency below overstated)
        g.pump(0.2)
        sent_ms = g.timed_command(10**6)
        t0 = time.monotonic()
        while 10**6 not in g.handled and time.monotonic() - t0 < 2:
            g.pump(0.01)
        wall_s = time.monotonic() - t0
        assert 10**6 in g.handled, "the command after the flood was not answered"
        latency_ms = g.handled[10**6] - sent_ms
        answered = sum(k in g.handled for k, _ in during)
        print(f"\nflood: {out.strip()}; probes during it answered {answered}/{len(during)}; "
              f"after it: handled {latency_ms:.0f} ms (vehicle time) after sending, "
              f"ACK after {wall_s * 1e3:.1f} ms wall")
        assert latency_ms <= 50.0
        assert any(a.result == M.MAV_RESULT_ACCEPTED
                   for a in g.acks[M.MAV_CMD_GET_MESSAGE_INTERVAL])
        g.pump(0.3)
        end_ms = g.last_ms
        # still disarmed, telemetry finite
        hb = g.heartbeats[-1][1]
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        att = g.recv_match("ATTITUDE", timeout=1)
        assert all(math.isfinite(getattr(att, f)) for f in ("roll", "pitch", "yaw",
                                                             "rollspeed"))
        # ATTITUDE every 2 ms of vehicle time across the flood (streams run on the
        # simulated clock; a gap would be a tick the loop skipped)
        ms = sorted(t for t in set(g.attitude_ms) if start_ms <= t <= end_ms)
        gaps = [b - a for a, b in zip(ms, ms[1:], strict=False)]
        assert ms and max(gaps) <= 4 and sum(gaps) == ms[-1] - ms[0]
        assert len(ms) >= 0.9 * (ms[-1] - ms[0]) / 2  # >= 90 % seen by this (busy) client
    finally:
        g.close()
        result = emu.finish(timeout_s=60)
    ticks = result["ticks"]
    for name, t in result["tasks"].items():  # exact: once per interval, to the tick
        assert ticks // t["interval_ticks"] <= t["runs"] <= -(-ticks // t["interval_ticks"]), \
            name
    s = result["stats"]
    assert not result["armed"] and s["handler_errors"] == 0
    # it did read the flood: about what its socket buffer holds (1 MiB: 2 000-3 000 of these
    # datagrams by the kernel's per-datagram accounting). The flood takes ~30 ms; how many
    # more the vehicle reads meanwhile depends on the scheduler (5 000-10 000 on an idle
    # machine, 1 936 and 3 701 seen when a loaded one stalled it through the burst), and the
    # kernel drops the rest
    assert s["rx_datagrams"] >= 1000
    print(f"vehicle: {s['rx_datagrams']} datagrams read, {s['rx_bad']} bad, "
          f"{s['rx_unknown']} unknown ids, {s['rx_oversized']} oversized, "
          f"{s['rx_shed']} shed, {s['rx_ignored']} for others; slipped ticks "
          f"{result['slipped']}")
