"""The ground tools against an ArduCopter-behaving peer (tests/gcs_tools/ardupilot_peer.py).

Each check is one the PX4 dialect gets wrong on ArduCopter: integer parameters C cast to
float, modes numbered, streams off until asked for, home at mission item 0, NAV_TAKEOFF
relative in GUIDED, landing seen without EXTENDED_SYS_STATE, GET_MESSAGE_INTERVAL only
ACKed. MAVLink over UDP on 127.0.0.1 only.
"""

from __future__ import annotations

import pytest

from gcs_tools.errors import Exit
from gcs_tools.link import C_CAST, Vehicle, decode_param_value, mavlink

from .ardupilot_peer import ArduCopterPeer
from .conftest import free_udp_port


@pytest.fixture
def copter():
    peer = ArduCopterPeer(free_udp_port()).start()
    yield peer
    peer.stop()


def _param_sets(peer, name: str) -> list:
    return [m for m in list(peer.received) if m.get_type() == "PARAM_SET"
            and m.param_id == name]


# -- parameters ------------------------------------------------------------------------------
def test_int32_set_on_a_c_cast_vehicle_reads_back(gcs, copter):
    r = gcs("param", "set", "RTL_ALT", "2000", "--url", copter.url)
    assert r.code == 0, r.err
    assert r.out.split()[:4] == ["RTL_ALT", "1500", "->", "2000"]
    assert copter.params["RTL_ALT"][1] == 2000
    (sent,) = _param_sets(copter, "RTL_ALT")
    assert sent.param_value == 2000.0 and sent.param_type == mavlink.MAV_PARAM_TYPE_INT32
    r = gcs("param", "get", "RTL_ALT", "SYSID_THISMAV", "FENCE_ENABLE", "--url", copter.url)
    assert r.code == 0, r.err
    assert r.out.split() == ["RTL_ALT", "2000", "INT32", "SYSID_THISMAV", "1", "INT16",
                             "FENCE_ENABLE", "0", "INT8"]
    r = gcs("param", "set", "ANGLE_MAX", "-4500", "--url", copter.url)  # negative INT16
    assert r.code == 0 and copter.params["ANGLE_MAX"][1] == -4500


def test_the_encoding_comes_from_the_capability_bits(copter):
    with Vehicle.connect(copter.url, timeout_s=5) as v:
        assert v.param_encoding() == C_CAST
        assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        assert v.dialect.name == "ArduPilot"


def test_a_value_the_c_cast_cannot_carry_is_never_written(gcs, copter):
    # 2**24 + 1 has no float32: a C-cast vehicle would get 16777216
    r = gcs("param", "set", "LOG_BITMASK", str(2 ** 24 + 1), "--url", copter.url)
    assert r.code == Exit.FAILED and "2**24" in r.err
    assert _param_sets(copter, "LOG_BITMASK") == []
    assert copter.params["LOG_BITMASK"][1] == 176126
    r = gcs("param", "set", "FENCE_ENABLE", "300", "--url", copter.url)  # INT8
    assert r.code == Exit.FAILED and "outside the range" in r.err
    assert _param_sets(copter, "FENCE_ENABLE") == []
    assert gcs("param", "set", "LOG_BITMASK", str(2 ** 24), "--url", copter.url).code == 0
    assert copter.params["LOG_BITMASK"][1] == 2 ** 24


def test_param_list_and_diff_against_an_ardupilot_defaults_file(gcs, copter, tmp_path):
    r = gcs("param", "list", "--json", "--url", copter.url)
    assert r.code == 0, r.err
    import json

    listed = json.loads(r.out)
    want = {name: value for name, (_t, value) in copter.params.items()}
    assert listed.keys() == want.keys()
    for name, value in want.items():
        assert listed[name] == pytest.approx(value, rel=1e-7), name
    # ArduPilot's own style: NAME VALUE, integers and floats as its tools write them
    defaults = tmp_path / "copter.parm"
    lines = ["# ArduCopter defaults"]
    for name, (_t, value) in copter.params.items():
        lines.append(f"{name} {value:g}" if isinstance(value, float) else f"{name} {value}")
    lines.append("RTL_ALT,1500.000000")  # Mission Planner's comma and six decimals
    defaults.write_text("\n".join(ln for ln in lines if not ln.startswith("RTL_ALT "))
                        + "\n")
    r = gcs("param", "diff", defaults, "--url", copter.url)
    assert r.code == 0, r.out + r.err
    assert r.err.startswith("0 differ")
    assert gcs("param", "set", "RTL_ALT", "2500", "--url", copter.url).code == 0
    r = gcs("param", "diff", defaults, "--url", copter.url)
    assert r.code == Exit.FAILED
    assert r.out.split()[:5] == ["RTL_ALT", "file", "1500", "vehicle", "2500"]


def test_param_value_decoding_bytewise_and_c_cast():
    mav = mavlink.MAVLink(None)
    msg = mav.param_value_encode(b"RTL_ALT", 1500.0, mavlink.MAV_PARAM_TYPE_INT32, 1, 0)
    msg.pack(mav)
    decoded = mavlink.MAVLink(None).decode(bytearray(msg.get_msgbuf()))
    assert decode_param_value(decoded, C_CAST) == 1500
    # the same float read bytewise is the integer with the float's bit pattern
    assert decode_param_value(decoded) == 1153138688
