"""The vehicle's own flight log, in PX4's ULog format.

Readable by pyulog and so by PlotJuggler and Flight Review. The format (docs.px4.io, "ULog
File Format"): a 16-byte header, a flag-bits message, then definitions (formats 'F', info
'I', parameters 'P') and the data section (subscriptions 'A', data 'D', logged strings 'L').
All little-endian, every topic starts with ``uint64_t timestamp`` [µs, vehicle clock].

Topics use PX4's names and fields where PX4 has the same signal (vehicle_attitude,
vehicle_local_position, ...) so existing Flight Review plots work; the emulator's own
signals (controller status, rotor speeds, loop timing) have topics of their own.
"""

from __future__ import annotations

import math
import queue
import re
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np

from fc.scheduler import first_tick_at, next_on_grid
from sim._jit import njit
from sim.layout import STATE
from sim.quadrotor import QUAT, RATE, ROTOR

#: position then velocity (vehicle_local_position's x, y, z, vx, vy, vz)
POS_VEL = slice(STATE.pos_ned_m, STATE.vel_ned_m_s + 3)

HEADER_MAGIC = b"ULog\x01\x12\x35"
ULOG_VERSION = 1

_CTYPES = {"uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H",
           "int16_t": "h", "uint8_t": "B", "int8_t": "b", "float": "f", "double": "d",
           "bool": "?", "char": "c"}

# topic -> fields (type, name); "float[3] xyz" style arrays are written as type[n]
TOPICS: dict[str, tuple[tuple[str, str], ...]] = {
    "vehicle_attitude": (("float[4]", "q"),),
    "vehicle_local_position": (("float", "x"), ("float", "y"), ("float", "z"),
                               ("float", "vx"), ("float", "vy"), ("float", "vz"),
                               ("float", "heading")),
    "vehicle_local_position_setpoint": (("float", "x"), ("float", "y"), ("float", "z"),
                                        ("float", "vx"), ("float", "vy"), ("float", "vz"),
                                        ("float[3]", "acceleration"), ("float", "yaw")),
    "vehicle_angular_velocity": (("float[3]", "xyz"),),
    "vehicle_attitude_setpoint": (("float[4]", "q_d"), ("float[3]", "thrust_body")),
    "vehicle_thrust_setpoint": (("float[3]", "xyz"),),
    "vehicle_torque_setpoint": (("float[3]", "xyz"),),
    "rotor_speeds": (("float[4]", "command_rad_s"), ("float[4]", "speed_rad_s")),
    "controller_status": (("uint8_t", "controller"), ("bool", "singular"),
                          ("bool", "saturated"), ("bool", "armed"), ("uint8_t", "main_mode"),
                          ("uint8_t", "sub_mode"), ("uint8_t", "landed_state")),
    "battery_status": (("float", "voltage_v"), ("float", "current_a"), ("float", "remaining")),
    "loop_timing": (("float", "load_pct"), ("float", "tick_p99_us"), ("float", "late_p99_us"),
                    ("uint32_t", "slipped_ticks"), ("uint32_t", "overruns")),
}


#: the recorder's row is written by a kernel (its float32 bytes through a native view:
#: a little-endian host); else packed with struct
KERNEL_ROW = sys.byteorder == "little"

#: the topics of the recorder's 100 Hz row, in the order it packs them
ROW_TOPICS = ("vehicle_attitude", "vehicle_local_position", "vehicle_local_position_setpoint",
              "vehicle_angular_velocity", "vehicle_attitude_setpoint", "vehicle_thrust_setpoint",
              "vehicle_torque_setpoint", "rotor_speeds", "controller_status")


def value_offsets(fmt: str) -> list[tuple[int, str]]:
    """``(byte offset, code)`` of each value a little-endian, unpadded Struct format packs,
    in order (``"<HB2f"`` -> ``[(0, "H"), (2, "B"), (3, "f"), (7, "f")]``)."""
    if not fmt.startswith("<"):
        raise ValueError("a little-endian format ('<...') has no padding")
    out, at = [], 0
    for count, code in re.findall(r"(\d*)([a-zA-Z?])", fmt[1:]):
        size = struct.calcsize("<" + code)
        for _ in range(int(count or 1)):
            out.append((at, code))
            at += size
    return out


def _struct_for(fields) -> struct.Struct:
    fmt = "<Q"
    for ctype, _name in fields:
        base, _, count = ctype.partition("[")
        n = int(count.rstrip("]")) if count else 1
        fmt += f"{n}{_CTYPES[base]}" if n > 1 else _CTYPES[base]
    return struct.Struct(fmt)


