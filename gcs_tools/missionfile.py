"""Mission files: QGC WPL 110, QGroundControl ``.plan`` JSON, and local waypoints (YAML, CSV).

Everything becomes a list of :class:`MissionItem`, the fields of MAVLink's MISSION_ITEM_INT
(``x``/``y`` integers: degrees * 1e7 in global frames, metres * 1e4 in local frames), which
is what :mod:`gcs_tools.link` uploads. A malformed file raises
:class:`~gcs_tools.errors.FileFormatError` carrying the line number; nothing is uploaded.

Formats
-------
QGC WPL 110 (``.waypoints``, ``.txt``; MAVProxy, Mission Planner, QGC)::

    QGC WPL 110
    0  1  0  16  0  0  0  0  47.3977420  8.5455940  488.0  1      <- home (see below)
    1  0  3  22  0  0  0  0  0           0          5.0    1
    seq current frame command p1 p2 p3 p4 x(lat/north) y(lon/east) z autocontinue

    Fields are separated by tabs or spaces. Line 0 is the planned home in QGC's convention;
    with ``home_item="auto"`` (default) a first item in frame 0 (GLOBAL, AMSL) with command
    16 is taken as home and not uploaded (QGC does the same for PX4), ``"keep"`` uploads it
    as a waypoint (MAVProxy's behaviour), ``"skip"`` always drops line 0. A DO_JUMP's
    param1 is a line's seq (MAVProxy and Mission Planner write ArduPilot's item 0, home, as
    line 0), so it is one less once the home line is dropped, and one more when written.

QGroundControl ``.plan`` (JSON, ``fileType: Plan``): ``mission.items`` of type
``SimpleItem`` (``command``, ``frame``, ``params`` [7, null = NaN], ``autoContinue``,
``doJumpId``); DO_JUMP targets are doJumpIds, mapped to item indices. ``ComplexItem``
(survey, corridor scan, structure scan) is refused: QGC has to expand it first.

Local waypoints, YAML (``.yaml``/``.yml``), metres from home, ``up`` positive::

    frame: local            # local (default): LOCAL_NED, x/y = m*1e4, z = -up
                            # relative: GLOBAL_RELATIVE_ALT_INT, needs origin (or the
                            # vehicle's home, which `mission upload` reads)
    origin: [47.397742, 8.545594]   # lat, lon [deg] (, alt AMSL [m]); frame: relative only
    takeoff: 5              # optional NAV_TAKEOFF to 5 m first
    speed: 4                # optional DO_CHANGE_SPEED [m/s] before the first waypoint
    radius: 1.0             # default acceptance radius [m] (0 = the vehicle's NAV_ACC_RAD)
    hold: 0                 # default hold time at each waypoint [s]
    waypoints:
      - [20, 0, 5]                              # north, east, up [m]
      - {north: 20, east: 20, up: 5, hold: 2, yaw: 90, radius: 0.5}
    end: land               # optional: land (NAV_LAND at the last waypoint) | rtl
                            # (NAV_RETURN_TO_LAUNCH)

Local waypoints, CSV (``.csv``): a header naming the columns ``north,east,up`` and
optionally ``hold,yaw,radius``; ``#`` starts a comment; frame LOCAL_NED.
"""

from __future__ import annotations

import bisect
import csv
import io
import json
import json.decoder
import json.scanner
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.errors import FileFormatError
from gcs_tools.geo import geodetic_to_ned, ned_to_geodetic

# MAV_FRAME
FRAME_GLOBAL, FRAME_LOCAL_NED = mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_LOCAL_NED
FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_MISSION, \
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_LOCAL_ENU, FRAME_GLOBAL_INT = mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_LOCAL_OFFSET_NED = mavlink.MAV_FRAME_LOCAL_OFFSET_NED
FRAME_GLOBAL_TERRAIN_ALT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                           FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT,
                           FRAME_GLOBAL_TERRAIN_ALT_INT})
