"""A lossy UDP relay (a thread) between a ground station and the vehicle, on 127.0.0.1.

    vehicle --(telemetry, replies)--> [vehicle_port]  relay  [client side] --> client_port
    vehicle <--(commands, items)----- [vehicle side]  relay  [client_port] <-- client

The vehicle's output is ``relay.vehicle_port``; the client listens on ``client_port`` and
learns the relay's client-side address from the first datagram (pymavlink ``udpin``). Each
direction has its own seeded RNG: ``drop`` (probability a datagram is lost), ``dup``
(it is sent twice) and ``reorder`` (it is held back and sent after the next one). ``cut``
drops everything, both ways, while set (a link that went away). Bounded: the thread
stops by itself after ``max_s``.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field


@dataclass
class Faults:
    drop: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    seed: int = 1
    rng: random.Random = field(init=False)
    held: bytes | None = field(default=None, init=False)
    passed: int = field(default=0, init=False)
    dropped: int = field(default=0, init=False)

    def __post_init__(self):
        self.rng = random.Random(self.seed)

    def apply(self, data: bytes) -> list[bytes]:
        """What goes out for ``data`` (in order)."""
        r = self.rng
        if r.random() < self.drop:
            self.dropped += 1
            return []
        out = [data, data] if r.random() < self.dup else [data]
        if self.held is not None:
            out.append(self.held)  # the held one after this one: swapped
            self.held = None
        elif r.random() < self.reorder:
            self.held = out.pop(0)
        self.passed += len(out)
        return out


class LossyRelay:
    def __init__(self, client_port: int, up: Faults | None = None, down: Faults | None = None,
                 max_s: float = 120.0):
        self.up = up or Faults()  # client -> vehicle
        self.down = down or Faults(seed=2)  # vehicle -> client
        self.client_addr = ("127.0.0.1", client_port)
        self.vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_sock.bind(("127.0.0.1", 0))
        self.client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_sock.bind(("127.0.0.1", 0))
        for s in (self.vehicle_sock, self.client_sock):
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.vehicle_port = self.vehicle_sock.getsockname()[1]
        self.vehicle_addr: tuple[str, int] | None = None
        self.cut = False
        self.max_s = max_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t_end = time.monotonic() + self.max_s
        socks = [self.vehicle_sock, self.client_sock]
        while not self._stop.is_set() and time.monotonic() < t_end:
            readable, _, _ = select.select(socks, [], [], 0.01)
            for s in readable:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.vehicle_sock:
                    self.vehicle_addr = addr
                    if self.cut:
                        continue
                    for d in self.down.apply(data):
                        self._send(self.client_sock, d, self.client_addr)
                elif self.vehicle_addr is not None and not self.cut:
                    for d in self.up.apply(data):
                        self._send(self.vehicle_sock, d, self.vehicle_addr)

    @staticmethod
    def _send(sock, data, addr) -> None:
        try:
            sock.sendto(data, addr)
        except OSError:
            pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.vehicle_sock.close()
        self.client_sock.close()
