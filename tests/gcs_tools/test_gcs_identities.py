"""The ground tools against the emulator in both identities: PX4 (the default) and
ArduCopter (``python -m fc --autopilot ardupilot``), over UDP on 127.0.0.1.

The same commands, files and scripts must give the same results on both, each spoken in
that autopilot's dialect: a C-cast INT32 set read back, modes by the autopilot's names,
telemetry on an ArduCopter that streams nothing until asked, a mission with ArduPilot's
home at item 0 verified, a takeoff to 5 m above home (not AMSL) and a landing seen.
"""

from __future__ import annotations

import json

import pytest

from gcs_tools.link import Vehicle

from .conftest import SQUARE, start_emulator

#: per identity: emulator arguments, what status says, an INT32 parameter (default, new)
IDENTITIES = {
    "px4": {"args": (), "autopilot": "PX4", "boot_mode": "HOLD", "hold": "HOLD",
            "int_param": ("FC_NAV_RATE", 50, 25)},
    "ardupilot": {"args": ("--autopilot", "ardupilot"), "autopilot": "ArduPilot",
                  "boot_mode": "STABILIZE", "hold": "LOITER",
                  "int_param": ("RTL_ALT", None, 2000)},
}


FLY = """steps:
  - takeoff: 5
  - check: {up: 5, tol: 0.5, armed: true, landed: false}
  - goto: {north: 8, east: 0, up: 5, radius: 0.5}
  - mode: {mode: HOLD_MODE}
  - wait: 1
  - check: {north: 8, east: 0, up: 5, tol: 0.7, mode: HOLD_MODE}
  - land
"""


@pytest.fixture(scope="module", params=sorted(IDENTITIES))
def identity(request, tmp_path_factory):
    spec = IDENTITIES[request.param]
    emu = start_emulator(tmp_path_factory.mktemp(request.param), *spec["args"])
    # ready when it heartbeats: the ArduCopter identity starts a few seconds after its
    # banner (more on a loaded machine), and the tests' own connects wait 10 s
    with Vehicle.connect(emu.url, timeout_s=60, request_streams=False):
        pass
    yield spec, emu
    emu.stop()


def test_status_in_the_autopilots_words(gcs, identity):
    spec, emu = identity
    r = gcs("status", "--json", "--url", emu.url)
    assert r.code == 0, r.err
    s = json.loads(r.out)
    assert (s["autopilot"], s["mode"], s["armed"], s["landed"]) == \
        (spec["autopilot"], spec["boot_mode"], False, True)
    # telemetry came (on ArduCopter only because the tools asked for it)
    assert s["battery_v"] is not None and s["battery_pct"] is not None
    assert s["position_ned_m"] == pytest.approx([0, 0, 0], abs=0.05)
    assert s["home"]["alt_amsl_m"] == pytest.approx(488.0)
    encoding = "PARAM_ENCODE_C_CAST" if spec["autopilot"] == "ArduPilot" else \
        "PARAM_ENCODE_BYTEWISE"
    assert encoding in s["version"]


def test_int32_parameter_set_reads_back(gcs, identity, tmp_path):
    spec, emu = identity
    name, default, new = spec["int_param"]
    r = gcs("param", "get", name, "--url", emu.url)
    assert r.code == 0, r.err
    assert r.out.split()[2] == "INT32"
    old = int(r.out.split()[1])
    if default is not None:
        assert old == default
    saved = tmp_path / "before.parm"
    assert gcs("param", "save", saved, "--url", emu.url).code == 0
    assert gcs("param", "diff", saved, "--url", emu.url).code == 0  # no false differences
    r = gcs("param", "set", name, str(new), "--url", emu.url)
    assert r.code == 0, r.err
    assert r.out.split()[1:4] == [str(old), "->", str(new)]
    assert gcs("param", "get", name, "--url", emu.url).out.split()[1] == str(new)
    r = gcs("param", "diff", saved, "--url", emu.url)
    assert r.code == 1 and r.out.split()[:5] == [name, "file", str(old), "vehicle", str(new)]
    assert gcs("param", "set", name, str(old), "--url", emu.url).code == 0


def test_mission_upload_verify_and_download(gcs, identity, tmp_path):
    from gcs_tools import missionfile as mf

    _spec, emu = identity
    path = tmp_path / "sq.yaml"
    path.write_text(SQUARE)
    r = gcs("mission", "upload", path, "--verify", "--url", emu.url)
    assert r.code == 0, r.err
    assert "verified: 5 items match" in r.out
    out = tmp_path / "back.waypoints"
    assert gcs("mission", "download", out, "--url", emu.url).code == 0
    back = mf.load(out)
    assert [it.command for it in back.items] == [mf.NAV_TAKEOFF] + [mf.NAV_WAYPOINT] * 4
    assert back.home == pytest.approx((47.397742, 8.545594, 488.0), abs=1e-6)
    assert gcs("mission", "clear", "--url", emu.url).code == 0


def test_modes_by_the_autopilots_names(identity):
    spec, emu = identity
    with Vehicle.connect(emu.url, timeout_s=10) as v:
        assert v.state.mode_name == spec["boot_mode"]
        with pytest.raises(ValueError, match=f"unknown {spec['autopilot']} mode"):
            v.dialect.parse_mode("NO_SUCH_MODE")


def test_fly_takeoff_goto_hold_land(gcs, identity, tmp_path):
    spec, emu = identity
    script = tmp_path / "f.yaml"
    script.write_text(FLY.replace("HOLD_MODE", spec["hold"]))
    r = gcs("fly", script, "--url", emu.url)
    assert r.code == 0, r.out + r.err
    r = gcs("status", "--json", "--url", emu.url)
    s = json.loads(r.out)
    assert (s["armed"], s["landed"]) == (False, True)
    assert s["position_ned_m"][:2] == pytest.approx([8, 0], abs=0.7)


def test_timing_on_both(gcs, identity, tmp_path):
    _spec, emu = identity
    out = tmp_path / "t.json"
    r = gcs("timing", "--rate", "25", "--duration", "2", "--rtt-count", "3", "--json", out,
            "--url", emu.url)
    assert r.code == 0, r.out + r.err
    rep = json.loads(out.read_text())
    assert rep["interval_us"] == pytest.approx(40000, rel=0.05)
    assert rep["received"] >= 10