def _msg(msg_type: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), msg_type[0]) + payload


def _data_packer(topic: str) -> tuple[struct.Struct, int, int]:
    """One Struct for a topic's whole 'D' message (header, msg_id, timestamp, fields), so
    a sample is one pack() call; the message size and the topic's msg_id (its place in
    TOPICS, the order of the subscriptions)."""
    body = _struct_for(TOPICS[topic])
    return struct.Struct("<HBH" + body.format[1:]), 2 + body.size, list(TOPICS).index(topic)


def row_packer(topics: tuple[str, ...]) -> tuple[struct.Struct, list[tuple]]:
    """One Struct packing a 'D' message of each of ``topics`` back to back, and each
    topic's header (size, 'D', msg_id) to pass before its timestamp and fields: a row
    of samples in one ``pack`` call, the same bytes as a :meth:`ULogWriter.write` per
    topic."""
    fmt, headers = "<", []
    for topic in topics:
        packer, size, msg_id = _data_packer(topic)
        fmt += packer.format[1:]  # "HBHQ..." without the byte-order mark
        headers.append((size, 68, msg_id))  # 68 = 'D'
    return struct.Struct(fmt), headers


# -- the recorder's row, written by a kernel -------------------------------------------
#: the row's values in :meth:`ULogRecorder.row_bytes`' order, per topic after its
#: header (size, 'D', msg_id): how many each topic has (timestamp first)
_ROW_VALUES = (5, 8, 11, 4, 8, 4, 4, 9, 8)
#: the row's Struct and its topics' headers
_ROW, _ROW_HEADERS = row_packer(ROW_TOPICS)
#: byte offset of each value in the row (a constant of the kernel, which skips the headers)
_ROW_OFFSETS = np.array([at for at, _ in value_offsets(_ROW.format)], dtype=np.int64)
if len(_ROW_OFFSETS) != sum(3 + n for n in _ROW_VALUES):
    raise RuntimeError("ulog: the row kernel's layout is not ROW_TOPICS'")
#: rows held in the recorder's buffer before they go to the file in one write: the 10 Hz
#: battery_status' period (written after its row, so the rows before it go first)
ROWS_PER_WRITE = 10
#: the battery_status message's (and the buffered rows' write) period [µs]: 10 Hz, every
#: 10th row at the 100 Hz row rate, so the buffer holds ROWS_PER_WRITE rows
SLOW_EVERY_US = 100_000


@njit
def _put_f32(buf, at, x, f32, u8):
    # float64 -> float32 as struct's 'f' (C's conversion, round to nearest), its bytes
    # through a 4-byte view (the host is little-endian: ULogRecorder checks)
    f32[0] = x
    buf[at] = u8[0]
    buf[at + 1] = u8[1]
    buf[at + 2] = u8[2]
    buf[at + 3] = u8[3]


@njit
def _put_u64(buf, at, v):
    for k in range(8):
        buf[at + k] = (v >> (8 * k)) & 0xFF