LOCAL_FRAMES = frozenset({FRAME_LOCAL_NED, FRAME_LOCAL_ENU, FRAME_LOCAL_OFFSET_NED,
                          mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
                          mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_LOCAL_FLU})
#: every MAV_FRAME of the common dialect
KNOWN_FRAMES = frozenset(k for k, e in mavlink.enums["MAV_FRAME"].items()
                         if not e.name.endswith("_ENUM_END"))
#: frames whose altitude is above home
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})

# MAV_CMD used by the readers/writers
NAV_WAYPOINT, NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND, NAV_TAKEOFF = mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_TAKEOFF
DO_JUMP, DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_CMD_DO_CHANGE_SPEED
#: commands that are navigation targets (have a position the vehicle flies to)
NAV_POSITION_COMMANDS = frozenset({
    NAV_WAYPOINT, NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TURNS, NAV_LOITER_TIME,
    NAV_LAND, NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LOITER_TO_ALT})

WPL_HEADER = "QGC WPL 110"


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT.

    ``x``, ``y``: latitude/longitude [deg * 1e7] in global frames, north/east [m * 1e4] in
    local frames, param5/param6 rounded to integers otherwise. ``z``: altitude [m] (AMSL or
    above home, by frame), or local z down [m]. ``line`` is where the item came from in
    its file (for error messages); it takes no part in comparisons.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0
    line: int | None = field(default=None, compare=False, repr=False)

    @property
    def params(self) -> tuple[float, float, float, float]:
        return self.param1, self.param2, self.param3, self.param4

    def same_as(self, other: MissionItem, tol: float = 1e-4) -> bool:
        """Equal field by field, floats within ``tol`` (float32 on the wire), NaN == NaN."""
        if (self.seq, self.frame, self.command, self.autocontinue, self.x, self.y) != \
                (other.seq, other.frame, other.command, other.autocontinue, other.x, other.y):
            return False
        for a, b in zip(self.params + (self.z,), other.params + (other.z,), strict=True):
            if math.isnan(a) or math.isnan(b):
                if not (math.isnan(a) and math.isnan(b)):
                    return False
            elif abs(a - b) > tol * max(1.0, abs(a)):
                return False
        return True


@dataclass
class Mission:
    """Items ready to upload, and the planned home of the file when it had one."""

    items: list[MissionItem]
    home: tuple[float, float, float] | None = None  # lat, lon [deg], alt AMSL [m]
    source: str = ""  # format read: "wpl", "plan", "yaml", "csv"

    def __len__(self) -> int:
        return len(self.items)


# -- coordinate scaling --------------------------------------------------------------------
def to_int_xy(value: float, frame: int) -> int:
    """A file's x/y (deg, m or a plain parameter) -> MISSION_ITEM_INT's integer."""
    if frame in GLOBAL_FRAMES:
        return int(round(value * 1e7))
    if frame in LOCAL_FRAMES:
        return int(round(value * 1e4))
    return int(round(value))


def from_int_xy(value: int, frame: int) -> float:
    """MISSION_ITEM_INT's integer x/y -> deg, m or the plain parameter."""
    if frame in GLOBAL_FRAMES:
        return value / 1e7
    if frame in LOCAL_FRAMES:
        return value / 1e4
    return float(value)


def renumber(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(it, seq=i) if it.seq != i else it for i, it in enumerate(items)]


# -- checks shared by the readers ----------------------------------------------------------
def check_item(item: MissionItem, path: str | None = None) -> None:
    """Refuse what no vehicle could fly: unknown frame, coordinates out of range, inf."""
    line = item.line

    def bad(msg: str):
        raise FileFormatError(f"item {item.seq}: {msg}", path, line)

    if item.frame not in KNOWN_FRAMES:
        bad(f"unknown frame {item.frame}")
    if not 0 <= item.command <= 65535:
        bad(f"command {item.command} outside 0..65535")
    for i, p in enumerate(item.params, 1):
        if math.isinf(p):
            bad(f"param{i} is infinite")
    if math.isinf(item.z):
        bad("z (param7) is infinite")
    if item.frame in GLOBAL_FRAMES and not (item.x == 0 and item.y == 0):
        if not -900_000_000 <= item.x <= 900_000_000:
            bad(f"latitude {item.x / 1e7:g} outside -90..90")
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            bad(f"longitude {item.y / 1e7:g} outside -180..180")
    if not -(2**31) <= item.x < 2**31 or not -(2**31) <= item.y < 2**31:
        bad("x/y does not fit MISSION_ITEM_INT's int32")


