"""UDP transport: unconnected non-blocking sockets, the outputs and every client that talks.

As PX4 SITL: one socket per output (bound to a local port, e.g. 18570 for 14550 and 14580
for 14540), ``sendto`` the output from the first tick without waiting for traffic, and
remember every address that sends to us so it gets the telemetry and our replies too. One
destination per remote address (the socket it last used), so a client listening on an
output port is never sent a message twice.

Each destination has its own MAVLink sequence number: a reply unicast to one client must
not show up as a gap (packet loss) in another client's link statistics.

Errors are part of normal life on UDP and never leave this module: ECONNREFUSED (the
ICMP port-unreachable of a ground station that is not running, reported on the next
``sendto`` or ``recvfrom``), EAGAIN and ENOBUFS (a full buffer) are counted and dropped.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from fc.mavlink.codec import frame
from fc.mavlink.signing import Signing

Address = tuple[str, int]

#: a datagram larger than this is dropped unread (MAVLink frames are <= 280 bytes; a
#: datagram may carry a few)
MAX_DATAGRAM = 4096
#: receive buffer per socket: absorbs a burst while the loop is busy (a 1000-item mission
#: upload from a fast client, a parameter storm)
RCVBUF_BYTES = 1 << 20
#: datagrams read per socket per call, and the CPU time after which reading stops [s]:
#: reading is ~1 µs a datagram, handling several, so reading ahead keeps the kernel buffer
#: from overflowing under a flood (where it would drop good clients' datagrams too)
READ_PER_SOCKET = 128
READ_BUDGET_S = 100e-6
#: datagrams queued per source address (a burst of 1000 from one client is kept), bytes
#: queued in all, and source addresses with queued datagrams at once; beyond, dropped
SOURCE_QUEUE = 1024
QUEUE_BYTES = 4 << 20
MAX_SOURCES = 64


@dataclass(eq=False)
class Destination:
    """One remote address we send to."""

    addr: Address
    sock: socket.socket
    permanent: bool  # an output: never forgotten
    last_heard_s: float  # wall time of its last valid frame (-inf if never)
    seq: int = 0  # our MAVLink sequence number on this destination


@dataclass(slots=True)
class Source:
    """Who sent a message: MAVLink ids, where to reply, and the raw payload."""

    sysid: int
    compid: int
    dest: Destination
    raw: bytes  # payload as received, zero-extended to the message's full length


@dataclass
class LinkStats:
    """Counters for benchmarks and SYS_STATUS (all since start)."""

    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_msgs: int = 0
    rx_bad: int = 0  # corrupt/truncated frames and datagrams without any valid frame
    rx_unknown: int = 0  # frames with a message id outside the common dialect
    rx_oversized: int = 0
    rx_ignored: int = 0  # valid, but for another system/component or our own echo
    rx_unsigned: int = 0  # signing on: valid frames dropped for lack of a signature
    rx_bad_signature: int = 0  # signing on: frames whose signature is wrong
    rx_replay: int = 0  # signing on: correctly signed frames with an old timestamp
    rx_shed: int = 0  # datagrams dropped unread by the per-source fairness limit
    tx_msgs: int = 0  # frames handed to the kernel (one per destination)
    tx_bytes: int = 0
    tx_errors: int = 0  # sendto failures (ECONNREFUSED, EAGAIN, ENOBUFS ...)
    handler_errors: int = 0  # exceptions caught inside the endpoint (a bug if not 0)


class UdpTransport:
    """Sockets and destinations.

    Parameters
    ----------
    outputs : list of (host, port)
        Where to send from the start (GCS 14550, MAVSDK 14540).
    bind_ports : list of int, optional
        Local port of each output's socket (PX4 SITL: 18570, 14580); None or 0 picks an
        ephemeral port. A busy port raises ``OSError`` here, at construction.
    bind_host : str
        Local address of the sockets.
    sysid, compid : int
        Our MAVLink identity (frame headers).
    wall_clock : callable() -> float
        Monotonic wall time [s], for forgetting silent clients.
    peer_timeout_s : float
        A client not heard for this long is forgotten (outputs never are).
    max_peers : int
        At most this many learned clients (a spoofing flood cannot grow the list).
    """

    def __init__(self, outputs: list[Address], bind_ports: list[int] | None, bind_host: str,
                 sysid: int, compid: int, wall_clock: Callable[[], float],
                 peer_timeout_s: float = 15.0, max_peers: int = 16):
        self.sysid = sysid
        self.compid = compid
        self.wall_clock = wall_clock
        self.peer_timeout_s = peer_timeout_s
        self.max_peers = max_peers
        self.stats = LinkStats()
        ports = list(bind_ports) if bind_ports else [0] * len(outputs)
        if len(ports) != len(outputs):
            raise ValueError(f"{len(ports)} bind ports for {len(outputs)} outputs")
        if not outputs:
            raise ValueError("at least one output is needed (it owns the socket we listen on)")
        self.sockets: list[socket.socket] = []
        self.dests: dict[Address, Destination] = {}
        self._rx_first = 0
        self._read_first = 0
        self._queued_bytes = 0
        self._queues: dict[Address, deque[tuple[bytes, socket.socket]]] = {}
        #: MAVLink 2 signing of everything sent (None: unsigned); set by the endpoint
        self.signing: Signing | None = None
        self._link_ids: dict[socket.socket, int] = {}
        self._batching = False  # see begin_batch
        #: frames framed but not sent yet, per destination: a batch's, and with hold on
        #: those of the batches since the last send (see flush; read-only outside)
        self.pending: dict[Destination, bytearray] = {}
        #: fill datagrams across ticks (see flush); off by default, set by the loop
        self.hold = False
        #: hold every batch until :meth:`flush_held` (a paced loop's burst of ticks: one
        #: datagram per destination per wake-up, sent before the loop sleeps)
        self.hold_all = False
        self._flushed_ns = 0  # monotonic time of the last flush that sent
        #: the clock of the hold (wall time, ns); tests freeze it to make holding exact
        self.monotonic_ns = time.monotonic_ns
        try:
            for (host, port), local_port in zip(outputs, ports, strict=True):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.sockets.append(sock)
                # no SO_REUSEADDR: two programs on one port would split the traffic
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
                sock.bind((bind_host, int(local_port or 0)))
                sock.setblocking(False)
                self._link_ids[sock] = len(self.sockets) - 1  # signing link id
                addr = (socket.gethostbyname(host), int(port))
                self.dests[addr] = Destination(addr, sock, True, float("-inf"))
        except OSError:
            self.close()
            raise
        # one poll(0) syscall tells whether any socket has data: the common, idle tick
        # costs that instead of a failing recvfrom per socket
        self._poller = select.poll()
        for sock in self.sockets:
            self._poller.register(sock, select.POLLIN)

    @property
    def local_addresses(self) -> list[Address]:
        """(host, port) each socket is bound to, in the order of the outputs."""
        return [s.getsockname() for s in self.sockets]

    def close(self) -> None:
        self.flush_held()
        for sock in self.sockets:
            sock.close()
        self.sockets = []
        self.dests = {}
        self._queues = {}
        self._queued_bytes = 0

    # -- receiving -------------------------------------------------------------------------
    def receive(self, max_datagrams: int) -> Iterator[tuple[bytes, Destination]]:
        """Yield waiting datagrams with their sender, fairly: round-robin over senders,
        at most ``max_datagrams`` per sender per call.

        Reading and handling are split, so that a flood cannot starve a well-behaved client
        that shares its socket (a ground station and a flooder both sending to 14550): the
        sockets are first read cheaply (``recvfrom`` only, up to ``READ_PER_SOCKET`` per
        socket and ``READ_BUDGET_S``) into one queue per source address, which drains the
        kernel buffer faster than a flooder fills it, so the kernel does not drop the good
        client's datagrams behind the flood's. A source whose queue holds
        ``SOURCE_QUEUE`` datagrams (or when ``QUEUE_BYTES`` are queued in all) has the excess
        dropped unread (``stats.rx_shed``).
        Then the queues are served in turn; what the caller does not consume (its CPU
        budget ran out) waits for the next call.

        The sender's :class:`Destination` is the known one, or a new one that is not yet
        remembered: the endpoint calls :meth:`confirm` once a datagram carried a valid
        (and, with signing, authenticated) frame, so junk and unsigned traffic never makes
        a client of its sender. Oversized datagrams are dropped.
        """
        self._read()
        queues = self._queues
        if not queues:
            return
        served = dict.fromkeys(queues, 0)
        # rotate the starting source each call: no sender is always first
        order = list(queues)
        self._rx_first = (self._rx_first + 1) % len(order)
        order = order[self._rx_first:] + order[:self._rx_first]
        while order:
            still = []
            for addr in order:
                q = queues.get(addr)
                if not q:
                    queues.pop(addr, None)
                    continue
                data, sock = q.popleft()
                self._queued_bytes -= len(data)
                served[addr] += 1
                yield data, self._peer(addr, sock)
                if q and served[addr] < max_datagrams:
                    still.append(addr)
                elif not q:
                    queues.pop(addr, None)
            order = still

    def waiting(self) -> bool:
        """Whether :meth:`receive` has anything to yield (queued or on a socket)."""
        return bool(self._queues) or bool(self._poller.poll(0))

    def _read(self) -> None:
        """Move waiting datagrams from the sockets into the per-source queues."""
        if not self._poller.poll(0):
            return
        stats = self.stats
        queues = self._queues
        t_end = time.perf_counter() + READ_BUDGET_S
        socks = self.sockets
        self._read_first = (self._read_first + 1) % max(1, len(socks))
        for sock in socks[self._read_first:] + socks[:self._read_first]:
            for n in range(READ_PER_SOCKET):
                if n & 15 == 15 and time.perf_counter() > t_end:
                    return
                try:
                    data, addr = sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except ConnectionRefusedError:
                    continue  # a stale ICMP port-unreachable from an earlier sendto
                except OSError:
                    stats.handler_errors += 1
                    break
                stats.rx_datagrams += 1
                stats.rx_bytes += len(data)
                if len(data) > MAX_DATAGRAM:
                    stats.rx_oversized += 1
                    continue
                q = queues.get(addr)
                if q is None:
                    if len(queues) >= MAX_SOURCES:
                        stats.rx_shed += 1  # more senders at once than we queue for
                        continue
                    q = queues[addr] = deque()
                if len(q) >= SOURCE_QUEUE or self._queued_bytes + len(data) > QUEUE_BYTES:
                    stats.rx_shed += 1
                    continue
                q.append((data, sock))
                self._queued_bytes += len(data)

    def _peer(self, addr: Address, sock: socket.socket) -> Destination:
        dest = self.dests.get(addr)
        if dest is None:
            return Destination(addr, sock, False, float("-inf"))
        if not dest.permanent:
            dest.sock = sock  # replies go back through the socket it last used
        return dest

    def confirm(self, dest: Destination) -> None:
        """``dest`` sent something valid: remember it (it gets telemetry), refresh it."""
        now = self.wall_clock()
        dest.last_heard_s = now
        if dest.permanent or self.dests.get(dest.addr) is dest:
            return
        if self._n_peers() >= self.max_peers:
            self.forget_silent(now)
        if self._n_peers() < self.max_peers:
            self.dests[dest.addr] = dest
        # else: its replies still go to ``dest``, but it gets no telemetry

    def _n_peers(self) -> int:
        return sum(not d.permanent for d in self.dests.values())

    def forget_silent(self, now: float | None = None) -> None:
        """Drop learned clients not heard for ``peer_timeout_s`` (outputs stay)."""
        now = self.wall_clock() if now is None else now
        stale = [a for a, d in self.dests.items()
                 if not d.permanent and now - d.last_heard_s > self.peer_timeout_s]
        for addr in stale:
            del self.dests[addr]

    # -- sending ---------------------------------------------------------------------------
    #: largest datagram a batch makes [bytes]: a few frames, well under any MTU
    BATCH_BYTES = 1200

    def begin_batch(self) -> None:
        """Collect what is sent from now on, per destination, until :meth:`flush`.

        PX4 does the same with its UDP links: the frames of one loop go out together, one
        ``sendto`` per destination instead of one per frame (a syscall costs more than
        encoding a message). Every MAVLink parser reads several frames from a datagram.
        """
        self._batching = True

    #: with holding on, a batch flushed sooner than this after the previous one is held
    #: for the next [ns]. A send wakes the client: ~25-80 µs of CPU on a VM, more than a
    #: tick; 2 ms bounds the syscalls of a 100x lockstep run by the data (a full 1200-byte
    #: datagram every ~150 simulated ms) rather than the hold (PX4's MAVLink loop itself
    #: sends every 1.5-10 ms: MAVLINK_MIN/MAX_INTERVAL, mavlink_main.h)
    HOLD_NS = 2_000_000

    def flush(self) -> None:
        """End the batch: send what is pending, as few datagrams as fit.

        With :attr:`hold` on (a free-running lockstep loop, which ticks every ~10 µs of
        wall time) and the previous send less than ``HOLD_NS`` of wall time ago, the
        pending frames are held and topped up by the next batches: a few full datagrams
        instead of one syscall per tick. Wall time, not the injectable protocol clock: this
        is about the cost of syscalls. Held bytes go out before any direct send (sequence
        numbers stay in order), and when holding is turned off (the loop does when it
        returns) and at :meth:`close`.
        """
        self._batching = False
        if self.pending and not self.hold_all and not (
                self.hold and self.monotonic_ns() - self._flushed_ns < self.HOLD_NS):
            self.flush_held()

    def flush_held(self) -> None:
        """Send every pending frame now."""
        if not self.pending:
            return
        pending, self.pending = self.pending, {}
        self._flushed_ns = self.monotonic_ns()
        for dest, chunk in pending.items():  # never empty: a chunk starts with a frame
            self._sendto(dest, bytes(chunk))

    def send(self, msg_id: int, crc_extra: int, payload: bytes,
             dest: Destination | None = None) -> None:
        """Frame ``payload`` and send it to ``dest``, or to every destination when None."""
        if dest is not None:
            self._send_one(dest, msg_id, crc_extra, payload)
            return
        for d in self.dests.values():
            self._send_one(d, msg_id, crc_extra, payload)

    def send_all(self, items: list[tuple[int, int, bytes]]) -> None:
        """:meth:`send` of each ``(msg_id, crc_extra, payload)`` to every destination, in
        order: the same frames, sequence numbers and datagrams per destination, framed in
        one loop (the telemetry's due streams: fewer calls per frame than a :meth:`send`
        each; unsigned, the frame :func:`~fc.mavlink.codec.frame` makes)."""
        if not items:
            return
        if not self._batching or self.signing is not None:
            for msg_id, crc_extra, payload in items:
                self.send(msg_id, crc_extra, payload)
            return
        pending = self.pending
        limit = self.BATCH_BYTES
        sysid, compid = self.sysid, self.compid
        n = 0
        for dest in self.dests.values():
            seq = dest.seq
            chunk = pending.get(dest)
            if chunk is None:
                chunk = pending[dest] = bytearray()
            for msg_id, crc_extra, payload in items:
                data = frame(msg_id, crc_extra, payload, seq, sysid, compid)
                seq = (seq + 1) & 0xFF
                if chunk and len(chunk) + len(data) > limit:
                    self._sendto(dest, bytes(chunk))  # full: out it goes, in order
                    chunk.clear()
                chunk += data
            dest.seq = seq
            n += len(items)
        self.stats.tx_msgs += n

    def send_batch(self, items: list[tuple[int, int, bytes]]) -> None:
        """:meth:`begin_batch`, :meth:`send_all` of ``items``, :meth:`flush`: a batch of
        nothing else in one call."""
        self._batching = True
        try:
            self.send_all(items)
        finally:
            self.flush()

    def _send_one(self, dest: Destination, msg_id: int, crc_extra: int, payload: bytes) -> None:
        signing = self.signing
        if signing is None:
            data = frame(msg_id, crc_extra, payload, dest.seq, self.sysid, self.compid)
        else:
            data = frame(msg_id, crc_extra, payload, dest.seq, self.sysid, self.compid,
                         signing, self._link_ids.get(dest.sock, 0))
        dest.seq = (dest.seq + 1) & 0xFF
        self.stats.tx_msgs += 1
        if self._batching:  # appended to the destination's datagram-to-be
            chunk = self.pending.get(dest)
            if chunk is None:
                self.pending[dest] = bytearray(data)
            else:
                if len(chunk) + len(data) > self.BATCH_BYTES:
                    self._sendto(dest, bytes(chunk))  # full: out it goes, in order
                    chunk.clear()
                chunk += data
            return
        if self.pending:
            self.flush_held()  # earlier frames first: sequence numbers stay in order
        self._sendto(dest, data)

    def _sendto(self, dest: Destination, data: bytes) -> None:
        try:
            dest.sock.sendto(data, dest.addr)
        except OSError as exc:
            # ECONNREFUSED: nobody listening yet; EAGAIN/ENOBUFS: buffer full. Drop it.
            self.stats.tx_errors += 1
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS,
                                 errno.EWOULDBLOCK, errno.EHOSTUNREACH, errno.ENETUNREACH,
                                 errno.EPERM):
                self.stats.handler_errors += 1
            return
        self.stats.tx_bytes += len(data)