@njit
def _row_kernel(buf, at, t_us, state, sp_pos, sp_vel, sp_acc, sp_yaw, q_target, thrust_n,
                max_thrust_n, torque, rotor_cmd, ctrl, singular, saturated, armed, main, sub,
                landed):
    """The recorder's 100 Hz row into ``buf`` from byte ``at`` (its headers written once,
    at open): the values :meth:`ULogRecorder.row_bytes` packs with ``struct``, at the
    byte offsets ``_ROW_OFFSETS`` of the row's Struct (:func:`value_offsets`; 3 header
    values per topic skipped); controller_status' seven fields as integers (bools 0/1).
    The same bytes as the Struct (test_ulog.py)."""
    offs = _ROW_OFFSETS + at
    f32 = np.empty(1, dtype=np.float32)  # the float32 conversion's scratch (_put_f32)
    u8 = f32.view(np.uint8)
    q, p, v, r, w = STATE.q_frd_to_ned, STATE.pos_ned_m, STATE.vel_ned_m_s, \
        STATE.rate_frd_rad_s, STATE.rotor_rad_s
    w0, x, y, z = state[q], state[q + 1], state[q + 2], state[q + 3]
    j = 0
    for topic in range(9):
        j += 3  # the header, written at open
        _put_u64(buf, offs[j], t_us)
        j += 1
        if topic == 0:  # vehicle_attitude
            for k in range(4):
                _put_f32(buf, offs[j + k], state[q + k], f32, u8)
            j += 4
        elif topic == 1:  # vehicle_local_position (quat.heading_of's expression)
            for k in range(3):
                _put_f32(buf, offs[j + k], state[p + k], f32, u8)
                _put_f32(buf, offs[j + 3 + k], state[v + k], f32, u8)
            yaw = math.atan2(2.0 * (w0 * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            _put_f32(buf, offs[j + 6], yaw, f32, u8)
            j += 7
        elif topic == 2:  # vehicle_local_position_setpoint
            for k in range(3):
                _put_f32(buf, offs[j + k], sp_pos[k], f32, u8)
                _put_f32(buf, offs[j + 3 + k], sp_vel[k], f32, u8)
                _put_f32(buf, offs[j + 6 + k], sp_acc[k], f32, u8)
            _put_f32(buf, offs[j + 9], sp_yaw, f32, u8)
            j += 10
        elif topic == 3:  # vehicle_angular_velocity
            for k in range(3):
                _put_f32(buf, offs[j + k], state[r + k], f32, u8)
            j += 3
        elif topic == 4:  # vehicle_attitude_setpoint
            for k in range(4):
                _put_f32(buf, offs[j + k], q_target[k], f32, u8)
            _put_f32(buf, offs[j + 4], 0.0, f32, u8)
            _put_f32(buf, offs[j + 5], 0.0, f32, u8)
            _put_f32(buf, offs[j + 6], -thrust_n / max(max_thrust_n, 1e-9), f32, u8)
            j += 7
        elif topic == 5:  # vehicle_thrust_setpoint
            _put_f32(buf, offs[j], 0.0, f32, u8)
            _put_f32(buf, offs[j + 1], 0.0, f32, u8)
            _put_f32(buf, offs[j + 2], -thrust_n, f32, u8)
            j += 3
        elif topic == 6:  # vehicle_torque_setpoint
            for k in range(3):
                _put_f32(buf, offs[j + k], torque[k], f32, u8)
            j += 3
        elif topic == 7:  # rotor_speeds
            for k in range(4):
                _put_f32(buf, offs[j + k], rotor_cmd[k], f32, u8)
                _put_f32(buf, offs[j + 4 + k], state[w + k], f32, u8)
            j += 8
        else:  # controller_status: one byte each
            buf[offs[j]] = ctrl
            buf[offs[j + 1]] = singular
            buf[offs[j + 2]] = saturated
            buf[offs[j + 3]] = armed
            buf[offs[j + 4]] = main
            buf[offs[j + 5]] = sub
            buf[offs[j + 6]] = landed
            j += 7


class _BackgroundFile:
    """Bytes appended in the loop, written to disk by a thread: the tick never waits on
    the disk (a write can stall for hundreds of ms when the page cache is under pressure)."""

    CHUNK = 64 * 1024

    def __init__(self, path: Path):
        self._f = open(path, "wb")  # noqa: SIM115 - closed by the writer thread
        self._buf = bytearray()
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="quadfc-ulog", daemon=True)
        self._thread.start()
        self.closed = False

    def write(self, data: bytes) -> None:
        self._buf += data
        if len(self._buf) >= self.CHUNK:
            self._queue.put(bytes(self._buf))
            self._buf.clear()

    def _run(self) -> None:
        while (chunk := self._queue.get()) is not None:
            self._f.write(chunk)
        self._f.close()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._queue.put(bytes(self._buf))
        self._queue.put(None)
        self._thread.join()


class ULogWriter:
    """Writes a ULog file: call :meth:`write` per topic sample, :meth:`close` at the end."""

    def __init__(self, path: str | Path, info: dict[str, str] | None = None,
                 params: dict[str, float | int] | None = None, start_us: int = 0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = _BackgroundFile(self.path)
        self._f.write(HEADER_MAGIC + bytes([ULOG_VERSION]) + struct.pack("<Q", start_us))
        # flag bits: no compat/incompat flags, no appended data
        self._f.write(_msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0)))
        for topic, fields in TOPICS.items():
            body = "".join(f"{t} {n};" for t, n in (("uint64_t", "timestamp"),) + fields)
            self._f.write(_msg(b"F", f"{topic}:{body}".encode()))
        for key, value in (info or {}).items():
            raw = value.encode()
            k = f"char[{len(raw)}] {key}".encode()
            self._f.write(_msg(b"I", bytes([len(k)]) + k + raw))
        for name, value in (params or {}).items():
            if isinstance(value, int):
                k = f"int32_t {name}".encode()
                raw = struct.pack("<i", value)
            else:
                k = f"float {name}".encode()
                raw = struct.pack("<f", value)
            self._f.write(_msg(b"P", bytes([len(k)]) + k + raw))
        self._packers: dict[str, tuple[struct.Struct, int, int]] = {}
        for topic in TOPICS:
            self._packers[topic] = packer = _data_packer(topic)
            self._f.write(_msg(b"A", struct.pack("<BH", 0, packer[2]) + topic.encode()))

    def write(self, topic: str, timestamp_us: int, *values) -> None:
        packer, size, msg_id = self._packers[topic]
        self._f.write(packer.pack(size, 68, msg_id, timestamp_us, *values))  # 68 = 'D'

    def write_bytes(self, data: bytes) -> None:
        """Raw ULog messages (from :func:`row_packer`'s Struct)."""
        self._f.write(data)

    def log_string(self, timestamp_us: int, level: int, text: str) -> None:
        raw = text.encode("utf-8", "replace")
        self._f.write(_msg(b"L", struct.pack("<BQ", ord("0") + level, timestamp_us) + raw))

    def close(self) -> None:
        self._f.close()