# -- QGC WPL 110 ---------------------------------------------------------------------------
def _number(text: str, what: str, path, line, integer: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FileFormatError(f"{what}: {text!r} is not a number", path, line) from None
    if integer:
        if not math.isfinite(value) or value != int(value):
            raise FileFormatError(f"{what}: {text!r} is not an integer", path, line)
        return int(value)
    return value


def read_wpl(text: str, path: str | None = None, home_item: str = "auto") -> Mission:
    """Parse a QGC WPL 110 file (see the module docstring for ``home_item``)."""
    if home_item not in ("auto", "keep", "skip"):
        raise ValueError(f"home_item must be auto, keep or skip, not {home_item!r}")
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise FileFormatError("empty file (expected 'QGC WPL 110')", path, 1)
    head = lines[first].split()
    if len(head) != 3 or head[:2] != ["QGC", "WPL"]:
        raise FileFormatError(f"expected 'QGC WPL 110', got {lines[first].strip()!r}", path,
                              first + 1)
    if head[2] != "110":
        raise FileFormatError(f"WPL version {head[2]} not supported (only 110)", path, first + 1)
    items: list[MissionItem] = []
    names = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
             "x", "y", "z", "autocontinue")
    for n, raw in enumerate(lines[first + 1:], start=first + 2):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        fields = raw.split()
        if len(fields) != 12:
            raise FileFormatError(f"expected 12 fields ({' '.join(names)}), got {len(fields)}",
                                  path, n)
        v = [_number(f, name, path, n, integer=name in ("seq", "current", "frame", "command",
                                                          "autocontinue"))
             for f, name in zip(fields, names, strict=True)]
        seq, current, frame, command = v[0], v[1], v[2], v[3]
        if seq != len(items):
            raise FileFormatError(f"seq {seq} out of order (expected {len(items)})", path, n)
        if frame not in KNOWN_FRAMES:
            raise FileFormatError(f"item {seq}: unknown frame {frame}", path, n)
        if not (math.isfinite(v[8]) and math.isfinite(v[9])):
            raise FileFormatError(f"item {seq}: x/y must be finite", path, n)
        item = MissionItem(seq=seq, frame=frame, command=command, current=int(current != 0),
                           autocontinue=int(v[11] != 0), param1=v[4], param2=v[5],
                           param3=v[6], param4=v[7], x=to_int_xy(v[8], frame),
                           y=to_int_xy(v[9], frame), z=v[10], line=n)
        check_item(item, path)
        items.append(item)
    home = None
    if items and (home_item == "skip" or (home_item == "auto" and items[0].frame == FRAME_GLOBAL
                                          and items[0].command == NAV_WAYPOINT)):
        h = items.pop(0)
        home = (h.x / 1e7, h.y / 1e7, h.z)
        # a DO_JUMP targets a line's seq, which counted the home line
        items = [replace(it, param1=it.param1 - 1) if it.command == DO_JUMP and it.param1 >= 1
                 else it for it in renumber(items)]
    items = [replace(it, current=0) for it in items]
    return Mission(items, home, "wpl")


def write_wpl(mission: Mission) -> str:
    """QGC WPL 110 text, MAVProxy's number format; line 0 is the home (zeros if unknown)."""
    out = [WPL_HEADER]
    lat, lon, alt = mission.home or (0.0, 0.0, 0.0)
    out.append(f"0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t{lat:.8f}\t{lon:.8f}\t"
               f"{alt:f}\t1")
    for i, it in enumerate(mission.items, start=1):
        x, y = from_int_xy(it.x, it.frame), from_int_xy(it.y, it.frame)
        p1 = it.param1 + 1 if it.command == DO_JUMP else it.param1  # lines count home
        out.append(f"{i}\t0\t{it.frame}\t{it.command}\t{p1:f}\t{it.param2:f}\t"
                   f"{it.param3:f}\t{it.param4:f}\t{x:.8f}\t{y:.8f}\t{it.z:f}\t"
                   f"{it.autocontinue}")
    return "\n".join(out) + "\n"


