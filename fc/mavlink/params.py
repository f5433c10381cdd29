"""The parameter protocol.

* PARAM_REQUEST_LIST -> every parameter as PARAM_VALUE (0-based ``param_index``,
  ``param_count``), streamed ``LIST_BATCH`` per tick to the requester (8 per 1 ms tick =
  8000 params/s; a list request during a list restarts it, QGC does that on reconnect).
* PARAM_REQUEST_READ by name (``param_index`` -1) or by index -> PARAM_VALUE to the
  requester.
* PARAM_SET -> ``fc.params.set``; the value in force is echoed as PARAM_VALUE to every
  ground station (a refused set echoes the old value, which tells MAVSDK/MAVProxy/QGC the
  set failed, plus a STATUSTEXT with the reason and a PARAM_ERROR).
* Unknown name (read or set): STATUSTEXT + PARAM_ERROR(DOES_NOT_EXIST), no PARAM_VALUE —
  PX4's behaviour (it logs "unknown param" and stays silent); the clients then time out on
  their side, which is what they do with PX4.
* Encoding: REAL32 as the float; integers **bytewise** for PX4 (the int32's bytes in the
  float field, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``), which MAVSDK, MAVProxy
  and QGC expect from a PX4 autopilot, and **cast to float** for ArduPilot
  (``..._C_CAST``: AP_Param sends ``(float)value``). PARAM_SET is decoded by the type the
  client declares, from the raw payload bytes (no float round trip that could alter an
  integer's bit pattern).
* Names, units and list: the identity's (fc/mavlink/dialect.py ``params``): PX4 shows the
  table as it is; ArduCopter shows ArduPilot's names in ArduPilot's units for the same
  table entries (fc/params.py ``ARDUPILOT_NAMES``: RTL_ALT in cm is RTL_RETURN_ALT in m)
  and its own SR0_* stream rates.
* A change made by anyone else (the flight controller itself, a file load) is broadcast
  as PARAM_VALUE too, so every ground station's copy stays true.

MAVProxy first tries to download ``@PARAM/param.pck`` over MAVLink FTP: the FTP server
(fc/mavlink/ftp.py) answers NAK FileNotFound, which makes MAVProxy fall back to
PARAM_REQUEST_LIST at once (12 s later if ignored).
"""

from __future__ import annotations

import math
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.dialect import INT_TYPES
from fc.mavlink.streams import P_PARAM_VALUE_INT32, P
from fc.mavlink.transport import Destination, Source
from fc.params import ParamError

M = mavlink
INT32 = M.MAV_PARAM_TYPE_INT32
REAL32 = M.MAV_PARAM_TYPE_REAL32

#: PARAM_VALUEs per tick while streaming a list
LIST_BATCH = 8

# MAV_PARAM_ERROR (pymavlink 2.4.50 has the message but not the enum)
PARAM_ERROR_DOES_NOT_EXIST = 1
PARAM_ERROR_VALUE_OUT_OF_RANGE = 2
PARAM_ERROR_TYPE_UNSUPPORTED = 6



def _name_bytes(name: str) -> bytes:
    return name.encode("ascii", "replace")[:16]


