"""Mission files: QGC WPL 110, .plan, YAML and CSV local waypoints (no vehicle needed)."""

from __future__ import annotations

import json
import math

import pytest
from pyproj import Geod

from gcs_tools import missionfile as mf
from gcs_tools.errors import FileFormatError
from gcs_tools.geo import geodetic_to_ned, ned_to_geodetic

HOME = (47.397742, 8.545594, 488.0)

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\tnan\t0\t0\t5.0\t1
2\t0\t3\t16\t0\t2.0\t0\tnan\t47.3979216\t8.545594\t5.0\t1
3\t0\t2\t178\t1\t4.0\t-1\t0\t0\t0\t0\t1
4\t0\t3\t16\t1.5\t0\t0\t90\t47.3979216\t8.5458594\t6.5\t1
5\t0\t3\t21\t0\t0\t0\tnan\t0\t0\t0\t1
"""


def test_wpl_items_are_scaled_to_mission_item_int_and_home_line_is_dropped():
    m = mf.read_wpl(WPL, "m.waypoints")
    assert m.home == pytest.approx(HOME)
    assert [it.command for it in m.items] == [22, 16, 178, 16, 21]
    assert [it.seq for it in m.items] == [0, 1, 2, 3, 4]
    wp = m.items[1]
    assert (wp.frame, wp.x, wp.y, wp.z, wp.param2) == (3, 473979216, 85455940, 5.0, 2.0)
    assert math.isnan(m.items[0].param4)
    assert m.items[3].param4 == 90.0 and m.items[3].param1 == 1.5
    assert m.items[0].line == 3  # file lines are kept for error messages


def test_wpl_home_item_keep_and_skip():
    kept = mf.read_wpl(WPL, home_item="keep")
    assert len(kept) == 6 and kept.items[0].frame == 0 and kept.home is None
    # a file whose line 0 is a real waypoint (frame 3) keeps it under "auto"
    no_home = WPL.replace("0\t1\t0\t16", "0\t1\t3\t16")
    assert len(mf.read_wpl(no_home)) == 6
    assert len(mf.read_wpl(no_home, home_item="skip")) == 5


def test_wpl_round_trip_through_the_writer():
    m = mf.read_wpl(WPL)
    back = mf.read_wpl(mf.write_wpl(m))
    assert back.home == pytest.approx(m.home)
    assert all(a.same_as(b) for a, b in zip(m.items, back.items, strict=True))


@pytest.mark.parametrize("bad_line, message", [
    ("2\t0\t3\t16\t0\t2.0\t0\tnan\t47.39\t8.54\t5.0", "expected 12 fields"),
    ("2\t0\t3\t16\t0\tX\t0\tnan\t47.39\t8.54\t5.0\t1", "param2: 'X' is not a number"),
    ("7\t0\t3\t16\t0\t0\t0\tnan\t47.39\t8.54\t5.0\t1", "seq 7 out of order"),
    ("2\t0\t3\t16\t0\t0\t0\tnan\t97.39\t8.54\t5.0\t1", "latitude 97.39 outside"),
    ("2\t0\t99\t16\t0\t0\t0\tnan\t47.39\t8.54\t5.0\t1", "unknown frame 99"),
    ("2\t0\t3\t16.5\t0\t0\t0\tnan\t47.39\t8.54\t5.0\t1", "command: '16.5' is not an integer"),
    ("2\t0\t3\t16\tinf\t0\t0\tnan\t47.39\t8.54\t5.0\t1", "param1 is infinite"),
])
def test_wpl_errors_name_the_line(bad_line, message):
    lines = WPL.splitlines()
    lines[3] = bad_line  # file line 4
    with pytest.raises(FileFormatError) as err:
        mf.read_wpl("\n".join(lines), "bad.waypoints")
    assert err.value.line == 4
    assert message in str(err.value)
    assert str(err.value).startswith("bad.waypoints:4: ")


def test_wpl_header_is_required():
    with pytest.raises(FileFormatError, match="expected 'QGC WPL 110'") as err:
        mf.read_wpl("QGC WPL\n0 1 0 16 0 0 0 0 0 0 0 1\n")
    assert err.value.line == 1
    with pytest.raises(FileFormatError, match="version 120 not supported"):
        mf.read_wpl("QGC WPL 120\n")


PLAN = {
    "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
        "hoverSpeed": 5, "plannedHomePosition": list(HOME),
        "items": [
            {"type": "SimpleItem", "autoContinue": True, "command": 22, "doJumpId": 1,
             "frame": 3, "params": [0, 0, 0, None, 47.397742, 8.545594, 10]},
            {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2,
             "frame": 3, "params": [0, 0, 0, None, 47.3979216, 8.545594, 10]},
            {"type": "SimpleItem", "autoContinue": True, "command": 177, "doJumpId": 3,
             "frame": 2, "params": [2, 1, 0, 0, 0, 0, 0]},
            {"type": "SimpleItem", "autoContinue": True, "command": 20, "doJumpId": 4,
             "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0]},
        ]}}


def test_plan_simple_items_nan_params_and_do_jump_ids():
    m = mf.read_plan(json.dumps(PLAN, indent=2))
    assert m.home == pytest.approx(HOME)
    assert [it.command for it in m.items] == [22, 16, 177, 20]
    assert math.isnan(m.items[0].param4)
    assert m.items[1].x == 473979216 and m.items[1].z == 10.0
    assert m.items[2].param1 == 1.0  # doJumpId 2 is item index 1


def test_plan_round_trip():
    m = mf.read_plan(json.dumps(PLAN))
    back = mf.read_plan(mf.write_plan(m))
    assert all(a.same_as(b) for a, b in zip(m.items, back.items, strict=True))
    assert back.items[2].param1 == 1.0


def test_plan_errors_name_the_line():
    doc = json.loads(json.dumps(PLAN))
    doc["mission"]["items"][2] = {"type": "ComplexItem", "complexItemType": "survey"}
    text = json.dumps(doc, indent=2)
    with pytest.raises(FileFormatError, match="complex item 'survey' not supported") as err:
        mf.read_plan(text, "x.plan")
    # the line where the item's object starts
    assert text.splitlines()[err.value.line - 1].strip() == "{"
    assert '"ComplexItem"' in text.splitlines()[err.value.line]
    with pytest.raises(FileFormatError, match="not valid JSON") as err:
        mf.read_plan('{\n "fileType": "Plan",\n "mission": [,]\n}')
    assert err.value.line == 3
    doc = json.loads(json.dumps(PLAN))
    doc["mission"]["items"][1]["params"][4] = 123.0
    with pytest.raises(FileFormatError, match="latitude 123 outside"):
        mf.read_plan(json.dumps(doc, indent=1))
    doc["mission"]["items"][1]["params"] = [0, 0]
    with pytest.raises(FileFormatError, match="params must be a list of 7"):
        mf.read_plan(json.dumps(doc, indent=1))


SQUARE = """# a 20 m square at 5 m
takeoff: 5
speed: 4
waypoints:
  - [20, 0, 5]
  - [20, 20, 5]
  - {north: 0, east: 20, up: 5, hold: 1, yaw: 90, radius: 0.5}
  - [0, 0, 5]
