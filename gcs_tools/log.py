"""``log record | info``: telemetry logs.

``log record OUT.tlog`` writes every MAVLink message received, in pymavlink's telemetry-log
format: each message's bytes prefixed with a big-endian uint64 timestamp [µs since the
Unix epoch] (the two low bits cleared, as pymavlink marks received messages). pymavlink
(``mavutil.mavlink_connection("x.tlog")``), MAVExplorer, mavlogdump and
``python -m gcs_tools plot`` read it.

The vehicle writes its own flight log, a PX4 ULog (``python -m fc --log-dir DIR``);
``log info`` summarises either kind.
"""

from __future__ import annotations

import struct
import sys
import time
from collections import Counter
from pathlib import Path

from gcs_tools.errors import Exit, FileFormatError
from gcs_tools.link import Vehicle


class TlogWriter:
    """A :class:`Vehicle` listener appending each received message to a .tlog file."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self.count = 0
        self.counts: Counter[str] = Counter()

    def __call__(self, msg) -> None:
        usec = int(time.time() * 1e6) & ~3
        self._f.write(struct.pack(">Q", usec) + bytes(msg.get_msgbuf()))
        self.count += 1
        self.counts[msg.get_type()] += 1

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def record(v: Vehicle, path: str | Path, duration_s: float | None = None,
           progress: bool = False) -> TlogWriter:
    """Record everything ``v`` receives into ``path`` for ``duration_s`` (None: until ^C)."""
    writer = TlogWriter(path)
    v.listeners.append(writer)
    end = time.monotonic() + duration_s if duration_s is not None else float("inf")
    try:
        while (left := end - time.monotonic()) > 0:
            v.pump(min(left, 0.5))
            v.check_link()
            if progress:
                sys.stderr.write(f"\r{writer.count} messages")
                sys.stderr.flush()
    except KeyboardInterrupt:
        pass
    finally:
        v.listeners.remove(writer)
        writer.close()
        if progress:
            sys.stderr.write("\n")
    return writer


def read_tlog(path: str | Path):
    """Iterate ``(timestamp_s, message)`` over a .tlog (pymavlink's reader)."""
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        while True:
            msg = mlog.recv_msg()
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            yield msg._timestamp, msg
    finally:
        mlog.close()


def info(path: Path) -> list[str]:
    if not path.exists():
        raise FileFormatError("no such file", str(path))
    if path.suffix.lower() == ".ulg":
        from pyulog import ULog

        try:
            ulog = ULog(str(path))
        except Exception as exc:  # noqa: BLE001 - pyulog raises bare exceptions
            raise FileFormatError(f"not a readable ULog: {exc}", str(path)) from None
        span = (ulog.last_timestamp - ulog.start_timestamp) / 1e6
        lines = [f"{path}: ULog, {span:.2f} s, {len(ulog.data_list)} topics, "
                 f"{len(ulog.logged_messages)} logged strings, "
                 f"{len(ulog.initial_parameters)} parameters"]
        for key in ("sys_name", "ver_sw", "airframe"):
            if key in ulog.msg_info_dict:
                lines.append(f"  {key}: {ulog.msg_info_dict[key]}")
        for d in sorted(ulog.data_list, key=lambda d: d.name):
            lines.append(f"  {d.name:<34} {len(d.data['timestamp']):>8} samples")
        for m in ulog.logged_messages[-5:]:
            lines.append(f"  [{m.log_level_str()}] {m.message}")
        return lines
    counts: Counter[str] = Counter()
    first = last = None
    for t, msg in read_tlog(path):
        counts[msg.get_type()] += 1
        first = t if first is None else first
        last = t
    if not counts:
        raise FileFormatError("no MAVLink messages (not a .tlog?)", str(path))
    span = last - first
    lines = [f"{path}: tlog, {sum(counts.values())} messages over {span:.2f} s, "
             f"{len(counts)} types"]
    for name, n in counts.most_common():
        lines.append(f"  {name:<28} {n:>8}  {n / span if span > 0 else 0:8.1f} Hz")
    return lines


def add_parser(sub, common) -> None:
    import argparse

    p = sub.add_parser("log", help="record a telemetry log (.tlog); summarise a .tlog/.ulg",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ls = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    q = ls.add_parser("record", parents=[common], help="record received MAVLink to a .tlog")
    q.add_argument("file", type=Path, help="output .tlog")
    q.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    q.set_defaults(func=cmd_record)
    q = ls.add_parser("info", help="summarise a .tlog or a vehicle .ulg")
    q.add_argument("file", type=Path)
    q.set_defaults(func=cmd_info)


def cmd_record(args) -> int:
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        w = record(v, args.file, args.duration, progress=sys.stderr.isatty())
    print(f"recorded {w.count} messages ({len(w.counts)} types) to {args.file}")
    return Exit.OK


def cmd_info(args) -> int:
    print("\n".join(info(args.file)))
    return Exit.OK
