"""Bad input for the vehicle: junk datagrams, and a bounded UDP flooder (a child process).

:func:`junk_pool` builds a deterministic mix of bad input of every kind: random
bytes, start-byte floods, truncated frames, bad CRCs, unknown message ids, unknown
incompatibility flags, MAVLink 1 junk, oversized datagrams, and frames that are valid but
addressed elsewhere. None of them is a valid frame that the vehicle would act on (valid
frames only go to other systems), so after any amount of it the vehicle must be exactly
as before.

``python -m tests.hardening.junk --port P --count N [--rate HZ] [--kind junk|commands]``
sends to 127.0.0.1:P and stops by itself after N datagrams or ``--max-s`` seconds,
whichever comes first; it prints how many it sent and how long it took. ``--kind
commands`` sends COMMAND_LONGs the vehicle answers (GET_MESSAGE_INTERVAL, REQUEST_MESSAGE
of a HEARTBEAT, an unsupported command), each from the flooder's own ids.
"""

from __future__ import annotations

import argparse
import random
import socket
import sys
import time

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.codec import frame

M = mavlink


def _valid_frames(rnd: random.Random) -> list[bytes]:
    """Valid frames for another system (target 2) or of no consequence."""
    mav = mavlink.MAVLink(None, 200, 1)
    out = []
    for i in range(20):
        msgs = [mav.command_long_encode(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                                        *[float("nan")] * 6),
                mav.param_set_encode(2, 1, b"MIS_TAKEOFF_ALT", 99.0, 9),
                mav.mission_count_encode(2, 1, 5, 0),
                mav.ping_encode(i, i, 3, 1)]
        for m in msgs:
            out.append(m.pack(mav))
            mav.seq = (mav.seq + 1) % 256
    return out


def junk_pool(seed: int = 1, size: int = 400) -> list[bytes]:
    """``size`` junk datagrams (deterministic for a seed)."""
    rnd = random.Random(seed)
    mav = mavlink.MAVLink(None, 255, 190)
    good = []
    for cmd in (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF,
                M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_REQUEST_MESSAGE):
        good.append(mav.command_long_encode(1, 1, cmd, 0, 1, 4, 4, 0, 0, 0, 10).pack(mav))
    good.append(mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 42.0, 9).pack(mav))
    good.append(mav.mission_count_encode(1, 1, 3, 0).pack(mav))
    good.append(mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0,
                                        0, 0, 0).pack(mav, force_mavlink1=True))
    valid_elsewhere = _valid_frames(rnd)

    def random_bytes():
        return rnd.randbytes(rnd.randrange(1, 600))

    def magic_flood():
        return bytes(rnd.choice((0xFD, 0xFE)) for _ in range(rnd.randrange(1, 400)))

    def truncated():
        g = rnd.choice(good)
        return g[:rnd.randrange(1, len(g) - 1)]

    def bad_crc():
        g = bytearray(rnd.choice(good))
        k = rnd.randrange(1, len(g))  # any byte but the magic: header, payload or CRC
        g[k] ^= 1 << rnd.randrange(8)
        return bytes(g)

    def unknown_id():
        return frame(rnd.randrange(60000, 2**24), rnd.randrange(256),
                     rnd.randbytes(rnd.randrange(1, 100)), 0, 255, 190)

    def incompat():
        g = bytearray(rnd.choice(good[:-1]))
        g[2] = rnd.choice((0x02, 0x04, 0x80, 0xFE))  # CRC still over the old header: bad
        return bytes(g)

    def v1_junk():
        body = bytes((0xFE, rnd.randrange(256))) + rnd.randbytes(rnd.randrange(4, 300))
        return body

    def oversized():  # larger than any MAVLink datagram: dropped unread (junk inside)
        return rnd.randbytes(rnd.randrange(4097, 9000))

    def garbage_around_good_crc_broken():
        g = bytearray(rnd.choice(good))
        g[-1] ^= 0xFF
        return rnd.randbytes(rnd.randrange(0, 30)) + bytes(g) + rnd.randbytes(rnd.randrange(30))

    def concatenated_truncated():
        return b"".join(truncated() for _ in range(rnd.randrange(2, 8)))

    def elsewhere():
        return rnd.choice(valid_elsewhere)

    makers = (random_bytes, magic_flood, truncated, bad_crc, unknown_id, incompat, v1_junk,
              oversized, garbage_around_good_crc_broken, concatenated_truncated, elsewhere)
    return [makers[i % len(makers)]() for i in range(size)]


def command_pool(sysid: int = 201, size: int = 300) -> list[bytes]:
    """COMMAND_LONGs the vehicle answers without changing anything."""
    mav = mavlink.MAVLink(None, sysid, 1)
    out = []
    for i in range(size):
        kind = i % 3
        if kind == 0:
            msg = mav.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 30 + i % 3,
                                          0, 0, 0, 0, 0, 0)
        elif kind == 1:
            msg = mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0,
                                          0, 0)
        else:
            msg = mav.command_long_encode(1, 1, 31000 + i % 10, 0, i, 0, 0, 0, 0, 0, 0)
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def flood(port: int, datagrams: list[bytes], count: int, rate_hz: float | None = None,
          max_s: float = 20.0, host: str = "127.0.0.1") -> tuple[int, float]:
    """Send ``count`` datagrams (cycling the list) to host:port, at ``rate_hz`` or as fast
    as possible; stop after ``max_s`` whatever happens. Returns (sent, seconds)."""
    assert host.startswith("127."), "loopback only"
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    t0 = time.monotonic()
    sent = 0
    n = len(datagrams)
    try:
        while sent < count:
            now = time.monotonic()
            if now - t0 > max_s:
                break
            if rate_hz is not None:
                due = t0 + sent / rate_hz
                if due > now:
                    time.sleep(min(due - now, 0.01))
                    continue
            try:
                sock.sendto(datagrams[sent % n], (host, port))
            except (BlockingIOError, ConnectionRefusedError, OSError):
                pass  # a full buffer or a closed port: the flood goes on
            sent += 1
    finally:
        sock.close()
    return sent, time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.hardening.junk")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--count", type=int, default=20000)
    p.add_argument("--rate", type=float, default=None, help="datagrams/s (default: max)")
    p.add_argument("--kind", choices=("junk", "commands"), default="junk")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--sysid", type=int, default=201)
    p.add_argument("--max-s", type=float, default=20.0)
    p.add_argument("--start-delay", type=float, default=0.0)
    args = p.parse_args(argv)
    pool = junk_pool(args.seed) if args.kind == "junk" else command_pool(args.sysid)
    time.sleep(args.start_delay)
    sent, seconds = flood(args.port, pool, min(args.count, 1_000_000), args.rate,
                          min(args.max_s, 120.0))
    print(f"sent {sent} in {seconds:.3f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
