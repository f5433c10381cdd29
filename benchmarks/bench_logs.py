#!/usr/bin/env python3
"""Log download throughput: LOG_REQUEST_DATA/LOG_DATA and MAVLink FTP burst read.

    python benchmarks/bench_logs.py [--size-mb 4] [--repeats 3] [--drop 0.0]

Starts ``python -m fc`` in real time (its default pacing) with a log directory holding one
file of random bytes, downloads it with a pymavlink client on 127.0.0.1 both ways, checks
every byte, and prints MB/s (10^6 bytes per second of wall time, from the first request to
the last byte) as median [min-max] over the repeats. ``--drop`` loses that fraction of the
answers on the client side; the client asks for what is missing until the file is whole
(the LOG_* way) or reads the gaps with ReadFile (FTP). Figures in docs/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

from fc.mavlink import ftp  # noqa: E402


def free_port() -> int:
    import socket  # noqa: PLC0415

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def log_data(conn, size: int, drop: float, rng: random.Random) -> bytes:
    have: dict[int, bytes] = {}
    got = 0
    while got < size:
        missing = next(o for o in range(0, size, 90) if o not in have)
        conn.mav.log_request_data_send(1, 1, 0, missing, size - missing)
        while True:
            m = conn.recv_match(type="LOG_DATA", blocking=True, timeout=0.3)
            if m is None:
                break
            if rng.random() < drop or m.ofs in have:
                continue
            have[m.ofs] = bytes(m.data[:m.count])
            got += m.count
            if m.ofs + m.count >= size:
                break
    return b"".join(have[o] for o in sorted(have))


def ftp_call(conn, seq: int, opcode: int, data=b"", session=0, offset=0, size=None):
    packet = ftp.HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0,
                             0, offset) + data
    conn.mav.file_transfer_protocol_send(0, 1, 1, packet.ljust(251, b"\0"))


def ftp_reply(conn, timeout=0.5):
    m = conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=timeout)
    if m is None:
        return None
    raw = bytes(m.payload)
    seq, session, opcode, size, req, burst, _pad, offset = ftp.HEADER.unpack_from(raw)
    return opcode, req, burst, offset, raw[ftp.HEADER.size:ftp.HEADER.size + size], session


def ftp_burst(conn, path: str, drop: float, rng: random.Random) -> bytes:
    ftp_call(conn, 1, ftp.OPEN_RO, path.encode())
    while True:
        r = ftp_reply(conn, 2.0)
        if r and r[1] == ftp.OPEN_RO:
            break
    session, size = r[5], struct.unpack("<I", r[4])[0]
    have: dict[int, bytes] = {}
    ftp_call(conn, 2, ftp.BURST, session=session, offset=0, size=ftp.DATA_MAX)
    while True:
        r = ftp_reply(conn)
        if r is None or r[2]:  # burst complete (or its last answer lost)
            break
        if r[1] == ftp.BURST and r[0] == ftp.ACK and rng.random() >= drop:
            have[r[3]] = r[4]
    seq = 3
    for offset in range(0, size, ftp.DATA_MAX):  # the gaps, by ReadFile
        while offset not in have:
            ftp_call(conn, seq, ftp.READ, session=session, offset=offset, size=ftp.DATA_MAX)
            seq += 1
            r = ftp_reply(conn)
            if r and r[1] == ftp.READ and r[3] == offset and rng.random() >= drop:
                have[offset] = r[4]
    ftp_call(conn, seq, ftp.TERMINATE, session=session)
    return b"".join(have[o] for o in sorted(have))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size-mb", type=float, default=4.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--drop", type=float, default=0.0)
    args = p.parse_args()
    size = int(args.size_mb * 1e6)
    rng = random.Random(1)
    with tempfile.TemporaryDirectory(prefix="quadfc-bench-logs-") as tmp:
        logs = Path(tmp) / "logs"
        logs.mkdir()
        content = os.urandom(size)
        (logs / "2026-01-01_00-00-00_vehicle1_000.ulg").write_bytes(content)
        port = free_port()
        proc = subprocess.Popen(
            [sys.executable, "-m", "fc", "--out", f"udp:127.0.0.1:{port}", "--no-log",
             "--data-dir", str(Path(tmp) / "data"), "--log-dir", str(logs), "--quiet"],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                              source_component=190)
            conn.wait_heartbeat(timeout=30)
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            results = {"LOG_DATA": [], "FTP burst": []}
            for _ in range(args.repeats):
                for name, fn in (("LOG_DATA", lambda: log_data(conn, size, args.drop, rng)),
                                 ("FTP burst", lambda: ftp_burst(
                                     conn, "/log/2026-01-01_00-00-00_vehicle1_000.ulg",
                                     args.drop, rng))):
                    t0 = time.perf_counter()
                    data = fn()
                    dt = time.perf_counter() - t0
                    assert data == content, f"{name}: the download differs"
                    results[name].append(size / dt / 1e6)
                    time.sleep(0.5)
            for name, mbs in results.items():
                print(f"{name:10s} {statistics.median(mbs):6.3f} MB/s "
                      f"[{min(mbs):.3f}-{max(mbs):.3f}]  ({args.size_mb:g} MB, drop "
                      f"{args.drop:.0%}, {args.repeats} repeats)")
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