class ParamProtocol:
    """Parameter protocol over ``fc.params`` (a :class:`fc.params.ParamStore`).

    Parameters
    ----------
    ep : MavlinkEndpoint
        For ``fc``, ``send``, ``statustext``, ``sysid``, ``compid``.
    """

    def __init__(self, ep):
        self.ep = ep
        self.store = ep.fc.params
        self.dialect = ep.dialect
        self.wire = ep.dialect.params  # the list as the ground sees it (names, types)
        self._wire_index = {w.name: i for i, w in enumerate(self.wire)}
        self._table_index = {w.table: i for i, w in enumerate(self.wire) if w.table}
        #: where parameter changes are written (``fc.storage.Storage``: ``queued`` and
        #: ``saved`` tickets), or None (no persistence: echoes go out at once)
        self.persistence = None
        #: PARAM_SET echoes waiting for their value to be on disk: (ticket, index, value)
        self._held: deque[tuple[int, int, float]] = deque()
        self._lists: dict[Destination, int] = {}  # requester -> next index to send
        self._changed: dict[int, None] = {}  # indices changed by others, to broadcast
        self._setting: str | None = None  # the table name our own PARAM_SET is changing
        self.store.subscribe(None, self._on_change)

    # -- helpers -------------------------------------------------------------------------
    def _on_change(self, name: str, _value) -> None:
        if name != self._setting and name in self._table_index:
            # sent from task_telemetry, not from inside set()
            self._changed[self._table_index[name]] = None


    def _for_us(self, msg) -> bool:
        ok = msg.target_system in (0, self.ep.sysid) and \
            msg.target_component in (0, self.ep.compid)
        if not ok:
            self.ep.stats.rx_ignored += 1
        return ok

    def _value(self, index: int, table_value=None) -> float | int:
        """Parameter ``index`` in the ground's units (of ``table_value``, else the current)."""
        w = self.wire[index]
        if w.table is None:
            return self.dialect.own_param(w.name)
        return w.to_wire(self.store.get(w.table) if table_value is None else table_value)

    def _send_value(self, index: int, dest: Destination | None, value=None) -> None:
        """PARAM_VALUE of ``index``: its current value, or ``value`` (table units)."""
        w = self.wire[index]
        value = self._value(index, value)
        n = len(self.wire)
        if w.type in INT_TYPES and not self.dialect.c_cast_params:
            payload = P_PARAM_VALUE_INT32.payload(_name_bytes(w.name), int(value), w.type, n,
                                                  index)
        else:  # REAL32, or an integer cast to float (ArduPilot)
            payload = P["PARAM_VALUE"].payload(_name_bytes(w.name), float(value), w.type, n,
                                               index)
        self.ep.send_payload("PARAM_VALUE", payload, dest=dest)

    def _error(self, src: Source, name: str, index: int, error: int) -> None:
        self.ep.send("PARAM_ERROR", src.sysid, src.compid, _name_bytes(name), index, error,
                     dest=src.dest)

    @staticmethod
    def _decode_name(raw_id: bytes | str) -> str:
        if isinstance(raw_id, bytes):
            raw_id = raw_id.decode("ascii", "replace")
        return raw_id.split("\x00", 1)[0]

    def _index_of(self, name: str) -> int | None:
        return self._wire_index.get(name)

    # -- messages ------------------------------------------------------------------------
    def handle_request_list(self, msg, src: Source) -> None:
        if self._for_us(msg):
            self._lists[src.dest] = 0

    def handle_request_read(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        index = int(msg.param_index)
        if index >= 0:
            if index >= len(self.wire):
                self._error(src, "", index, PARAM_ERROR_DOES_NOT_EXIST)
                return
        else:
            name = self._decode_name(msg.param_id)
            found = self._index_of(name)
            if found is None:
                self._error(src, name, -1, PARAM_ERROR_DOES_NOT_EXIST)
                self.ep.statustext(M.MAV_SEVERITY_WARNING, f"Unknown parameter {name}")
                return
            index = found
        self._send_value(index, src.dest)

    def handle_set(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        name = self._decode_name(msg.param_id)
        index = self._index_of(name)
        if index is None:
            self._error(src, name, -1, PARAM_ERROR_DOES_NOT_EXIST)
            self.ep.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {name}")
            return
        # PARAM_SET wire layout: param_value float at offset 0 (exact bytes from the raw
        # payload), then target_system, target_component, param_id[16], param_type
        value = self.dialect.decode_param(src.raw[0:4], int(msg.param_type))
        refusal: tuple[int, str] | None = None
        w = self.wire[index]
        if value is None:
            refusal = (PARAM_ERROR_TYPE_UNSUPPORTED,
                       f"PARAM_SET {name}: parameter type {msg.param_type} unsupported")
        else:
            self._setting = w.table
            try:
                if not math.isfinite(value):
                    raise ParamError(f"{name}: value {value} is not finite")
                if w.type in INT_TYPES and value != int(value):
                    raise ParamError(f"{name}: integer parameter, got {value}")
                if w.table is None:
                    self.dialect.set_own_param(w.name, value)
                else:
                    self.store.set(w.table, w.from_wire(value))
            except ValueError as exc:  # fc.params.ParamError: refused, old value in force
                refusal = (PARAM_ERROR_VALUE_OUT_OF_RANGE, f"PARAM_SET refused: {exc}")
            finally:
                self._setting = None
        self._changed.pop(index, None)
        # first the value in force, to every ground station (the answer clients wait for),
        # then why it is not the requested one. An accepted value is echoed once the write
        # holding it is on disk (a client may stop the vehicle as soon as it has the echo)
        persist = self.persistence
        if refusal is None and persist is not None and persist.saved < persist.queued and \
                w.table is not None:
            self._held.append((persist.queued, index, self.store.get(w.table)))
        else:
            self._send_value(index, None)
        if refusal is not None:
            self._error(src, name, index, refusal[0])
            self.ep.statustext(M.MAV_SEVERITY_WARNING, refusal[1])

    @property
    def idle(self) -> bool:
        """Nothing to send: no list download running, no change to broadcast, no echo
        waiting for the disk."""
        return not self._changed and not self._lists and not self._held

    def update(self) -> None:
        """Stream list batches, echo sets now on disk and broadcast changes made by others
        (every tick)."""
        held = self._held
        if held:
            saved = self.persistence.saved
            while held and held[0][0] <= saved:
                _, index, value = held.popleft()
                self._send_value(index, None, value)
        if self._changed:
            for index in list(self._changed)[:LIST_BATCH]:
                del self._changed[index]
                self._send_value(index, None)
        if not self._lists:
            return
        n = len(self.wire)
        for dest in list(self._lists):
            start = self._lists[dest]
            stop = min(start + LIST_BATCH, n)
            for index in range(start, stop):
                self._send_value(index, dest)
            if stop >= n:
                del self._lists[dest]
            else:
                self._lists[dest] = stop

    # -- FTP -------------------------------------------------------------------------------
