"""A minimal ground station for the tests: a UDP socket and pymavlink's encoder/parser.

The socket binds 127.0.0.1 port 0, so the kernel hands out a port nobody else holds (no
SO_REUSEADDR: a busy port can never be shared by accident). Every datagram is parsed on
its own and each message is stamped with its arrival wall time.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # common + ArduPilot (SIMSTATE)


class Gcs:
    """A ground-station client talking MAVLink 2 to the vehicle over UDP.

    Parameters
    ----------
    sysid, compid : int
        Our MAVLink identity (QGC 255/190, MAVSDK 245/190, MAVProxy 255/230).
    vehicle : (host, port), optional
        Where the vehicle listens; if None, learned from its first datagram.
    """

    def __init__(self, sysid: int = 255, compid: int = 190,
                 vehicle: tuple[str, int] | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.sysid, self.compid = sysid, compid
        self.vehicle = vehicle
        self._pending: list = []  # messages received but not yet matched (recv_match)

    def close(self) -> None:
        self.sock.close()

    # -- sending ---------------------------------------------------------------------------
    def _vehicle_addr(self) -> tuple[str, int]:
        if self.vehicle is None:
            self.recv(timeout=2.0)
            if self.vehicle is None:
                raise TimeoutError("no datagram from the vehicle: address unknown")
        return self.vehicle

    def send(self, msg) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(data, self._vehicle_addr())

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self._vehicle_addr())

    def command_long(self, command: int, *params: float, target_system: int = 1,
                     target_component: int = 1, confirmation: int = 0) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(target_system, target_component, command,
                                               confirmation, *p))

    def command_int(self, command: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0,
                    z=0.0, target_system: int = 1, target_component: int = 1) -> None:
        self.send(self.mav.command_int_encode(target_system, target_component, frame, command,
                                              0, 0, p1, p2, p3, p4, x, y, z))

    # -- receiving -------------------------------------------------------------------------
    def recv(self, timeout: float = 1.0) -> list:
        """Messages of the next datagram (empty on timeout)."""
        self.sock.settimeout(max(timeout, 1e-4))
        try:
            data, addr = self.sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError):
            return []
        if self.vehicle is None:
            self.vehicle = addr
        now = time.monotonic()
        msgs = [m for m in (self.mav.parse_buffer(data) or [])
                if m.get_type() != "BAD_DATA"]
        for m in msgs:
            m.wall_s = now
        return msgs

    def recv_match(self, type: str | tuple | None = None,  # noqa: A002 - pymavlink's name
                   condition: Callable | None = None, timeout: float = 2.0):
        """The first message of ``type`` (a name or tuple of names) satisfying ``condition``.

        A datagram may carry several frames (the vehicle batches a tick's telemetry): the
        messages after the match are kept for the next call, as pymavlink's own does.
        """
        types = (type,) if isinstance(type, str) else type
        end = time.monotonic() + timeout
        pending = self._pending
        while True:
            while pending:
                m = pending.pop(0)
                if (types is None or m.get_type() in types) and \
                        (condition is None or condition(m)):
                    return m
            left = end - time.monotonic()
            if left <= 0:
                return None
            pending.extend(self.recv(left))

    def collect(self, duration_s: float, type: str | tuple | None = None,  # noqa: A002
                condition: Callable | None = None) -> list:
        """All messages (of ``type``) received during ``duration_s`` of wall time."""
        types = (type,) if isinstance(type, str) else type
        out = [m for m in self._pending if (types is None or m.get_type() in types)
               and (condition is None or condition(m))]
        self._pending.clear()
        end = time.monotonic() + duration_s
        while (left := end - time.monotonic()) > 0:
            out.extend(m for m in self.recv(left)
                       if (types is None or m.get_type() in types)
                       and (condition is None or condition(m)))
        return out

    def drain(self) -> None:
        """Discard everything already queued."""
        self._pending.clear()
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recvfrom(65536)
        except (BlockingIOError, InterruptedError):
            pass
        finally:
            self.sock.setblocking(True)

    def ack(self, command: int, timeout: float = 2.0):
        """The next COMMAND_ACK for ``command``."""
        return self.recv_match("COMMAND_ACK", lambda m: m.command == command, timeout)
