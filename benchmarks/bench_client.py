"""A small ground station for the benchmarks: one UDP socket, frames split by hand.

Every message the vehicle sends arrives in its own datagram (fc/mavlink/transport.py), but
the splitter walks a datagram frame by frame anyway. Only the messages a measurement asks
for are decoded by pymavlink (CRC check, unpacking); the rest are counted by message id
from the header, so a client that keeps up with a vehicle running 100x real time costs a
few microseconds per datagram.

The socket binds 127.0.0.1 port 0 (the kernel picks a free port), so a benchmark never
collides with a user's emulator or ground station.
"""

from __future__ import annotations

import selectors
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable

from pymavlink.dialects.v20 import common as mavlink

M = mavlink
PREARM_BIT = M.MAV_SYS_STATUS_PREARM_CHECK  # 0x10000000


def split_frames(data: bytes) -> list[tuple[int, bytes]]:
    """``(msg_id, frame bytes)`` for each MAVLink 1/2 frame in a datagram (no CRC check)."""
    out = []
    i, n = 0, len(data)
    while i + 8 <= n:
        magic = data[i]
        if magic == 0xFD:
            plen, incompat = data[i + 1], data[i + 2]
            flen = 12 + plen + (13 if incompat & 1 else 0)
            msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        elif magic == 0xFE:
            plen = data[i + 1]
            flen = 8 + plen
            msg_id = data[i + 5]
        else:
            i += 1
            continue
        out.append((msg_id, data[i:i + flen]))
        i += flen
    return out


class Client:
    """MAVLink 2 ground station (sysid 255, compid 190 as QGC) on an ephemeral port."""

    def __init__(self, sysid: int = 255, compid: int = 190, rcvbuf: int = 8 << 20):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.bind(("127.0.0.1", 0))
        self.port: int = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.vehicle: tuple[str, int] | None = None
        self.counts: Counter = Counter()  # msg_id -> frames received
        self.n_datagrams = 0
        self.n_bytes = 0
        self.last_hb_sent = -1e9
        #: callbacks on every decoded message of an id: fn(t_arrival_s, msg)
        self.watch: dict[int, list[Callable]] = {}

    def close(self) -> None:
        self.sock.close()

    # -- sending ---------------------------------------------------------------------------
    def send(self, msg) -> None:
        if self.vehicle is None:
            raise RuntimeError("vehicle address unknown (nothing received yet)")
        self.sock.sendto(msg.pack(self.mav), self.vehicle)

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        self.last_hb_sent = time.monotonic()

    def keepalive(self) -> None:
        """A GCS HEARTBEAT once a second (the vehicle's link-loss failsafe listens)."""
        if self.vehicle is not None and time.monotonic() - self.last_hb_sent >= 1.0:
            self.heartbeat()

    def command_long(self, command: int, *params: float, confirmation: int = 0,
                     target: tuple[int, int] = (1, 1)) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(target[0], target[1], command, confirmation,
                                               *p))

    # -- receiving -------------------------------------------------------------------------
    def poll(self, timeout_s: float, want: Iterable[int] = ()) -> list[tuple[float, object]]:
        """Read what is waiting (blocking up to ``timeout_s`` for the first datagram).

        Returns ``(arrival time, decoded message)`` for the frames whose id is in ``want``;
        frames with a watcher are decoded and handed to it; every frame is counted.
        """
        want = set(want)
        decode = want | set(self.watch)
        out = []
        sock = self.sock
        sock.settimeout(timeout_s)
        try:
            data, addr = sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError):
            return out
        sock.setblocking(False)
        while True:
            t = time.perf_counter()
            if self.vehicle is None:
                self.vehicle = addr
            self.n_datagrams += 1
            self.n_bytes += len(data)
            for msg_id, frame in split_frames(data):
                self.counts[msg_id] += 1
                if msg_id in decode:
                    try:
                        msg = self.mav.decode(bytearray(frame))
                    except Exception:  # noqa: BLE001 - a bad frame is just not counted
                        continue
                    if msg_id in want:
                        out.append((t, msg))
                    for fn in self.watch.get(msg_id, ()):
                        fn(t, msg)
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
        return out

    def wait_for(self, msg_id: int, cond: Callable[[object], bool] | None = None,
                 timeout_s: float = 5.0, keepalive: bool = True):
        """The first ``(arrival time, msg)`` of ``msg_id`` satisfying ``cond``, or None."""
        deadline = time.perf_counter() + timeout_s
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            for t, msg in self.poll(min(left, 0.2), (msg_id,)):
                if msg.get_msgId() == msg_id and (cond is None or cond(msg)):
                    return t, msg
            if keepalive:
                self.keepalive()

    def pump(self, seconds: float, want: Iterable[int] = ()) -> list[tuple[float, object]]:
        """Keep the link alive (drain, heartbeats) for ``seconds``; return wanted messages."""
        end = time.perf_counter() + seconds
        out = []
        while (left := end - time.perf_counter()) > 0:
            out += self.poll(min(left, 0.1), want)
            self.keepalive()
        return out


class Drain:
    """Background thread that reads and counts everything arriving on some sockets.

    The "connected client" of the lockstep runs: it receives every datagram (so the
    vehicle's sends succeed and cost what they cost with a real ground station), counts
    them, and sends a GCS HEARTBEAT to each vehicle once a second.
    """

    def __init__(self, clients: list[Client]):
        self.clients = clients
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="drain", daemon=True)
        self.cpu_s = 0.0

    def start(self) -> Drain:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        for c in self.clients:
            c.sock.setblocking(False)
            sel.register(c.sock, selectors.EVENT_READ, c)
        buf = bytearray(65536)
        t_cpu = time.thread_time()
        while not self._stop.is_set():
            for key, _ in sel.select(0.1):
                c: Client = key.data
                sock = c.sock
                counts = c.counts
                while True:
                    try:
                        n, addr = sock.recvfrom_into(buf)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if c.vehicle is None:
                        c.vehicle = addr
                    c.n_datagrams += 1
                    c.n_bytes += n
                    if n > 10 and buf[0] == 0xFD:
                        counts[buf[7] | (buf[8] << 8) | (buf[9] << 16)] += 1
            for c in self.clients:
                try:
                    c.keepalive()
                except OSError:
                    pass
        self.cpu_s = time.thread_time() - t_cpu
        sel.close()