# -- QGroundControl .plan ------------------------------------------------------------------
class _Obj(dict):
    """A JSON object that remembers the line it started on."""

    line: int | None = None


def _json_with_lines(text: str, path: str | None):
    """json.loads, except every object is a :class:`_Obj` with its line number."""
    starts = [0] + [i + 1 for i, c in enumerate(text) if c == "\n"]
    decoder = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
        _s, end = s_and_end
        obj, new_end = json.decoder.JSONObject(s_and_end, strict, scan_once, None, None, memo)
        result = _Obj(obj)
        result.line = bisect.bisect_right(starts, end - 1)
        return result, new_end

    decoder.parse_object = parse_object
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # the C scanner ignores hooks
    try:
        return decoder.decode(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"not valid JSON: {exc.msg}", path, exc.lineno) from None


def _param(value, what, path, line) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FileFormatError(f"{what}: {value!r} is not a number or null", path, line)
    return float(value)


def read_plan(text: str, path: str | None = None) -> Mission:
    """Parse a QGroundControl ``.plan`` file (SimpleItems only)."""
    doc = _json_with_lines(text, path)
    line = getattr(doc, "line", 1)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise FileFormatError("not a QGroundControl plan (fileType is not 'Plan')", path, line)
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise FileFormatError("no mission.items list", path, getattr(mission, "line", line))
    home = None
    planned = mission.get("plannedHomePosition")
    if isinstance(planned, list) and len(planned) == 3 and all(
            isinstance(v, int | float) for v in planned):
        home = (float(planned[0]), float(planned[1]), float(planned[2]))
    raw_items = []
    for k, obj in enumerate(mission["items"]):
        ln = getattr(obj, "line", None)
        if not isinstance(obj, dict):
            raise FileFormatError(f"mission item {k} is not an object", path, ln)
        kind = obj.get("type")
        if kind == "ComplexItem":
            raise FileFormatError(
                f"mission item {k}: complex item {obj.get('complexItemType', '?')!r} not "
                "supported (only SimpleItem; let QGC export it as waypoints)", path, ln)
        if kind != "SimpleItem":
            raise FileFormatError(f"mission item {k}: unknown type {kind!r}", path, ln)
        for key in ("command", "frame", "params"):
            if key not in obj:
                raise FileFormatError(f"mission item {k}: missing {key!r}", path, ln)
        params = obj["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise FileFormatError(f"mission item {k}: params must be a list of 7", path, ln)
        cmd, frame = obj["command"], obj["frame"]
        for name, v in (("command", cmd), ("frame", frame)):
            if isinstance(v, bool) or not isinstance(v, int):
                raise FileFormatError(f"mission item {k}: {name} {v!r} is not an integer",
                                      path, ln)
        p = [_param(v, f"mission item {k}: params[{i}]", path, ln) for i, v in enumerate(params)]
        if frame not in KNOWN_FRAMES:
            raise FileFormatError(f"mission item {k}: unknown frame {frame}", path, ln)
        if not (math.isfinite(p[4]) or math.isnan(p[4])) or math.isinf(p[5]):
            raise FileFormatError(f"mission item {k}: x/y infinite", path, ln)
        x = 0 if math.isnan(p[4]) else to_int_xy(p[4], frame)
        y = 0 if math.isnan(p[5]) else to_int_xy(p[5], frame)
        item = MissionItem(seq=k, frame=frame, command=cmd, param1=p[0], param2=p[1],
                           param3=p[2], param4=p[3], x=x, y=y, z=p[6],
                           autocontinue=int(bool(obj.get("autoContinue", True))), line=ln)
        check_item(item, path)
        raw_items.append((item, obj.get("doJumpId")))
    by_jump_id = {jid: i for i, (_it, jid) in enumerate(raw_items) if isinstance(jid, int)}
    items = []
    for item, _jid in raw_items:
        if item.command == DO_JUMP:
            target = by_jump_id.get(int(item.param1)) if math.isfinite(item.param1) else None
            if target is None:
                raise FileFormatError(f"mission item {item.seq}: DO_JUMP to doJumpId "
                                      f"{item.param1:g}, which no item has", path, item.line)
            item = replace(item, param1=float(target))
        items.append(item)
    return Mission(items, home, "plan")


def _json_num(v: float):
    return None if math.isnan(v) else v


def write_plan(mission: Mission, vehicle_type: int = 2, firmware_type: int = 12) -> str:
    """QGroundControl ``.plan`` JSON (SimpleItems; doJumpId = index + 1)."""
    items = []
    for i, it in enumerate(mission.items):
        p1 = it.param1 + 1 if it.command == DO_JUMP else it.param1
        xs = [from_int_xy(it.x, it.frame), from_int_xy(it.y, it.frame)]
        items.append({"type": "SimpleItem", "autoContinue": bool(it.autocontinue),
                      "command": it.command, "doJumpId": i + 1, "frame": it.frame,
                      "params": [_json_num(v) for v in (p1, it.param2, it.param3, it.param4,
                                                         *xs, it.z)]})
    home = list(mission.home) if mission.home else [0, 0, 0]
    doc = {"fileType": "Plan", "groundStation": "quadfc-gcs", "version": 1,
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"version": 2, "firmwareType": firmware_type, "vehicleType": vehicle_type,
                       "cruiseSpeed": 5, "hoverSpeed": 5, "plannedHomePosition": home,
                       "items": items}}
    return json.dumps(doc, indent=4) + "\n"


