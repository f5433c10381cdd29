"""The vehicle's MAVLink endpoint: the edge between the flight controller and the ground.

The flight controller's scheduler calls three tasks from its fixed-rate loop, in its own
thread (fc/tasks.py):

* :meth:`MavlinkEndpoint.task_receive` every base tick: drain the sockets (non-blocking,
  at most ``MAX_DATAGRAMS_PER_TICK`` per socket and ``RECEIVE_BUDGET_S`` of CPU), decode
  each datagram on its own, and dispatch each message to its handler (commands, mission,
  parameters, offboard);
* :meth:`MavlinkEndpoint.task_telemetry` every base tick: the streams due in simulated
  time, the flight controller's events (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT),
  parameter list batches and the loop-timing report;
* :meth:`MavlinkEndpoint.task_heartbeat` at 1 Hz.

None of them blocks, sleeps or raises: an exception inside a handler is counted
(``stats.handler_errors``), logged, and costs that one message only.

Examples
--------
>>> ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", 14550)])     # doctest: +SKIP
>>> ep.task_receive(); ep.task_telemetry(); ep.task_heartbeat()  # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence

from pymavlink.dialects.v20 import common as mavlink

from fc.manual import Sticks
from fc.mavlink.api import VehicleApi
from fc.mavlink.codec import Decoder
from fc.mavlink.commands import CommandHandler
from fc.mavlink.dialect import make_dialect
from fc.mavlink.files import ExposedFiles
from fc.mavlink.ftp import FtpServer
from fc.mavlink.logs import LogProtocol
from fc.mavlink.mission import MissionProtocol
from fc.mavlink.offboard import OffboardHandler
from fc.mavlink.params import ParamProtocol
from fc.mavlink.signing import Signing
from fc.mavlink.streams import ON_REQUEST, P, StreamScheduler, Telemetry
from fc.mavlink.transport import (
    MAX_DATAGRAM,
    Address,
    Destination,
    LinkStats,
    Source,
    UdpTransport,
)
from fc.scheduler import next_on_grid

log = logging.getLogger(__name__)

M = mavlink
DEFAULT_OUTPUTS: tuple[Address, ...] = (("127.0.0.1", 14550), ("127.0.0.1", 14540))

#: datagrams read per socket per tick, and the time after which the receive task stops
#: reading for this tick [s]: a flood costs the loop at most this much per tick (the rest
#: waits in the socket buffer); normal traffic is a few datagrams per tick
MAX_DATAGRAMS_PER_TICK = 32
RECEIVE_BUDGET_S = 250e-6
#: flight-controller events handled per tick
MAX_EVENTS_PER_TICK = 32
#: how often MISSION_CURRENT's content is compared for changes [µs of vehicle time], on
#: its grid (multiples of it, :func:`fc.scheduler.next_on_grid`): one navigation period at
#: the default FC_NAV_RATE (50 Hz), whose ticks are on it too. The navigation row, which changes the
#: mission's state, runs before the telemetry in a tick, so its change goes out that tick,
#: and the check adds no Python tick of its own to a compiled flight (fc/segment.py)
MISSION_CHECK_US = 20_000
#: free-running compiled segments skip the receive task up to the next multiple of this
#: [µs of simulated time] while nothing waits (receive_idle_until_us): ~0.1-0.3 ms of wall
#: time at 70-200x; on the navigation row's grid (as MISSION_CHECK_US), so the look falls
#: on a tick that runs Python rows anyway
FREE_RUNNING_RECEIVE_QUIET_US = 20_000
#: STATUSTEXT text field length
STATUSTEXT_LEN = 50


class MavlinkEndpoint:
    """MAVLink 2 over UDP for one vehicle (PX4 or ArduCopter identity, ids from ``fc``).

    Parameters
    ----------
    fc : fc.mavlink.api.VehicleApi
        The vehicle (``fc.vehicle.FlightController``): the endpoint uses only the members
        of that Protocol.
    outputs : sequence of (host, port)
        Ground ports sent to from the first tick: QGC/MAVProxy 14550, MAVSDK 14540.
    bind_ports : list of int, optional
        Local port of each output's socket (PX4 SITL: 18570, 14580); None/0 = ephemeral.
    wall_clock : callable() -> float
        Monotonic wall time [s] for protocol timeouts (mission re-requests, retries): the
        simulation may run 100x faster than a client can answer.
    bind_host : str
        Local address of the sockets.
    signing_key : bytes, optional
        MAVLink 2 message signing (fc/mavlink/signing.py, docs/SECURITY.md): the 32-byte
        secret. With a key, everything sent is signed, and of what arrives only correctly
        signed frames with a fresh timestamp are handled (unsigned ones are dropped
        silently except RADIO_STATUS; all counted in ``stats``). None: no signing.
    signing_clock : callable() -> float
        Unix time [s] for the signing timestamps (``time.time``).
    autopilot : str
        The identity, "px4" (default) or "ardupilot" (ArduCopter): fc/mavlink/dialect.py,
        the one place where the two differ.

    Attributes
    ----------
    stats : LinkStats
        Counters: rx datagrams/bytes/messages, bad frames, unknown ids, tx messages/errors.
    """

    def __init__(self, fc: VehicleApi, outputs: Sequence[Address] = DEFAULT_OUTPUTS,
                 bind_ports: list[int] | None = None,
                 wall_clock: Callable[[], float] = time.monotonic,
                 bind_host: str = "127.0.0.1", signing_key: bytes | None = None,
                 signing_clock: Callable[[], float] = time.time, autopilot: str = "px4"):
        self.signing = Signing(signing_key, signing_clock) if signing_key is not None \
            else None
        self.fc = fc
        self.sysid = int(fc.sysid)
        self.compid = int(fc.compid)
        self.wall_clock = wall_clock
        self.transport = UdpTransport(list(outputs), bind_ports, bind_host, self.sysid,
                                      self.compid, wall_clock)
        self.stats: LinkStats = self.transport.stats
        self.transport.signing = self.signing
        self.decoder = Decoder(self.signing)
        self._setup_signing_text_s = -math.inf
        self._carry = None  # the rest of a datagram whose handling ran out of budget
        self._polled = False  # a paced wake-up's first tick read the sockets (task_receive)
        self._burst = False  # a paced loop runs several ticks per wake-up (hold_until_flush)
        self._rx_quiet_until_us = 0  # receive_idle_until_us's current quiet stretch
        self._free_running = False  # (free_running)
        self.dialect = make_dialect(autopilot, fc)
        self.telemetry = Telemetry(fc, self.dialect)
        self.streams = StreamScheduler(self.min_stream_interval_us(),
                                       on_at_boot=self.dialect.streams_at_boot)
        #: the telemetry task does nothing before this simulated time [µs] unless an event,
        #: parameter traffic or a forced MISSION_CURRENT waits (task_telemetry)
        self._wake_us = -1
        self.streams.on_change = self._wake  # copied into every link's own set
        # the stream set of every link that did not set its own (PX4 runs one set per
        # MAVLink instance; a link here is one client address): SET_MESSAGE_INTERVAL gives
        # the link it came from its own copy, so another ground station's rates stay
        self.link_streams: dict[Destination, StreamScheduler] = {}
        self.commands = CommandHandler(self)
        self.mission = MissionProtocol(self)
        self.params = ParamProtocol(self)
        self.offboard = OffboardHandler(self)
        #: the files the ground may read (LOG_*, FTP); the emulator sets them, None: none
        self.files: ExposedFiles | None = None
        self.logs = LogProtocol(self)
        self.ftp = FtpServer(self)
        self.dialect.attach(self)
        self._timing_next_us = 0  # due at the first tick, which schedules the first report
        self._timing_scheduled = False
        self._mission_key: tuple | None = None
        #: the flight controller's mission_status_inputs() at the last full check
        self._mission_inputs: tuple | None = None
        self._mission_force = False
        self._mission_send = False  # a MISSION_CURRENT is due (_check_mission)
        self._mission_check_us = 0
        self._statustext_id = 0
        #: called with (severity, text) for the texts the endpoint itself says (refusals,
        #: upload results); the flight controller's own texts reach fc.text_listeners
        self.text_listeners: list = []
        self._n_errors_logged = 0
        self._handlers: dict[int, Callable] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.handle_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self.commands.handle_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self.commands.handle_set_mode,
            M.MAVLINK_MSG_ID_MISSION_COUNT: self.mission.handle_count,
            M.MAVLINK_MSG_ID_MISSION_ITEM_INT: self.mission.handle_item_int,
            M.MAVLINK_MSG_ID_MISSION_ITEM: self.mission.handle_item,
            M.MAVLINK_MSG_ID_MISSION_ACK: self.mission.handle_ack,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self.mission.handle_request_list,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self.mission.handle_request_int,
            M.MAVLINK_MSG_ID_MISSION_REQUEST: self.mission.handle_request,
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self.mission.handle_clear_all,
            M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self.mission.handle_set_current,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self.params.handle_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self.params.handle_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self.params.handle_set,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self.ftp.handle,
            M.MAVLINK_MSG_ID_LOG_REQUEST_LIST: self.logs.handle_request_list,
            M.MAVLINK_MSG_ID_LOG_REQUEST_DATA: self.logs.handle_request_data,
            M.MAVLINK_MSG_ID_LOG_REQUEST_END: self.logs.handle_request_end,
            M.MAVLINK_MSG_ID_LOG_ERASE: self.logs.handle_erase,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self.offboard.handle_position_target,
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self.offboard.handle_attitude_target,
            M.MAVLINK_MSG_ID_MANUAL_CONTROL: self._on_manual_control,
            M.MAVLINK_MSG_ID_PING: self._on_ping,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            # ArduPilot's stream groups (MAVProxy asks for all at 4 Hz); PX4 ignores them
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
        }

    # -- sockets ---------------------------------------------------------------------------
    @property
    def sockets(self) -> list:
        """The UDP sockets (e.g. for a runner that wants to ``select()`` on them)."""
        return self.transport.sockets

    @property
    def local_addresses(self) -> list[Address]:
        """(host, port) each output's socket is bound to."""
        return self.transport.local_addresses

    def close(self) -> None:
        self.transport.close()

    def warm_up(self) -> None:
        """Build every stream's payload once, unsent: the first build of some loads a
        compiled kernel from numba's cache (5 ms for ATTITUDE's Euler angles), which
        would otherwise stall the first telemetry tick."""
        for spec in self.streams.specs:
            spec.build(self.telemetry)
        for build in ON_REQUEST.values():
            build(self.telemetry)

    def free_running(self, on: bool) -> None:
        """The loop runs ticks back to back (free-running lockstep): telemetry fills
        datagrams across ticks (Transport.flush). Turning it off sends what is held at
        once. (The scheduler also runs the receive task less often then, as the task table
        declares: fc/tasks.py.)"""
        self._free_running = bool(on)
        self.transport.hold = bool(on)
        if not on:
            self.transport.flush_held()

    def hold_until_flush(self, on: bool) -> None:
        """A paced loop running several ticks per wake-up (fc/clock.py): telemetry of the
        ticks of one wake-up goes out together, at :meth:`flush` (the loop calls it before
        it sleeps), one datagram per destination instead of one per tick that had any.
        Replies still go at once (after what is held). Turning it off sends what is held."""
        self.transport.hold_all = self._burst = bool(on)
        if not on:
            self.transport.flush_held()

    def flush(self) -> None:
        """Send whatever telemetry is held (hold_until_flush, free_running); a paced loop
        calls it before it waits for its next wake-up, whose first tick reads the sockets
        (task_receive)."""
        self.transport.flush_held()
        self._polled = False

    def __enter__(self) -> MavlinkEndpoint:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- sending (used by the protocol modules) ------------------------------------------
    def send(self, name: str, *fields, dest: Destination | None = None) -> None:
        """Encode message ``name`` from its fields (pymavlink order); to ``dest`` or all."""
        packer = P[name]
        self.transport.send(packer.msg_id, packer.crc_extra, packer.payload(*fields), dest)

    def send_payload(self, name: str, payload: bytes, dest: Destination | None = None) -> None:
        """Send an already encoded payload of message ``name``."""
        packer = P[name]
        self.transport.send(packer.msg_id, packer.crc_extra, payload, dest)

    def statustext(self, severity: int, text: str, dest: Destination | None = None,
                   _from_fc: bool = False) -> None:
        """STATUSTEXT to every ground station; texts over 50 bytes go in chunks (id, seq)."""
        if not _from_fc:
            for fn in self.text_listeners:
                fn(int(severity), text)
        data = text.encode("ascii", "replace")
        if len(data) <= STATUSTEXT_LEN:
            self.send("STATUSTEXT", int(severity), data, 0, 0, dest=dest)
            return
        self._statustext_id = self._statustext_id % 0xFFFF + 1
        # a chunk shorter than 50 bytes (NUL-terminated) ends the text: add an empty one if
        # the text is an exact multiple of 50
        chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks[:255]):
            self.send("STATUSTEXT", int(severity), chunk, self._statustext_id, seq, dest=dest)

    def note_error(self, where: str) -> None:
        """Count (and log, rate-limited) an exception caught inside the endpoint."""
        self.stats.handler_errors += 1
        self._n_errors_logged += 1
        if self._n_errors_logged <= 10 or self._n_errors_logged % 1000 == 0:
            log.exception("MAVLink endpoint: error in %s (%d so far)", where,
                          self.stats.handler_errors)

    def min_stream_interval_us(self) -> int:
        """Fastest stream interval: one attitude tick (1/FC_ATT_RATE), at least 1 ms."""
        rate_hz = float(self.fc.params.get("FC_ATT_RATE"))
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            rate_hz = 1000.0
        return max(1000, int(round(1e6 / rate_hz)))

    def force_mission_current(self) -> None:
        """Send MISSION_CURRENT at the next telemetry task (MAVSDK waits for it)."""
        self._mission_force = True

    # -- tasks -----------------------------------------------------------------------------
    def task_receive(self) -> None:
        """Drain the sockets and handle every message (every base tick).

        At most ``RECEIVE_BUDGET_S`` of CPU per call: the budget is checked after every
        message, and the rest of a datagram that held many frames is carried over to the
        next call (a 4 kB datagram can hold 90 commands, each answered).

        In a paced wake-up of several ticks (:meth:`hold_until_flush`) the sockets are read
        at its first tick only: the ticks after it run back to back, microseconds of wall
        time apart, and what arrives meanwhile is read before the loop sleeps (the
        emulator's idle handler, :meth:`receive_waiting`) or at the next wake-up.
        Transfers in progress (mission upload, log and FTP downloads) go on every tick.

        Free-running, a run inside the quiet stretch that an idle look started
        (:meth:`receive_idle_until_us`) is a no-op, as the compiled segments' runs are:
        nothing can arrive in between that another call would read first, and no transfer
        was in progress (the look found none).
        """
        if self._free_running and self.fc.time_us < self._rx_quiet_until_us:
            return
        self._rx_quiet_until_us = 0  # a run may start a transfer: look again next time
        # (unless it found the sockets empty and nothing in progress: receive_waiting)
        if self._carry is None and self._burst:
            if self._polled:  # not the wake-up's first tick
                if self.mission.upload is not None:
                    self._mission_update()
                if self.logs.transfer is not None or self.ftp.sending:
                    self._file_update()
                return
            self._polled = True
        self.receive_waiting()

    def receive_waiting(self) -> None:
        """Read and handle what waits in the sockets now (the receive task's work; a
        paced loop's idle handler calls it when a socket becomes readable)."""
        if self._carry is None:
            if not self.transport.waiting():  # the common, idle tick
                if self.mission.upload is not None:
                    self._mission_update()
                if self.logs.transfer is not None or self.ftp.sending:
                    self._file_update()
                elif not self._burst and self.mission.upload is None:
                    # free-running: this look is the one receive_idle_until_us would make
                    # next (its quiet stretch starts now), not a second poll after it
                    self._rx_quiet_until_us = next_on_grid(int(self.fc.time_us),
                                                           FREE_RUNNING_RECEIVE_QUIET_US)
                return
        t_end = time.perf_counter() + RECEIVE_BUDGET_S  # CPU budget, not a protocol time
        try:
            if self._carry is not None:
                if not self._run_frames(self._carry, t_end):
                    return
            for data, dest in self.transport.receive(MAX_DATAGRAMS_PER_TICK):
                if not self._run_frames(self._frames(data, dest), t_end):
                    return
                if time.perf_counter() > t_end:
                    break
        except Exception:  # noqa: BLE001 - never out of the flight loop
            self._carry = None
            self.note_error("task_receive")
        finally:
            self._mission_update()
            if self.logs.transfer is not None or self.ftp.sending:
                self._file_update()

    def receive_idle_until_us(self) -> int:
        """For a free-running loop's compiled segments (fc/segment.py): the simulated time
        [µs] until which the receive task may be skipped. Now while anything waits (a
        datagram in a socket or queued, the rest of one, an upload or a file transfer in
        progress); else the next multiple of ``FREE_RUNNING_RECEIVE_QUIET_US``.
        Free-running, ticks are microseconds of wall time apart and when a datagram
        arrives is arbitrary in simulated time (fc/tasks.py), so the skip only spaces the
        socket polls out in wall time, as the task table's every-5th-tick does. In a
        paced wake-up after its first tick (:meth:`hold_until_flush`) the task reads no
        socket until the next wake-up (:meth:`task_receive`), whose first tick the loop
        runs in Python: quiet until then, without a poll."""
        now_us = int(self.fc.time_us)
        if now_us < self._rx_quiet_until_us:  # a quiet stretch set since the last run:
            return self._rx_quiet_until_us  # kept, without a poll per segment
        if self._carry is not None or self.mission.upload is not None or \
                self.logs.transfer is not None or self.ftp.sending:
            return now_us
        if self._burst and self._polled:
            return 2 ** 62
        if self.transport.waiting():
            return now_us
        self._rx_quiet_until_us = next_on_grid(now_us, FREE_RUNNING_RECEIVE_QUIET_US)
        return self._rx_quiet_until_us

    def _file_update(self) -> None:
        """The next frames of a log download or FTP burst in progress."""
        try:
            self.logs.update()
            self.ftp.update()
        except Exception:  # noqa: BLE001 - a file gone mid-transfer: never out of the loop
            self.note_error("file transfer")

    def _mission_update(self) -> None:
        try:
            self.mission.update(self.wall_clock())
        except Exception:  # noqa: BLE001
            self.note_error("mission.update")

    def _run_frames(self, frames, t_end: float) -> bool:
        """Advance a datagram's frame generator until done (True) or out of time (False:
        the generator is kept for the next call)."""
        self._carry = None
        for _ in frames:
            if time.perf_counter() > t_end:
                self._carry = frames
                return False
        return True

    def handle_datagram(self, data: bytes, dest: Destination) -> int:
        """Decode one datagram and dispatch each valid message; return how many there were.

        The receive path without sockets and without a time budget (the fuzz tests drive
        it directly). A sender becomes a known client only through a valid frame.
        """
        n = 0
        for _ in self._frames(data, dest):
            n += 1
        return n

    def _frames(self, data: bytes, dest: Destination):
        """Handle the frames of one datagram, yielding after each message dispatched."""
        stats = self.stats
        if len(data) > MAX_DATAGRAM:
            stats.rx_oversized += 1
            return
        dec = self.decoder
        bad_before = dec.bad_frames
        refused_before = dec.unsigned + dec.bad_signature + dec.replay
        n_msgs = 0
        try:
            for msg, raw in dec.split_datagram(data):
                if n_msgs == 0:
                    self.transport.confirm(dest)
                n_msgs += 1
                stats.rx_msgs += 1
                self._dispatch(msg, raw, dest)
                yield msg
        finally:
            stats.rx_bad += dec.bad_frames - bad_before
            if n_msgs == 0 and dec.bad_frames == bad_before and \
                    dec.unsigned + dec.bad_signature + dec.replay == refused_before:
                stats.rx_bad += 1  # nothing recognisable at all
            stats.rx_unknown = dec.unknown
            stats.rx_unsigned = dec.unsigned
            stats.rx_bad_signature = dec.bad_signature
            stats.rx_replay = dec.replay

    def _dispatch(self, msg, raw: bytes, dest: Destination) -> None:
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if sysid == self.sysid and compid == self.compid:
            self.stats.rx_ignored += 1  # our own frame echoed back (a forwarding GCS)
            return
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            return
        try:
            handler(msg, Source(sysid, compid, dest, raw))
        except Exception:  # noqa: BLE001 - one bad message, not the loop
            self.note_error(msg.get_type())

    def task_telemetry(self) -> None:
        """Streams due, events, parameter batches, timing report (every base tick), sent
        as one datagram per destination (Transport.begin_batch)."""
        fc = self.fc
        now_us = fc.time_us
        # most ticks have nothing to do: one comparison with the earliest simulated time at
        # which anything is due (streams, the 20 ms mission check, the timing report: the
        # wake-up set below), plus what can arrive at any time (events, parameter traffic)
        if now_us < self._wake_us and not fc.events and not self._mission_force and \
                self.params.idle:
            return
        if fc.link_blocked:  # MAVLink signal failure: nothing goes out
            return
        # one method for the task's work (a Python call costs ~0.1-0.5 µs, most of it
        # cache misses after the compiled segments ran: the calls are the cost here)
        streams, own = self.streams, self.link_streams
        transport = self.transport
        try:
            if now_us >= self._mission_check_us:  # every 20 ms: a batch only on a change
                try:
                    self._check_mission(now_us)
                except Exception:  # noqa: BLE001
                    self.note_error("mission check")
                if transport.pending:  # held across batches (free-running): out once due,
                    transport.flush()  # however rare the batches
            due_us = streams.next_due_us
            if own:
                due_us = min(due_us, min(s.next_due_us for s in own.values()))
            if own or self._mission_send or now_us >= self._timing_next_us or \
                    self._mission_force or fc.events or not self.params.idle:
                transport.begin_batch()
                try:
                    self._telemetry()
                except Exception:  # noqa: BLE001
                    self.note_error("task_telemetry")
                finally:
                    transport.flush()
            elif now_us >= due_us:  # the common batch: the shared set's streams, nothing else
                try:
                    transport.send_batch(self._stream_frames(int(now_us)))
                except Exception:  # noqa: BLE001
                    self.note_error("task_telemetry")
        finally:
            # the next wake-up: the earliest simulated time [µs] at which the task has
            # scheduled work (a stream due on the shared set or a link's own, the mission
            # check, the timing report); now (0) while a MISSION_CURRENT is still to go
            if self._mission_send:
                self._wake_us = 0
            else:
                wake = min(streams.next_due_us, self._mission_check_us, self._timing_next_us)
                for s in own.values():
                    if s.next_due_us < wake:
                        wake = s.next_due_us
                self._wake_us = wake

    def _wake(self) -> None:
        """Something changed what is due (a stream's interval, a link's own set): look
        again at the next tick."""
        self._wake_us = -1

    def telemetry_sends_at_us(self, t_us: int) -> bool:
        """Whether the telemetry task sends at simulated time ``t_us``, as things stand: a
        stream or the timing report due, an event or parameter traffic waiting (not the
        mission check, which sends only on a change). A paced loop wakes for those ticks
        (fc/clock.py ``LockstepClock.wakes_at``)."""
        due = min(self.streams.next_due_us, self._timing_next_us)
        for own in self.link_streams.values():
            if own.next_due_us < due:
                due = own.next_due_us
        return t_us >= due or bool(self.fc.events) or self._mission_force or \
            self._mission_send or not self.params.idle

    def telemetry_idle_until_us(self) -> int:
        """Simulated time [µs] before which :meth:`task_telemetry` has nothing to do, as
        things stand (a loop may skip its calls until then, or until anything calls into
        the endpoint or the flight controller: a received message, an event, a parameter
        change); the current time when something is waiting now."""
        fc = self.fc
        if fc.events or self._mission_force or not self.params.idle:
            return int(fc.time_us)
        return self._wake_us

    def _telemetry(self) -> None:
        fc = self.fc
        now_us = int(fc.time_us)
        if fc.events:
            self._drain_events()
        telemetry = self.telemetry
        if self.link_streams:
            self._streams_per_link(now_us)
        else:
            self.transport.send_all(self._stream_frames(now_us))
        if self._mission_force:
            self._check_mission(now_us)
        if self._mission_send:
            self._mission_send = False
            self.send_payload("MISSION_CURRENT", telemetry.mission_current())
        if not self.params.idle:
            self.params.update()
        if now_us >= self._timing_next_us:
            self._timing_report(now_us)

    def _stream_frames(self, now_us: int) -> list[tuple[int, int, bytes]]:
        """The shared set's streams due at ``now_us``, built (``(msg_id, crc_extra,
        payload)``, in table order) for Transport.send_all to frame in one loop."""
        telemetry = self.telemetry
        frames = []
        for spec in self.streams.due(now_us):
            try:
                frames.append((spec.msg_id, spec.crc_extra, spec.build(telemetry)))
            except Exception:  # noqa: BLE001 - e.g. a diverged state that cannot be packed
                self.note_error(spec.name)
        return frames

    def streams_for(self, dest: Destination) -> StreamScheduler:
        """The stream set ``dest`` gets, made its own (a copy of the shared one) first."""
        own = self.link_streams.get(dest)
        if own is None:
            own = self.link_streams[dest] = self.streams.copy()
            self._wake()
        return own

    def _streams_per_link(self, now_us: int) -> None:
        """Streams due on the shared set to the links without their own, then each link's
        own; a payload due on several sets is built once."""
        dests = self.transport.dests
        own = self.link_streams
        for gone in [d for d in own if dests.get(d.addr) is not d]:  # forgotten clients
            del own[gone]
        built: dict[int, bytes | None] = {}
        telemetry, send = self.telemetry, self.transport.send

        def payload(spec):
            data = built.get(spec.msg_id, b"")
            if data == b"":
                try:
                    data = spec.build(telemetry)
                except Exception:  # noqa: BLE001 - e.g. a diverged state that cannot be packed
                    self.note_error(spec.name)
                    data = None
                built[spec.msg_id] = data
            return data

        shared = [d for d in dests.values() if d not in own]
        for spec in self.streams.due(now_us):
            data = payload(spec) if shared else None
            for d in shared if data is not None else ():
                send(spec.msg_id, spec.crc_extra, data, d)
        for d, sched in own.items():
            for spec in sched.due(now_us):
                data = payload(spec)
                if data is not None:
                    send(spec.msg_id, spec.crc_extra, data, d)

    def _check_mission(self, now_us: int) -> None:
        """MISSION_CURRENT also at once on any change (MAVSDK set_current waits for it):
        looked at every MISSION_CHECK_US, or at once when the FC says it changed; sets
        ``_mission_send`` for the telemetry task."""
        self._mission_check_us = next_on_grid(now_us, MISSION_CHECK_US)
        fc = self.fc
        # what the fields are computed from (most checks: nothing changed, and the fields'
        # properties cost ~5 µs a check in flight)
        inputs = fc.mission_status_inputs()
        if inputs == self._mission_inputs and not self._mission_force:
            return
        self._mission_inputs = inputs
        # what MISSION_CURRENT reports (Telemetry.mission_current): seq, total, state, mode
        mission = fc.mission
        key = (mission.current_seq, len(mission.items), fc.mission_state,
               self.dialect.mission_mode())
        if key != self._mission_key or self._mission_force:
            if self._mission_key is not None or self._mission_force:
                self._mission_send = True
            self._mission_key = key
            self._mission_force = False

    def _drain_events(self) -> None:
        events = self.fc.events
        for _ in range(MAX_EVENTS_PER_TICK):
            if not events:
                return
            event = events.popleft()
            kind = event[0]
            if kind == "statustext":
                self.statustext(int(event[1]), str(event[2]), _from_fc=True)
            elif kind == "mission_item_reached":
                self.send("MISSION_ITEM_REACHED", int(event[1]) + self.dialect.mission_offset)
            elif kind == "mission_current":
                self._mission_force = True

    def _timing_report(self, now_us: int) -> None:
        """NAMED_VALUE_FLOAT T_* every FC_TIMING_RPT s of simulated time (0 = off; with
        the ArduCopter identity only once some telemetry was asked for)."""
        period_s = float(self.fc.params.get("FC_TIMING_RPT"))
        if not (math.isfinite(period_s) and period_s > 0):
            self._timing_next_us = now_us + 1_000_000  # off: look at the parameter again in 1 s
            self._timing_scheduled = True  # turned on later: the first report when next due
            return
        if not self._timing_scheduled:  # the first report one period after the first tick
            self._timing_scheduled = True
            self._timing_next_us = now_us + int(period_s * 1e6)
            return
        if now_us < self._timing_next_us:
            return
        self._timing_next_us = now_us + int(period_s * 1e6)
        if not (self.dialect.streams_at_boot or any(self.streams.interval_us)):
            return  # ArduPilot: nothing but HEARTBEAT until the ground asks for telemetry
        for payload in self.telemetry.timing():
            self.send_payload("NAMED_VALUE_FLOAT", payload)

    def task_heartbeat(self) -> None:
        """HEARTBEAT to every destination (1 Hz); forget clients gone silent."""
        if self.fc.link_blocked:
            return
        # a batch of its own: with holding on (free-running, or a paced wake-up of several
        # ticks) it joins the telemetry's datagram instead of a send of its own
        self.transport.begin_batch()
        try:
            self.send_payload("HEARTBEAT", self.telemetry.heartbeat())
            self.transport.forget_silent()
        except Exception:  # noqa: BLE001
            self.note_error("task_heartbeat")
        finally:
            self.transport.flush()

    # -- small messages --------------------------------------------------------------------
    def _on_heartbeat(self, msg, src: Source) -> None:
        # a ground station or other non-autopilot keeps the link-loss failsafe quiet
        if self.fc.link_blocked:  # as if it never arrived (failure injected)
            return
        if msg.autopilot == M.MAV_AUTOPILOT_INVALID or msg.type == M.MAV_TYPE_GCS:
            self.fc.on_gcs_heartbeat(src.sysid, src.compid)

    def _on_manual_control(self, msg, src: Source) -> None:
        # PX4 mavlink_receiver: a MANUAL_CONTROL for another system is ignored
        if msg.target not in (0, self.sysid):
            return
        self.fc.set_manual_control(Sticks.from_mavlink(msg.x, msg.y, msg.z, msg.r, msg.buttons))

    def _on_ping(self, msg, src: Source) -> None:
        # a request has target 0/0; a ping addressed to us would be an answer to ours
        if msg.target_system == 0 and msg.target_component == 0:
            self.send("PING", msg.time_usec, msg.seq, src.sysid, src.compid, dest=src.dest)

    def _on_request_data_stream(self, msg, src: Source) -> None:
        if msg.target_system in (0, self.sysid) and msg.target_component in (0, self.compid):
            self.dialect.request_data_stream(self, int(msg.req_stream_id),
                                             int(msg.req_message_rate), int(msg.start_stop))

    def _on_setup_signing(self, msg, src: Source) -> None:
        """SETUP_SIGNING over the link is refused, signed or not: the key is the vehicle's
        start-up configuration (``python -m fc --signing-key-file``). Installing a key
        sent in clear over the link would let anyone who can reach the link lock out its
        owner (docs/SECURITY.md)."""
        now = self.wall_clock()
        if now - self._setup_signing_text_s >= 1.0:  # MAVProxy may repeat it
            self._setup_signing_text_s = now
            self.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: the key is set "
                            "at start (--signing-key-file)")

    def _on_timesync(self, msg, src: Source) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock [ns of vehicle time]
            self.send("TIMESYNC", int(self.fc.time_us) * 1000, msg.ts1, dest=src.dest)