end: land
"""


def test_yaml_local_waypoints_become_local_ned_items():
    m = mf.read_yaml(SQUARE)
    cmds = [it.command for it in m.items]
    assert cmds == [22, 178, 16, 16, 16, 16, 21]
    wp = m.items[3]
    assert (wp.frame, wp.x, wp.y, wp.z) == (1, 200000, 200000, -5.0)  # m * 1e4, z down
    third = m.items[4]
    assert (third.param1, third.param2, third.param4) == (1.0, 0.5, 90.0)
    assert m.items[1].param2 == 4.0
    assert m.items[2].line == 5
    land = mf.read_yaml(SQUARE.replace("  - [0, 0, 5]\n", "")).items[-1]
    assert (land.command, land.frame, land.x, land.y) == (21, 1, 0, 200000)  # at the last wp
    assert math.isnan(land.z)


def test_yaml_relative_frame_uses_the_origin():
    text = SQUARE.replace("takeoff: 5", "frame: relative\norigin: [47.397742, 8.545594]")
    m = mf.read_yaml(text)
    wp = m.items[2]
    assert wp.frame == 6 and wp.z == 5.0
    n, e, _d = geodetic_to_ned(HOME[:2], wp.x / 1e7, wp.y / 1e7, 5.0)
    assert (n, e) == pytest.approx((20.0, 20.0), abs=0.01)  # 1e-7 deg ~ 1 cm
    with pytest.raises(FileFormatError, match="needs an origin"):
        mf.read_yaml(SQUARE.replace("takeoff: 5", "frame: relative"))


@pytest.mark.parametrize("replace, line, message", [
    ("  - [20, 20, 5]", 6, "waypoint 1: expected [north, east, up]"),
    ("  - {north: 0, east: 20, hold: 1}", 7, "waypoint 2: missing 'up'"),
    ("  - {north: 0, east: 20, up: 5, speed: 3}", 7, "unknown key(s) speed"),
    ("  - [20, 0, five]", 5, "up must be a finite number"),
])
def test_yaml_errors_name_the_line(replace, line, message):
    lines = SQUARE.splitlines()
    target = {5: 4, 6: 5, 7: 6}[line]
    lines[target] = replace if "[20, 20, 5]" not in replace else "  - [20, 20]"
    with pytest.raises(FileFormatError) as err:
        mf.read_yaml("\n".join(lines), "sq.yaml")
    assert err.value.line == line
    assert message in str(err.value)


def test_yaml_syntax_error_has_a_line():
    with pytest.raises(FileFormatError) as err:
        mf.read_yaml("waypoints:\n  - [1, 2, 3]\n  - [1, 2\n")
    assert err.value.line is not None and err.value.line >= 3


def test_csv_local_waypoints_and_errors():
    text = "# square\nnorth,east,up,hold\n20,0,5,\n20,20,5,2\n"
    m = mf.read_csv(text)
    assert [(it.x, it.y, it.z, it.param1) for it in m.items] == [
        (200000, 0, -5.0, 0.0), (200000, 200000, -5.0, 2.0)]
    with pytest.raises(FileFormatError, match="expected 4 values") as err:
        mf.read_csv(text + "1,2\n", "w.csv")
    assert err.value.line == 5
    with pytest.raises(FileFormatError, match="missing up") as err:
        mf.read_csv("north,east\n1,2\n")
    assert err.value.line == 1


def test_load_picks_the_format_by_extension_or_content(tmp_path):
    (tmp_path / "a.waypoints").write_text(WPL)
    (tmp_path / "b.plan").write_text(json.dumps(PLAN))
    (tmp_path / "c.yaml").write_text(SQUARE)
    (tmp_path / "d.csv").write_text("north,east,up\n1,2,3\n")
    (tmp_path / "e.txt").write_text(WPL)
    kinds = [mf.load(tmp_path / n).source for n in ("a.waypoints", "b.plan", "c.yaml",
                                                     "d.csv", "e.txt")]
    assert kinds == ["wpl", "plan", "yaml", "csv", "wpl"]
    (tmp_path / "f.bin").write_text("hello")
    with pytest.raises(FileFormatError, match="unknown mission format"):
        mf.load(tmp_path / "f.bin")


def test_local_frame_matches_the_geodesic_and_the_vehicle():
    """gcs_tools.geo converts as the vehicle does (fc.geo, imported here only to compare)."""
    from fc.geo import LocalFrame

    vehicle = LocalFrame(*HOME)
    geod = Geod(ellps="WGS84")
    for north, east in ((100.0, 0.0), (0.0, 100.0), (-70.0, 70.0), (1000.0, -500.0),
                        (5000.0, 5000.0)):
        lat, lon, alt = ned_to_geodetic(HOME, north, east, 0.0)
        assert vehicle.to_ned(lat, lon, alt) == pytest.approx([north, east, 0.0], abs=1e-6)
        assert geodetic_to_ned(HOME, lat, lon, alt) == pytest.approx((north, east, 0.0),
                                                                      abs=1e-6)
        _az, _baz, dist = geod.inv(HOME[1], HOME[0], lon, lat)
        # a tangent plane at 488 m, the geodesic on the ellipsoid: they differ by the
        # height factor h/R (7.7e-5) and by ~d^3/R^2 (mm at 1 km)
        d = math.hypot(north, east)
        assert dist == pytest.approx(d, rel=1e-4, abs=1e-3 + 3e-9 * d**2)


def test_item_ned_for_local_and_global_items():
    m = mf.read_wpl(WPL)
    assert mf.item_ned(m.items[1], HOME) == pytest.approx((19.9692, 0.0, -5.0), abs=1e-3)
    amsl = mf.MissionItem(seq=0, frame=0, command=16, x=473979216, y=85455940, z=498.0)
    assert mf.item_ned(amsl, HOME)[2] == pytest.approx(-10.0, abs=1e-3)
    assert mf.item_ned(m.items[2], HOME) is None  # DO_CHANGE_SPEED has no position
    local = mf.read_yaml(SQUARE).items[2]
    assert mf.item_ned(local, None) == (20.0, 0.0, -5.0)


def test_wpl_do_jump_targets_count_the_home_line():
    text = ("QGC WPL 110\n"
            "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1\n"
            "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5.0\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t47.3978\t8.5457\t5.0\t1\n"
            "3\t0\t2\t177\t2\t3\t0\t0\t0\t0\t0\t1\n")
    m = mf.read_wpl(text)
    jump = m.items[2]
    assert (jump.command, jump.param1, jump.param2) == (mf.DO_JUMP, 1.0, 3.0)  # line 2 = item 1
    assert m.items[1].command == mf.NAV_WAYPOINT
    back = mf.write_wpl(m).splitlines()
    assert back[4].split("\t")[3:6] == ["177", "2.000000", "3.000000"]
    kept = mf.read_wpl(text, home_item="keep")  # line 0 uploaded: seqs are the lines'
    assert kept.items[3].param1 == 2.0