# -- local waypoints: YAML and CSV ---------------------------------------------------------
class _Map(dict):
    line: int | None = None


class _Seq(list):
    line: int | None = None


class _LineLoader(yaml.SafeLoader):
    """SafeLoader whose mappings and sequences remember their (1-based) line."""


def _construct_map(loader, node):
    loader.flatten_mapping(node)
    result = _Map(loader.construct_mapping(node, deep=True))
    result.line = node.start_mark.line + 1
    return result


def _construct_seq(loader, node):
    result = _Seq(loader.construct_sequence(node, deep=True))
    result.line = node.start_mark.line + 1
    return result


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_map)
_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_seq)


def load_yaml_with_lines(text: str, path: str | None = None):
    """yaml.safe_load, except mappings/lists carry ``.line``; syntax errors -> FileFormatError."""
    try:
        return yaml.load(text, Loader=_LineLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise FileFormatError(f"YAML: {exc.problem or exc}", path,
                              mark.line + 1 if mark else None) from None
    except yaml.YAMLError as exc:
        raise FileFormatError(f"YAML: {exc}", path) from None


@dataclass
class LocalWaypoint:
    """A waypoint in metres from home (north, east, up) with its options."""

    north_m: float
    east_m: float
    up_m: float
    hold_s: float = 0.0
    yaw_deg: float = math.nan
    radius_m: float = 0.0
    line: int | None = None


def _finite(value, what: str, path, line, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FileFormatError(f"{what} must be a finite number, got {value!r}", path, line)
    if not lo <= value <= hi:
        raise FileFormatError(f"{what} {value:g} outside [{lo:g}, {hi:g}]", path, line)
    return float(value)


_WP_KEYS = {"north", "east", "up", "hold", "yaw", "radius"}


def _waypoint(entry, k: int, defaults: dict, path, line) -> LocalWaypoint:
    ln = getattr(entry, "line", line)
    what = f"waypoint {k}"
    if isinstance(entry, list):
        if not 3 <= len(entry) <= 4:
            raise FileFormatError(f"{what}: expected [north, east, up] or [north, east, up, "
                                  f"hold], got {len(entry)} values", path, ln)
        entry = dict(zip(("north", "east", "up", "hold"), entry, strict=False))
    elif not isinstance(entry, dict):
        raise FileFormatError(f"{what}: expected a list [north, east, up] or a mapping", path, ln)
    unknown = set(entry) - _WP_KEYS
    if unknown:
        raise FileFormatError(f"{what}: unknown key(s) {', '.join(sorted(map(str, unknown)))} "
                              f"(known: {', '.join(sorted(_WP_KEYS))})", path, ln)
    for key in ("north", "east", "up"):
        if key not in entry:
            raise FileFormatError(f"{what}: missing {key!r}", path, ln)
    yaw = entry.get("yaw", math.nan)
    return LocalWaypoint(
        north_m=_finite(entry["north"], f"{what}: north", path, ln, -1e6, 1e6),
        east_m=_finite(entry["east"], f"{what}: east", path, ln, -1e6, 1e6),
        up_m=_finite(entry["up"], f"{what}: up", path, ln, -1000.0, 10000.0),
        hold_s=_finite(entry.get("hold", defaults["hold"]), f"{what}: hold", path, ln, 0, 3600),
        yaw_deg=math.nan if yaw is None or (isinstance(yaw, float) and math.isnan(yaw))
        else _finite(yaw, f"{what}: yaw", path, ln, -360, 360),
        radius_m=_finite(entry.get("radius", defaults["radius"]), f"{what}: radius", path, ln,
                         0, 1000),
        line=ln)


def local_items(waypoints: list[LocalWaypoint], frame: str = "local",
                origin: tuple[float, ...] | None = None, takeoff_m: float | None = None,
                speed_m_s: float | None = None, end: str | None = None,
                path: str | None = None) -> list[MissionItem]:
    """Waypoints in metres from home -> mission items.

    ``frame="local"``: MAV_FRAME_LOCAL_NED, x/y = north/east * 1e4, z = -up.
    ``frame="relative"``: MAV_FRAME_GLOBAL_RELATIVE_ALT_INT around ``origin`` (lat, lon[,
    alt AMSL]; the vehicle's home when uploading), z = up (above home). Positions go
    through the vehicle's own local frame (:mod:`gcs_tools.geo`).
    """
    if frame == "relative" and origin is None:
        raise FileFormatError("frame: relative needs an origin [lat, lon] (in the file, or "
                              "the vehicle's home: upload to a vehicle)", path, None)
    items: list[MissionItem] = []
    fr = FRAME_LOCAL_NED if frame == "local" else FRAME_GLOBAL_RELATIVE_ALT_INT

    def position(n: float, e: float, up: float) -> tuple[int, int, float]:
        if frame == "local":
            return to_int_xy(n, fr), to_int_xy(e, fr), -up
        lat, lon, _ = ned_to_geodetic(origin, n, e, -up)
        return to_int_xy(lat, fr), to_int_xy(lon, fr), up

    if takeoff_m is not None:
        x, y, z = position(0.0, 0.0, takeoff_m)
        if frame == "relative":
            x = y = 0  # "here": the vehicle's own position
        items.append(MissionItem(seq=0, frame=fr, command=NAV_TAKEOFF, param4=math.nan,
                                 x=x, y=y, z=z))
    if speed_m_s is not None:
        items.append(MissionItem(seq=0, frame=FRAME_MISSION, command=DO_CHANGE_SPEED,
                                 param1=1.0, param2=speed_m_s, param3=-1.0))
    for wp in waypoints:
        x, y, z = position(wp.north_m, wp.east_m, wp.up_m)
        items.append(MissionItem(seq=0, frame=fr, command=NAV_WAYPOINT, param1=wp.hold_s,
                                 param2=wp.radius_m, param4=wp.yaw_deg, x=x, y=y, z=z,
                                 line=wp.line))
    if end == "land":  # where the last waypoint is (x = y = 0 would be home in LOCAL_NED)
        last = waypoints[-1]
        x, y, _z = position(last.north_m, last.east_m, 0.0)
        items.append(MissionItem(seq=0, frame=fr, command=NAV_LAND, param4=math.nan, x=x, y=y,
                                 z=math.nan if frame == "local" else 0.0))
    elif end == "rtl":
        items.append(MissionItem(seq=0, frame=FRAME_MISSION, command=NAV_RETURN_TO_LAUNCH))
    items = renumber(items)
    for it in items:
        check_item(it, path)
    return items


_YAML_KEYS = {"frame", "origin", "takeoff", "speed", "radius", "hold", "waypoints", "end"}


def read_yaml(text: str, path: str | None = None,
              origin: tuple[float, ...] | None = None) -> Mission:
    """Parse a local-waypoint YAML mission (see the module docstring)."""
    doc = load_yaml_with_lines(text, path)
    if isinstance(doc, list):
        doc = _Map(waypoints=doc)
    if not isinstance(doc, dict):
        raise FileFormatError("expected a mapping with 'waypoints' (or a list of waypoints)",
                              path, 1)
    line = getattr(doc, "line", 1)
    unknown = set(doc) - _YAML_KEYS
    if unknown:
        raise FileFormatError(f"unknown key(s) {', '.join(sorted(map(str, unknown)))} (known: "
                              f"{', '.join(sorted(_YAML_KEYS))})", path, line)
    frame = doc.get("frame", "local")
    if frame not in ("local", "relative"):
        raise FileFormatError(f"frame must be 'local' or 'relative', got {frame!r}", path, line)
    if "origin" in doc:
        o = doc["origin"]
        oline = getattr(o, "line", line)
        if not isinstance(o, list) or len(o) not in (2, 3):
            raise FileFormatError("origin must be [lat, lon] or [lat, lon, alt]", path, oline)
        origin = (_finite(o[0], "origin latitude", path, oline, -90, 90),
                  _finite(o[1], "origin longitude", path, oline, -180, 180),
                  _finite(o[2], "origin altitude", path, oline, -500, 10000) if len(o) == 3
                  else 0.0)
    wps = doc.get("waypoints")
    if not isinstance(wps, list) or not wps:
        raise FileFormatError("'waypoints' must be a non-empty list", path,
                              getattr(wps, "line", line))
    defaults = {"hold": doc.get("hold", 0.0), "radius": doc.get("radius", 0.0)}
    waypoints = [_waypoint(e, k, defaults, path, wps.line) for k, e in enumerate(wps)]
    takeoff = doc.get("takeoff")
    takeoff = None if takeoff is None else _finite(takeoff, "takeoff", path, line, 0.5, 10000)
    speed = doc.get("speed")
    speed = None if speed is None else _finite(speed, "speed", path, line, 0.1, 100)
    end = doc.get("end")
    if end not in (None, "land", "rtl"):
        raise FileFormatError(f"end must be 'land' or 'rtl', got {end!r}", path, line)
    items = local_items(waypoints, frame, origin, takeoff, speed, end, path)
    return Mission(items, None, "yaml")


_CSV_COLUMNS = ("north", "east", "up", "hold", "yaw", "radius")


def read_csv(text: str, path: str | None = None) -> Mission:
    """Parse local waypoints from CSV (header ``north,east,up[,hold,yaw,radius]``)."""
    rows = []
    for n, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("#", 1)[0].strip()
        if body:
            rows.append((n, body))
    if not rows:
        raise FileFormatError("empty file (expected a header north,east,up)", path, 1)
    hline, header_text = rows[0]
    header = [h.strip().lower() for h in next(csv.reader(io.StringIO(header_text)))]
    missing = [c for c in ("north", "east", "up") if c not in header]
    unknown = [c for c in header if c not in _CSV_COLUMNS]
    if missing or unknown:
        raise FileFormatError(
            "header must name north,east,up (optional hold,yaw,radius)"
            + (f"; missing {','.join(missing)}" if missing else "")
            + (f"; unknown {','.join(unknown)}" if unknown else ""), path, hline)
    waypoints = []
    for k, (n, body) in enumerate(rows[1:]):
        cells = [c.strip() for c in next(csv.reader(io.StringIO(body)))]
        if len(cells) != len(header):
            raise FileFormatError(f"expected {len(header)} values ({','.join(header)}), got "
                                  f"{len(cells)}", path, n)
        entry = {}
        for name, cell in zip(header, cells, strict=True):
            if cell == "" and name not in ("north", "east", "up"):
                continue
            entry[name] = _number(cell, name, path, n)
        waypoints.append(_waypoint(entry, k, {"hold": 0.0, "radius": 0.0}, path, n))
    if not waypoints:
        raise FileFormatError("no waypoints after the header", path, hline)
    return Mission(local_items(waypoints, path=path), None, "csv")


# -- by file name --------------------------------------------------------------------------
def sniff_format(path: Path, text: str) -> str:
    """'wpl', 'plan', 'yaml' or 'csv' from the extension, else from the content."""
    ext = path.suffix.lower()
    if ext == ".plan":
        return "plan"
    if ext in (".yaml", ".yml"):
        return "yaml"
    if ext == ".csv":
        return "csv"
    stripped = text.lstrip()
    if stripped.startswith("QGC WPL"):
        return "wpl"
    if stripped.startswith("{"):
        return "plan"
    if ext in (".waypoints", ".txt", ".wpl", ".mission"):
        return "wpl"
    raise FileFormatError("unknown mission format (use .waypoints/.txt for QGC WPL 110, "
                          ".plan, .yaml or .csv)", str(path), None)


def load(path: str | Path, origin: tuple[float, ...] | None = None,
         home_item: str = "auto") -> Mission:
    """Read a mission file of any supported format (by extension, else by content)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror}", str(path)) from None
    except UnicodeDecodeError:
        raise FileFormatError("not a text file (UTF-8)", str(path)) from None
    kind = sniff_format(path, text)
    name = str(path)
    if kind == "wpl":
        return read_wpl(text, name, home_item)
    if kind == "plan":
        return read_plan(text, name)
    if kind == "yaml":
        return read_yaml(text, name, origin)
    return read_csv(text, name)


def needs_origin(path: str | Path) -> bool:
    """True for a YAML mission in frame 'relative' without an origin of its own."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        return False
    try:
        doc = load_yaml_with_lines(path.read_text(encoding="utf-8-sig"), str(path))
    except (OSError, UnicodeDecodeError, FileFormatError):
        return False
    return isinstance(doc, dict) and doc.get("frame") == "relative" and "origin" not in doc


def save(path: str | Path, mission: Mission) -> str:
    """Write ``mission`` as .plan (by extension) or QGC WPL 110 (anything else)."""
    path = Path(path)
    kind = "plan" if path.suffix.lower() == ".plan" else "wpl"
    if path.suffix.lower() in (".yaml", ".yml", ".csv"):
        raise FileFormatError("download writes QGC WPL 110 (.waypoints) or .plan, not "
                              f"{path.suffix}", str(path))
    text = write_plan(mission) if kind == "plan" else write_wpl(mission)
    path.write_text(text, encoding="utf-8")
    return kind


# -- geometry (mission run summary) --------------------------------------------------------
def item_ned(item: MissionItem, home: tuple[float, float, float] | None
             ) -> tuple[float, float, float] | None:
    """Position of a navigation item in local NED from home [m], or None if it has none.

    Global items need ``home`` (lat, lon, alt AMSL); x = y = 0 means "where the vehicle is"
    and has no fixed position either.
    """
    if item.command not in NAV_POSITION_COMMANDS:
        return None
    if item.frame in LOCAL_FRAMES:
        if item.frame != FRAME_LOCAL_NED:
            return None
        return item.x / 1e4, item.y / 1e4, item.z
    if item.frame in GLOBAL_FRAMES and home is not None and (item.x or item.y):
        alt = item.z if item.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT) else home[2] + item.z
        return geodetic_to_ned(home, item.x / 1e7, item.y / 1e7, alt)
    return None
