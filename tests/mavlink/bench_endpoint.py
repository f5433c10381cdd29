"""Cost of the endpoint's tasks, in the calling thread (not a test; prints figures).

    .venv/bin/python -m tests.mavlink.bench_endpoint

Figures: encoding per message (ours vs pymavlink), task_telemetry per tick with the
default streams, task_receive per tick when idle, a command's handling (decode, execute,
ACK), a mission item's handling, and the tick-to-tick cost of a parameter-list batch.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.codec import frame
from fc.mavlink.streams import P

from .fake_fc import FakeFC
from .gcs import Gcs


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    att = P["ATTITUDE"]
    ours = per_call_us(lambda: frame(att.msg_id, att.crc_extra,
                                     att.payload(1, .1, .2, .3, .4, .5, .6), 0, 1, 1), 20000)
    mav = mavlink.MAVLink(None, 1, 1)
    theirs = per_call_us(lambda: mav.attitude_encode(1, .1, .2, .3, .4, .5, .6).pack(mav), 20000)
    print(f"encode ATTITUDE: packer+frame {ours:.2f} us, pymavlink encode+pack {theirs:.2f} us")

    for n_clients in (1, 3):
        fc = FakeFC()
        clients = [Gcs() for _ in range(n_clients)]
        ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", c.port) for c in clients])
        ticks = 5000
        t0 = time.perf_counter()
        for _ in range(ticks):
            fc.time_us += 1000
            ep.task_telemetry()
        tel = (time.perf_counter() - t0) / ticks * 1e6
        rx = per_call_us(ep.task_receive, 5000)
        sent = ep.stats.tx_msgs
        print(f"{n_clients} destination(s): task_telemetry {tel:.1f} us/tick average "
              f"({sent / ticks * 1000:.0f} frames/s sim), task_receive idle {rx:.1f} us/tick")
        ep.close()
        for c in clients:
            c.close()

    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    g.vehicle = ep.local_addresses[0]
    n = 2000
    req = g.mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242,
                                    *[math.nan] * 6)
    t_total = 0.0
    for i in range(n):
        req.param2 = float(i)  # distinct commands: no retry cache hits
        g.send(req)
        time.sleep(0)
        t0 = time.perf_counter()
        ep.task_receive()
        t_total += time.perf_counter() - t0
    print(f"COMMAND_LONG REQUEST_MESSAGE(HOME): {t_total / n * 1e6:.1f} us per command "
          "(recv, decode, execute, ACK + HOME_POSITION)")
    g.drain()
    g.send(g.mav.mission_count_encode(1, 1, 1000, 0))
    ep.task_receive()
    t_total = 0.0
    for seq in range(1000):
        g.send(g.mav.mission_item_int_encode(1, 1, seq, 6, 16, int(seq == 0), 1, 0, 1.5, 0,
                                             math.nan, 473977420 + seq, 85455940, 10.0, 0))
        time.sleep(0)
        t0 = time.perf_counter()
        ep.task_receive()
        t_total += time.perf_counter() - t0
    assert len(fc.mission.items) == 1000, len(fc.mission.items)
    print(f"MISSION_ITEM_INT: {t_total / 1000 * 1e6:.1f} us per item (decode, validate, "
          "store, next request)")
    g.drain()
    g.send(g.mav.param_request_list_encode(1, 1))
    ep.task_receive()
    batch = per_call_us(ep.params.update, 4)
    print(f"parameter list: {batch:.1f} us per tick for a batch of 8 PARAM_VALUE")
    ep.close()
    g.close()


if __name__ == "__main__":
    main()