class ULogRecorder:
    """The flight_log task of the emulator: one ULog per arming (PX4's default, SDLOG_MODE
    0: from arming to disarming), 100 Hz rows, named by wall-clock start time."""

    def __init__(self, sim, log_dir: Path):
        self.sim = sim
        self.log_dir = Path(log_dir)
        self.writer: ULogWriter | None = None
        self.paths: list[Path] = []
        #: the battery_status and loop_timing messages go out with the first row at or
        #: after these times [µs], on their grids (multiples of SLOW_EVERY_US and 1 s):
        #: ticks the navigation row's Python runs at too (fc/segment.py)
        self._slow_next_us = 0
        self._slow_tick = 0  # the first tick whose time reaches it (kernel_rows)
        self._timing_next_us = 0
        self._task = None  # the flight_log row's Task (kernel_rows)
        self._row, self._row_headers = _ROW, _ROW_HEADERS
        # the rows written in place by _row_kernel, ROWS_PER_WRITE of them back to back:
        # the headers once, here, the values each run; to the file in one write before
        # anything else is (_write_rows): the file's order is the rows' and messages' own
        zeros = [v for h, n in zip(_ROW_HEADERS, _ROW_VALUES, strict=True)
                 for v in (*h, *(0,) * n)]
        row = _ROW.pack(*zeros)
        self._row_size = len(row)
        self._buf = np.frombuffer(bytearray(row * ROWS_PER_WRITE), dtype=np.uint8)
        self._view = memoryview(self._buf)
        self._at = 0  # bytes of rows in the buffer, not yet written

    def _open(self) -> ULogWriter:
        fc, sim = self.sim.fc, self.sim
        stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
        info = {"sys_name": "quadfc", "ver_hw": "SITL", "ver_sw": "quadfc-0.1.0",
                "sys_uuid": f"quadfc-{fc.sysid}", "airframe": sim.airframe.name,
                "controller": fc.controller.name}
        path = self.log_dir / f"{stamp}_vehicle{fc.sysid}_{len(self.paths):03d}.ulg"
        self.paths.append(path)
        self._at = 0
        return ULogWriter(path, info, dict(fc.params.items()), start_us=fc.time_us)

    def _write_rows(self) -> None:
        """The buffered rows to the file (before any other message, and at the close)."""
        if self._at:
            self.writer.write_bytes(self._view[:self._at])
            self._at = 0

    def kernel_rows(self) -> int:
        """How many of the row's next runs the flight loop's compiled segment may do
        (fc/segment.py), as :func:`_row_kernel` calls on ``_buf`` from ``_at`` and
        :meth:`kernel_rows_done` after them, the same bytes as :meth:`task_flight_log`:
        the rows before the first one at or after the next multiple of ``SLOW_EVERY_US``
        (``_slow_next_us``: that row's battery and timing messages are Python's), as many
        as the buffer holds; none where a file opens or closes; any number (-1) while
        disarmed with no file open (the runs do nothing)."""
        sim = self.sim
        if not sim.fc.armed:
            return -1 if self.writer is None else 0
        if self.writer is None or not KERNEL_ROW:
            return 0
        task = self._task
        if task is None:
            task = self._task = sim.scheduler.task("flight_log")
        rows = -(-(self._slow_tick - task.next_tick) // task.interval_ticks)
        room = ROWS_PER_WRITE - 1 - self._at // self._row_size  # (the slow row's own)
        return max(0, min(rows, room))

    def kernel_rows_done(self, rows: int) -> None:
        """The compiled segment wrote ``rows`` rows into the buffer (:meth:`kernel_rows`)."""
        self._at += rows * self._row_size

    def task_flight_log(self) -> None:
        sim, fc = self.sim, self.sim.fc
        if not fc.armed:
            if self.writer is not None:
                self.close()
            return
        if self.writer is None:
            self.writer = self._open()
        t = fc.time_us
        sp, out = fc.setpoint, fc.output
        if KERNEL_ROW:  # the row in place, one kernel call (~1.5 µs; the Struct ~5.5)
            if self._at + self._row_size > len(self._buf):  # (full: cannot be, at 100 Hz)
                self._write_rows()
            main, sub = fc.px4_mode
            _row_kernel(self._buf, self._at, t, sim.state, sp.pos_ned_m, sp.vel_ned_m_s,
                        sp.acc_ned_m_s2, float(sp.yaw_rad), out.q_target, float(out.thrust_n),
                        float(fc.max_thrust_n), out.torque_frd_nm, fc.rotor_cmd_rad_s,
                        int(fc.params["CTRL_TYPE"]), int(bool(out.singular)),
                        int(bool(fc.saturated)), 1, int(main), int(sub),  # armed: see above
                        int(fc.landed_state))
            self._at += self._row_size
        else:
            self.writer.write_bytes(self.row_bytes(t))
        # every SLOW_EVERY_US: the buffer (the rows since the last time, ROWS_PER_WRITE at
        # 100 Hz) goes to the file, then the battery (10 Hz is plenty) and at 1 Hz the loop
        # timing (as PX4's cpuload: the percentiles cost)
        if t >= self._slow_next_us:
            self._slow_next_us = slow = next_on_grid(t, SLOW_EVERY_US)
            self._slow_tick = first_tick_at(slow, sim.scheduler.base_rate_hz)
            self._write_rows()
            w = self.writer
            v, a, rem = fc.battery
            w.write("battery_status", t, v, a, rem)
            if t >= self._timing_next_us:
                self._timing_next_us = next_on_grid(t, 1_000_000)
                sched = sim.scheduler
                w.write("loop_timing", t, sched.load_percent,
                        sched.tick_hist.quantile_ns(0.99) / 1e3,
                        sched.late_hist.quantile_ns(0.99) / 1e3, sched.slipped_ticks,
                        sum(task.overruns for task in sched.tasks))

    def row_bytes(self, t: int) -> bytes:
        """The 100 Hz row (ROW_TOPICS) packed with ``struct``: what the kernel writes
        (a big-endian host packs this way; test_ulog.py compares the two)."""
        sim, fc = self.sim, self.sim.fc
        s = sim.state.tolist()  # plain floats: unpacking them is cheaper than numpy scalars
        sp, out = fc.setpoint, fc.output
        w0, x, y, z = s[QUAT]
        # quat.heading_of's expression on the floats at hand (a kernel call costs more)
        yaw = math.atan2(2.0 * (w0 * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        thrust_n = out.thrust_n
        h = self._row_headers
        # one pack for the row (ROW_TOPICS, in order): header, timestamp, fields
        return self._row.pack(
            *h[0], t, w0, x, y, z,                                         # vehicle_attitude
            *h[1], t, *s[POS_VEL], yaw,                               # vehicle_local_position
            *h[2], t, *sp.pos_ned_m.tolist(), *sp.vel_ned_m_s.tolist(),  # ..._setpoint
            *sp.acc_ned_m_s2.tolist(), sp.yaw_rad,
            *h[3], t, *s[RATE],                                      # vehicle_angular_velocity
            *h[4], t, *out.q_target.tolist(), 0.0, 0.0,           # vehicle_attitude_setpoint
            -thrust_n / max(fc.max_thrust_n, 1e-9),
            *h[5], t, 0.0, 0.0, -thrust_n,                          # vehicle_thrust_setpoint
            *h[6], t, *out.torque_frd_nm.tolist(),                  # vehicle_torque_setpoint
            *h[7], t, *fc.rotor_cmd_rad_s.tolist(), *s[ROTOR],                   # rotor_speeds
            *h[8], t, int(fc.params["CTRL_TYPE"]), bool(out.singular),      # controller_status
            bool(fc.saturated), fc.armed, *fc.px4_mode[0:2], int(fc.landed_state))

    def log_statustext(self, severity: int, text: str) -> None:
        if self.writer is None and self.sim.fc.armed:  # "Armed" opens the log it is in
            self.writer = self._open()
        if self.writer is not None:
            self._write_rows()
            self.writer.log_string(self.sim.fc.time_us, severity, text)

    def close(self) -> None:
        if self.writer is not None:
            self._write_rows()
            self.writer.close()
            self.writer = None

