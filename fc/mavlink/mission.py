"""The mission protocol: upload, download, clear, set current; missions, fence and rally.

Upload (GCS -> vehicle), as PX4's mavlink_mission.cpp with what the clients need
(docs/MAVLINK.md section 5)::

    GCS  MISSION_COUNT(n)          vehicle  MISSION_REQUEST_INT(0)   to the sender's ids
    GCS  MISSION_ITEM_INT(0)       vehicle  MISSION_REQUEST_INT(1)   at once (pipelined)
    ...
    GCS  MISSION_ITEM_INT(n-1)     vehicle  MISSION_ACK(ACCEPTED)    fc.mission.replace()

* Items are validated as they arrive (frame, command, finite coordinates in range, the
  parameters the command needs); the first bad one ends the upload with the matching
  MAV_MISSION_RESULT (e.g. INVALID_PARAM5_X for a latitude out of range).
* Nothing is stored until the last item arrived: ``fc.mission.replace(items)`` is called
  once, so a failed, cancelled or abandoned upload leaves the old mission in force.
* Lost messages: when the requested item has not arrived after a retransmission timeout
  (wall time: the client's speed, not the simulation's), the same request is sent again.
  The timeout adapts to the client as TCP's does (RFC 6298: smoothed round trip + 4 x its
  variation, measured on first requests only, doubled per retry of one item), between
  ``MIN_RETRY_S`` and ``REQUEST_RETRY_S``: a client on the same machine is re-asked after
  50 ms, one behind a slow radio after up to 0.5 s, so a lossy link costs little time.
  The upload is abandoned (STATUSTEXT + MISSION_ACK ERROR) when ``MAX_RETRIES`` requests
  of one item went unanswered *and* no new item came for ``UPLOAD_STALL_S``. The items of
  an abandoned or refused upload that still arrive get its MISSION_ACK again (the client
  missed it).
* Duplicates of items already stored are ignored (re-requesting on each duplicate
  amplifies into a storm); an item ahead of the expected one is answered by re-requesting
  the expected one. A new MISSION_COUNT from the same client restarts the upload; one
  from another client while an upload runs is refused (MISSION_ERROR), as PX4.
* The legacy MISSION_ITEM (float lat/lon) is accepted and converted; a client that sends
  it (or NACKs our REQUEST_INT with MAV_MISSION_UNSUPPORTED) is then asked with
  MISSION_REQUEST, as PX4.

Download is stateless: MISSION_REQUEST_LIST -> MISSION_COUNT, and any MISSION_REQUEST_INT /
MISSION_REQUEST for any seq, in any order, any number of times, is answered with that item
verbatim (MAVProxy pipelines requests and never sends the final ACK). ``current`` is 1 on
the item ``fc.mission.current_seq``.

Fence and rally (mission_type 1, 2; MAV_PROTOCOL_CAPABILITY_MISSION_FENCE / _RALLY in
AUTOPILOT_VERSION) go through the same machinery into their own stores (``fc.fence``,
``fc.rally``), items validated by fc/mavlink/fence.py; one transfer at a time, of any type.
Another mission type gets MISSION_ACK UNSUPPORTED on upload and COUNT 0 on download.
MISSION_CLEAR_ALL clears its type's store (MAV_MISSION_TYPE_ALL: all three).

ArduCopter identity (fc/mavlink/dialect.py ``mission_offset`` 1): item 0 of a mission
(type 0 only) is home, as in ArduPilot's AP_Mission. An upload's item 0 is taken and
dropped (ArduPilot overwrites it with home), a download's item 0 is the current home, and
every other sequence number, MISSION_CURRENT, MISSION_ITEM_REACHED and DO_JUMP target is the
stored item's + 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

import fc.mission as fc_mission
from fc.mavlink.fence import validate_fence_item, validate_rally_item
from fc.mavlink.transport import Destination, Source
from fc.mission import MissionItem

M = mavlink
TYPE_MISSION = M.MAV_MISSION_TYPE_MISSION
TYPE_FENCE = M.MAV_MISSION_TYPE_FENCE
TYPE_RALLY = M.MAV_MISSION_TYPE_RALLY
#: the FlightController attribute holding each mission type's store
STORES = {TYPE_MISSION: "mission", TYPE_FENCE: "fence", TYPE_RALLY: "rally"}
#: how STATUSTEXT names each type
TYPE_NAMES = {TYPE_MISSION: "Mission", TYPE_FENCE: "Geofence", TYPE_RALLY: "Rally points"}

#: re-request an item after this long without it at most [s wall] (and before the first
#: round trip was measured); PX4 250 ms, MAVSDK waits 0.5 s
REQUEST_RETRY_S = 0.5
#: the shortest retransmission timeout [s wall]
MIN_RETRY_S = 0.05
#: give up after this many re-requests of one item, once no item came for UPLOAD_STALL_S
MAX_RETRIES = 5
UPLOAD_STALL_S = 3.0

# frames (MAV_FRAME) -> kind of x/y
_GLOBAL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_LOCAL = {M.MAV_FRAME_LOCAL_NED}
SUPPORTED_FRAMES = _GLOBAL | _LOCAL | {M.MAV_FRAME_MISSION}

#: navigation commands the navigator flies; those with a position need a global/local frame
NAV_COMMANDS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
                M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF}
POSITION_COMMANDS = NAV_COMMANDS - {M.MAV_CMD_NAV_RETURN_TO_LAUNCH}
#: DO commands the navigator executes
DO_COMMANDS = {M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED}
#: stored verbatim and skipped by execution (camera, gimbal, ROI, markers, servos, relays:
#: QGC and Mission Planner plans often carry them; the emulator has none of that hardware)
IGNORED_COMMANDS = {
    M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI_NONE,
    M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONTROL,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_SET_RELAY,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_SET_CAMERA_MODE, M.MAV_CMD_SET_CAMERA_ZOOM, M.MAV_CMD_SET_CAMERA_FOCUS}
SUPPORTED_COMMANDS = NAV_COMMANDS | DO_COMMANDS | IGNORED_COMMANDS


def validate_item(item: MissionItem, count: int) -> int:
    """MAV_MISSION_RESULT for one item of an upload of ``count`` items (0 = accepted).

    NaN is allowed in param1..4 where the command has a default for it (MAVSDK sends yaw
    NaN, QGC hold time 0 ...); infinities never are.
    """
    if item.frame not in SUPPORTED_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command not in SUPPORTED_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED
    params = (item.param1, item.param2, item.param3, item.param4)
    for i, p in enumerate(params):
        if math.isinf(p):
            return M.MAV_MISSION_INVALID_PARAM1 + i
    if item.command in POSITION_COMMANDS:
        if item.frame == M.MAV_FRAME_MISSION:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if item.frame in _GLOBAL:
            if not -900_000_000 <= item.x <= 900_000_000:
                return M.MAV_MISSION_INVALID_PARAM5_X
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                return M.MAV_MISSION_INVALID_PARAM6_Y
        # altitude: needed except for a landing (lands where it is)
        if math.isinf(item.z) or (math.isnan(item.z) and item.command != M.MAV_CMD_NAV_LAND) \
                or (math.isfinite(item.z) and abs(item.z) > 100_000.0):
            return M.MAV_MISSION_INVALID_PARAM7
    p1, p2 = item.param1, item.param2
    if item.command == M.MAV_CMD_NAV_WAYPOINT:
        if p1 < 0:  # hold time [s] (NaN: none)
            return M.MAV_MISSION_INVALID_PARAM1
        if p2 < 0:  # acceptance radius [m] (NaN/0: NAV_ACC_RAD)
            return M.MAV_MISSION_INVALID_PARAM2
    elif item.command == M.MAV_CMD_NAV_LOITER_TIME:
        if not (math.isfinite(p1) and p1 >= 0):  # loiter time [s]
            return M.MAV_MISSION_INVALID_PARAM1
    elif item.command == M.MAV_CMD_DO_JUMP:
        if not (math.isfinite(p1) and p1 == int(p1) and 0 <= p1 < count):  # target item
            return M.MAV_MISSION_INVALID_PARAM1
        if not (math.isfinite(p2) and p2 == int(p2) and p2 >= -1):  # repeats (-1 forever)
            return M.MAV_MISSION_INVALID_PARAM2
    elif item.command == M.MAV_CMD_DO_CHANGE_SPEED:
        if not (math.isfinite(p2) and p2 >= -2):  # speed [m/s] (-1 no change, -2 default)
            return M.MAV_MISSION_INVALID_PARAM2
    return M.MAV_MISSION_ACCEPTED


def _to_int_coord(v: float, frame: int) -> int | None:
    """Legacy MISSION_ITEM x/y (float) -> MISSION_ITEM_INT x/y; None if not finite."""
    if not math.isfinite(v):
        return None
    scale = 1e7 if frame in _GLOBAL else 1e4 if frame in _LOCAL else 1.0
    return max(-(2**31), min(2**31 - 1, int(round(v * scale))))


def _to_float_coord(v: int, frame: int) -> float:
    scale = 1e-7 if frame in _GLOBAL else 1e-4 if frame in _LOCAL else 1.0
    return v * scale


@dataclass
class _Upload:
    """An upload in progress."""

    sysid: int
    compid: int
    dest: Destination
    count: int
    items: list[MissionItem]
    int_mode: bool  # ask with MISSION_REQUEST_INT (else legacy MISSION_REQUEST)
    last_request_s: float
    mission_type: int = TYPE_MISSION
    retries: int = 0
    first_request_s: float = 0.0  # when next_seq was first asked for (round-trip sample)
    progress_s: float = 0.0  # when the last new item (or the start) was
    srtt_s: float | None = None  # smoothed round trip and its variation (RFC 6298)
    rttvar_s: float = 0.0
    rto_s: float = REQUEST_RETRY_S

    def sample_rtt(self, rtt_s: float) -> None:
        rtt_s = max(0.0, rtt_s)
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s
        self.rto_s = min(REQUEST_RETRY_S, max(MIN_RETRY_S, self.srtt_s + 4 * self.rttvar_s))

    def retry_interval_s(self) -> float:
        return min(REQUEST_RETRY_S, self.rto_s * (1 << min(self.retries, 8)))

    @property
    def next_seq(self) -> int:
        return len(self.items)


class MissionProtocol:
    """Mission protocol state machine (upload) and stateless download.

    Parameters
    ----------
    ep : MavlinkEndpoint
        For ``fc``, ``send``, ``statustext``, ``wall_clock``, ``sysid``, ``compid``.
    """

    def __init__(self, ep):
        self.ep = ep
        self.fc = ep.fc
        self.upload: _Upload | None = None
        # (sysid, compid, count) of the last completed upload: its last item arriving again
        # means the client missed our ACK, which is sent again
        self._completed: tuple[int, int, int] | None = None
        # (sysid, compid, MAV_MISSION_RESULT) of the last upload that failed: its items
        # arriving later mean the client missed our error ACK, which is sent again
        self._failed: tuple[int, int, int] | None = None

    @property
    def capacity(self) -> int:
        return fc_mission.MAX_ITEMS

    def _store(self, mission_type: int):
        """The FC's store for ``mission_type`` (None: a type no vehicle has)."""
        name = STORES.get(mission_type)
        return getattr(self.fc, name) if name else None

    def _validate(self, up: _Upload, item: MissionItem) -> int:
        if up.mission_type == TYPE_FENCE:
            return validate_fence_item(item, up.items, up.count)
        if up.mission_type == TYPE_RALLY:
            return validate_rally_item(item)
        return validate_item(item, up.count)

    def _for_us(self, msg) -> bool:
        # PX4 also accepts MAV_COMP_ID_MISSIONPLANNER (190) as the target component
        ok = msg.target_system in (0, self.ep.sysid) and \
            msg.target_component in (0, self.ep.compid, M.MAV_COMP_ID_MISSIONPLANNER)
        if not ok:
            self.ep.stats.rx_ignored += 1
        return ok

    def _ack(self, src_ids: tuple[int, int], dest: Destination, result: int,
             mission_type: int = TYPE_MISSION) -> None:
        self.ep.send("MISSION_ACK", src_ids[0], src_ids[1], result, mission_type, dest=dest)

    def _request(self, up: _Upload, now_s: float | None = None, retry: bool = False) -> None:
        # the time is taken before sending: a reply may be handled before this returns
        up.last_request_s = self.ep.wall_clock() if now_s is None else now_s
        if not retry:
            up.first_request_s = up.last_request_s
        name = "MISSION_REQUEST_INT" if up.int_mode else "MISSION_REQUEST"
        self.ep.send(name, up.sysid, up.compid, up.next_seq, up.mission_type, dest=up.dest)

    def _abort(self, result: int, text: str | None = None) -> None:
        up = self.upload
        self.upload = None
        if up is not None:
            self._failed = (up.sysid, up.compid, result, up.mission_type)
            self._ack((up.sysid, up.compid), up.dest, result, up.mission_type)
        if text:
            self.ep.statustext(M.MAV_SEVERITY_WARNING, text)

    # -- upload ------------------------------------------------------------------------
    def handle_count(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        ids = (src.sysid, src.compid)
        mission_type = int(msg.mission_type)
        store = self._store(mission_type)
        if store is None:
            self._ack(ids, src.dest, M.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        up = self.upload
        if up is not None and (up.sysid, up.compid) != ids:
            # another client is uploading: refuse the newcomer, do not disturb the transfer
            self._ack(ids, src.dest, M.MAV_MISSION_ERROR, mission_type)
            self.ep.statustext(M.MAV_SEVERITY_WARNING, "Mission upload refused: another "
                               "upload in progress")
            return
        count = int(msg.count)
        self.upload = None  # a new COUNT from the same client restarts
        self._completed = None
        self._failed = None
        offset = self.ep.dialect.mission_offset if mission_type == TYPE_MISSION else 0
        if count - offset > self.capacity:
            self._ack(ids, src.dest, M.MAV_MISSION_NO_SPACE, mission_type)
            self.ep.statustext(M.MAV_SEVERITY_WARNING, f"{TYPE_NAMES[mission_type]} refused: "
                               f"{count} items, at most {self.capacity} fit")
            return
        if count == 0:  # PX4: an empty upload clears the mission
            store.clear()
            self._ack(ids, src.dest, M.MAV_MISSION_ACCEPTED, mission_type)
            return
        now = self.ep.wall_clock()
        self.upload = _Upload(src.sysid, src.compid, src.dest, count, [], True, now,
                              mission_type=mission_type, progress_s=now)
        self._request(self.upload, now)

    def handle_item_int(self, msg, src: Source) -> None:
        self._handle_item(msg, src, int(msg.x), int(msg.y), legacy=False)

    def handle_item(self, msg, src: Source) -> None:
        """Legacy MISSION_ITEM: x/y float (deg, or m in a local frame), converted."""
        frame = int(msg.frame)
        x = _to_int_coord(msg.x, frame)
        y = _to_int_coord(msg.y, frame)
        if frame == M.MAV_FRAME_MISSION or int(msg.command) == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            x = 0 if x is None else x  # x/y unused: NaN allowed
            y = 0 if y is None else y
        self._handle_item(msg, src, x, y, legacy=True)

    def _handle_item(self, msg, src: Source, x: int | None, y: int | None,
                     legacy: bool) -> None:
        if not self._for_us(msg):
            return
        up = self.upload
        seq = int(msg.seq)
        ids = (src.sysid, src.compid)
        if up is None or (up.sysid, up.compid) != ids:
            if up is None and self._completed == ids + (seq + 1, int(msg.mission_type)):
                self._ack(ids, src.dest, M.MAV_MISSION_ACCEPTED,
                          int(msg.mission_type))  # our ACK was lost
            elif up is None and self._failed is not None and self._failed[:2] == ids:
                self._ack(ids, src.dest, self._failed[2],
                          self._failed[3])  # our error ACK was lost
            else:
                self.ep.stats.rx_ignored += 1
            return
        if int(msg.mission_type) != up.mission_type:
            self._abort(M.MAV_MISSION_ERROR, "Mission upload: item of another mission type")
            return
        if legacy and up.int_mode:
            up.int_mode = False  # answer in the client's dialect from now on (PX4)
        if seq < up.next_seq:
            return  # duplicate of an item we have: ignore (no re-request storm)
        if seq > up.next_seq:
            self._request(up)  # out of sequence: ask again for the one we need
            return
        if x is None or y is None:
            code = M.MAV_MISSION_INVALID_PARAM5_X if x is None else M.MAV_MISSION_INVALID_PARAM6_Y
            self._abort(code, f"Mission item {seq}: latitude/longitude not finite")
            return
        item = MissionItem(seq=seq, frame=int(msg.frame), command=int(msg.command),
                           current=int(msg.current), autocontinue=int(msg.autocontinue),
                           param1=float(msg.param1), param2=float(msg.param2),
                           param3=float(msg.param3), param4=float(msg.param4),
                           x=x, y=y, z=float(msg.z), mission_type=up.mission_type)
        # ArduPilot's item 0 (home) is replaced by home whatever it holds
        result = self._validate(up, item) if up.mission_type != TYPE_MISSION or \
            seq >= self.ep.dialect.mission_offset else M.MAV_MISSION_ACCEPTED
        if result != M.MAV_MISSION_ACCEPTED:
            name = M.enums["MAV_MISSION_RESULT"][result].name.replace("MAV_MISSION_", "")
            self._abort(result, f"{TYPE_NAMES[up.mission_type]} item {seq} (command "
                                f"{item.command}, frame {item.frame}) refused: {name}")
            return
        now = self.ep.wall_clock()
        if up.retries == 0:  # Karn: only an unambiguous answer is a round-trip sample
            up.sample_rtt(now - up.first_request_s)
        up.items.append(item)
        up.retries = 0
        up.progress_s = now
        if up.next_seq < up.count:
            self._request(up, now)
            return
        self.upload = None
        name = TYPE_NAMES[up.mission_type]
        try:
            items = up.items if up.mission_type != TYPE_MISSION else \
                self.ep.dialect.items_from_ground(up.items)
            self._store(up.mission_type).replace(items)
        except ValueError as exc:
            self._ack(ids, up.dest, M.MAV_MISSION_NO_SPACE, up.mission_type)
            self.ep.statustext(M.MAV_SEVERITY_WARNING, f"{name} refused: {exc}")
            return
        self._completed = ids + (up.count, up.mission_type)
        self._ack(ids, up.dest, M.MAV_MISSION_ACCEPTED, up.mission_type)
        self.ep.statustext(M.MAV_SEVERITY_INFO, f"{name} uploaded: {up.count} items")

    def handle_ack(self, msg, src: Source) -> None:
        """A client's MISSION_ACK: the end of its download (nothing to do), or it cancels
        or NACKs our upload request."""
        up = self.upload
        if up is None or (up.sysid, up.compid) != (src.sysid, src.compid):
            return
        if not self._for_us(msg):
            return
        if int(msg.type) == M.MAV_MISSION_UNSUPPORTED and up.int_mode:
            up.int_mode = False  # the client cannot do REQUEST_INT: ask the legacy way
            self._request(up)
            return
        if int(msg.type) != M.MAV_MISSION_ACCEPTED:
            # cancelled (or failed) on the client's side; the old mission stays
            self.upload = None
            self.ep.statustext(M.MAV_SEVERITY_INFO, f"Mission upload cancelled at item "
                               f"{up.next_seq}/{up.count}: the mission in force is kept")

    def update(self, now_s: float) -> None:
        """Re-request or abandon a stalled upload (called every tick; cheap when idle)."""
        up = self.upload
        if up is None or now_s - up.last_request_s < up.retry_interval_s():
            return
        if up.retries >= MAX_RETRIES and now_s - up.progress_s >= UPLOAD_STALL_S:
            self._abort(M.MAV_MISSION_ERROR,
                        f"Mission upload abandoned at item {up.next_seq}/{up.count}: no answer")
            return
        up.retries += 1
        self._request(up, now_s, retry=True)

    # -- download ----------------------------------------------------------------------
    def handle_request_list(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        mission_type = int(msg.mission_type)
        store = self._store(mission_type)
        count = len(store.items) if store is not None else 0
        if mission_type == TYPE_MISSION:
            count += self.ep.dialect.mission_offset
        self.ep.send("MISSION_COUNT", src.sysid, src.compid, count, mission_type, dest=src.dest)

    def handle_request_int(self, msg, src: Source) -> None:
        self._send_item(msg, src, legacy=False)

    def handle_request(self, msg, src: Source) -> None:
        self._send_item(msg, src, legacy=True)

    def _send_item(self, msg, src: Source, legacy: bool) -> None:
        if not self._for_us(msg):
            return
        mission_type = int(msg.mission_type)
        store = self._store(mission_type)
        items = store.items if store is not None else ()
        offset = self.ep.dialect.mission_offset if mission_type == TYPE_MISSION else 0
        seq = int(msg.seq)
        if not 0 <= seq < len(items) + offset:
            self._ack((src.sysid, src.compid), src.dest, M.MAV_MISSION_INVALID_SEQUENCE,
                      mission_type)
            return
        if mission_type == TYPE_MISSION:
            it = self.ep.dialect.item_to_ground(seq)
            current = 1 if seq == store.current_seq + offset else 0
        else:
            it, current = items[seq], 0
        if legacy:
            self.ep.send("MISSION_ITEM", src.sysid, src.compid, seq, it.frame, it.command,
                         current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                         _to_float_coord(it.x, it.frame), _to_float_coord(it.y, it.frame),
                         it.z, mission_type, dest=src.dest)
        else:
            self.ep.send("MISSION_ITEM_INT", src.sysid, src.compid, seq, it.frame, it.command,
                         current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                         it.x, it.y, it.z, mission_type, dest=src.dest)

    # -- clear, set current --------------------------------------------------------------
    def handle_clear_all(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        mission_type = int(msg.mission_type)
        types = tuple(STORES) if mission_type == M.MAV_MISSION_TYPE_ALL else (mission_type,)
        for t in types:
            store = self._store(t)
            if store is None:
                continue
            if self.upload is not None and self.upload.mission_type == t:
                self._abort(M.MAV_MISSION_OPERATION_CANCELLED)
            store.clear()
            self._completed = None
        self._ack((src.sysid, src.compid), src.dest, M.MAV_MISSION_ACCEPTED, mission_type)

    def handle_set_current(self, msg, src: Source) -> None:
        """MISSION_SET_CURRENT (deprecated message; MAVSDK uses it): the endpoint's
        MISSION_CURRENT change detection reports the new item at once."""
        if not self._for_us(msg):
            return
        seq = max(0, int(msg.seq) - self.ep.dialect.mission_offset)
        result, reason = self.fc.cmd_set_mission_current(seq)
        if int(result) != M.MAV_RESULT_ACCEPTED:
            self.ep.statustext(M.MAV_SEVERITY_WARNING, reason or f"no mission item {msg.seq}")
            self.ep.force_mission_current()  # MAVSDK waits for MISSION_CURRENT either way
