"""MAVLink 2 message signing: what a key changes, and what it does not.

With a key: signed commands are executed; unsigned, wrongly signed and replayed frames are
dropped silently and counted (the sender does not even become a client: it gets no
telemetry); the vehicle signs everything it sends with per-stream increasing timestamps.
Without a key: behaviour unchanged. Key files: created 0600 in a 0700 directory, refused
when others may read them, the same format on both sides.
"""

from __future__ import annotations

import os
import stat
import struct
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import signing as vsig
from gcs_tools import signing as gsig
from gcs_tools.__main__ import main as gcs_main

from .conftest import KEY, OTHER_KEY, Bench, arm_msg

M = mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def frames_from_vehicle(g, duration_s: float = 0.05) -> list[bytes]:
    """Raw MAVLink 2 frames the ground station got (without parsing); a datagram may hold
    several (the vehicle batches a tick's telemetry)."""
    out = []
    g.sock.settimeout(duration_s)
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        try:
            data = g.sock.recvfrom(65536)[0]
        except TimeoutError:
            break
        i = 0
        while i + 10 <= len(data) and data[i] == 0xFD:
            size = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 0x01 else 0)
            out.append(data[i:i + size])
            i += size
    return out


def acks(g, command: int = ARM) -> list:
    return [m for m in g.collect(0.05, "COMMAND_ACK") if m.command == command]


@pytest.fixture
def signed():
    b = Bench(key=KEY, gcs_key=KEY)
    yield b
    b.close()


def test_signed_command_accepted_and_everything_sent_is_signed(signed):
    b = signed
    b.gcs.send(arm_msg(b.gcs))  # param2..7 NaN, as MAVSDK
    b.pump(3)
    datagrams = frames_from_vehicle(b.gcs)
    assert datagrams and all(d[0] == 0xFD and d[2] & 0x01 for d in datagrams)
    msgs = [m for d in datagrams for m in b.gcs.mav.parse_buffer(d) or []]
    assert b.gcs.mav.signing.badsig_count == 0 and b.gcs.mav.signing.goodsig_count > 0
    ack = next(m for m in msgs if m.get_type() == "COMMAND_ACK")
    assert (ack.command, ack.result) == (ARM, M.MAV_RESULT_ACCEPTED)
    assert b.fc.calls == [("arm", True, False)]


def test_unsigned_and_wrongly_signed_frames_do_nothing(signed):
    b = signed
    b.fc.params.set("MIS_TAKEOFF_ALT", 2.5)
    unsigned = b.client(246, 190)
    wrong = b.client(247, 190, key=OTHER_KEY)
    for g in (unsigned, wrong):
        mav = g.mav
        for msg in (
                arm_msg(g),
                mav.command_int_encode(1, 1, 6, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0,
                                       10.0),
                mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 7.0, M.MAV_PARAM_TYPE_REAL32),
                mav.mission_count_encode(1, 1, 3, 0),
                mav.mission_clear_all_encode(1, 1, 0),
                mav.set_mode_encode(1, 1, 4 << 16 | 4 << 24),
                mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x9F8, 0, 0, -5, 0, 0, 0,
                                                         0, 0, 0, 0, 0),
                mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
                mav.param_request_list_encode(1, 1),
                mav.ping_encode(1, 2, 0, 0)):
            g.send(msg)
    b.pump(5)
    s = b.ep.stats
    assert (s.rx_unsigned, s.rx_bad_signature, s.rx_replay) == (10, 10, 0)
    assert b.fc.calls == [] and b.fc.gcs_heartbeats == [] and b.fc.setpoints == []
    assert b.fc.params.get("MIS_TAKEOFF_ALT") == 2.5
    # nothing to either of them: neither became a client (no replies, no telemetry)
    assert frames_from_vehicle(unsigned) == [] and frames_from_vehicle(wrong) == []
    assert [d.addr for d in b.ep.transport.dests.values()] == [("127.0.0.1", b.gcs.port)]
    # and the next valid command is answered at once (the same tick)
    b.gcs.drain()
    b.gcs.send(arm_msg(b.gcs))
    b.pump(1)
    assert [a.result for a in acks(b.gcs)] == [M.MAV_RESULT_ACCEPTED]


def _signed_frame(g, msg, timestamp: int, link_id: int = 0) -> bytes:
    g.mav.signing.timestamp = timestamp
    g.mav.signing.link_id = link_id
    data = msg.pack(g.mav)
    g.mav.seq = (g.mav.seq + 1) % 256
    return data


def test_replays_and_stale_timestamps_refused(signed):
    b = signed
    g = b.gcs
    now = vsig.timestamp_of(time.time())
    first = _signed_frame(g, arm_msg(g), now)
    g.send_raw(first)
    b.pump(2)
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]
    g.send_raw(first)  # the very same frame again: a replay
    g.send_raw(_signed_frame(g, arm_msg(g, 0.0), now - 5))  # older than the last: replay
    b.pump(2)
    assert acks(g) == [] and b.ep.stats.rx_replay == 2
    # a new stream (another link id) 2 minutes behind the vehicle's clock: refused;
    # 30 s behind: inside the spec's one-minute window, accepted
    g.send_raw(_signed_frame(g, arm_msg(g, 0.0), now - 120 * 100_000, link_id=7))
    b.pump(2)
    assert acks(g) == [] and b.ep.stats.rx_replay == 3
    g.send_raw(_signed_frame(g, arm_msg(g, 0.0), now - 30 * 100_000, link_id=8))
    b.pump(2)
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]
    assert b.fc.calls == [("arm", True, False), ("arm", False, False)]


def test_forged_frame_does_not_lock_out_a_stream(signed):
    """A frame with a far-future timestamp and a wrong signature must not advance the
    stream (pymavlink's own check_signature updates the timestamp before verifying)."""
    b = signed
    g = b.gcs
    forged = bytearray(_signed_frame(g, arm_msg(g, 0.0), vsig.timestamp_of(time.time()) +
                                     10**9))
    forged[-1] ^= 0xFF  # break the signature, keep CRC and timestamp
    g.send_raw(bytes(forged))
    b.pump(2)
    assert b.ep.stats.rx_bad_signature == 1
    g.send_raw(_signed_frame(g, arm_msg(g), vsig.timestamp_of(time.time())))
    b.pump(2)
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]


def test_unsigned_radio_status_passes_setup_signing_refused(signed):
    b = signed
    radio = b.client(51, 68)  # a telemetry radio injecting RADIO_STATUS, unsigned
    radio.send(radio.mav.radio_status_encode(200, 190, 100, 90, 80, 0, 0))
    b.pump(2)
    assert b.ep.stats.rx_unsigned == 0 and b.ep.stats.rx_msgs == 1
    # SETUP_SIGNING: signed with the right key or not, the key stays
    b.gcs.send(b.gcs.mav.setup_signing_encode(1, 1, list(OTHER_KEY), 0))
    b.client(250, 190).send(b.gcs.mav.setup_signing_encode(1, 1, [0] * 32, 0))
    b.pump(3)
    assert b.ep.signing.key == KEY
    texts = [m.text for m in b.gcs.collect(0.05, "STATUSTEXT")]
    assert any("SETUP_SIGNING refused" in t for t in texts)


def test_without_key_behaviour_is_unchanged():
    """No key on the vehicle: signed frames are accepted (unverified), nothing is signed."""
    b = Bench(key=None, gcs_key=KEY)
    try:
        b.gcs.send(arm_msg(b.gcs))
        b.pump(3)
        datagrams = frames_from_vehicle(b.gcs)
        assert datagrams and not any(d[2] & 0x01 for d in datagrams)
        assert b.fc.calls == [("arm", True, False)]
        assert b.ep.signing is None and b.ep.stats.rx_unsigned == 0
    finally:
        b.close()


def test_vehicle_timestamps_increase_and_follow_the_clock(signed):
    b = signed
    b.pump(400)  # 0.4 s of telemetry (~175 frames/s)
    stamps = []
    for d in frames_from_vehicle(b.gcs, 0.2):
        assert d[2] & 0x01
        plen = d[1]
        stamps.append(struct.unpack("<Q", d[10 + plen + 2 + 1:10 + plen + 2 + 7] + b"\0\0")[0])
    assert len(stamps) > 40 and all(b_ > a for a, b_ in zip(stamps, stamps[1:], strict=False))
    assert abs(stamps[-1] - vsig.timestamp_of(time.time())) < 5 * 100_000  # within 5 s


def test_signature_matches_the_spec():
    """Our frame() against pymavlink's encoder for the same message, key and timestamp."""
    key = KEY
    mav = mavlink.MAVLink(None, 1, 1)
    sign_state = mav.signing
    sign_state.secret_key, sign_state.sign_outgoing, sign_state.link_id = key, True, 3
    ts = 123456789
    sign_state.timestamp = ts
    ref = mav.heartbeat_encode(2, 12, 1, 0, 3).pack(mav)

    class FixedClock(vsig.Signing):
        def next_timestamp(self):
            return ts

    from fc.mavlink.codec import frame

    payload = ref[10:10 + ref[1]]
    ours = frame(0, M.MAVLink_heartbeat_message.crc_extra, payload, ref[4], 1, 1,
                 FixedClock(key), link_id=3)
    assert ours == ref
    then = vsig.Signing(key, clock=lambda: vsig.EPOCH_2015_S + ts / 1e5)
    assert then.check(ours, 1, 1) == vsig.OK
    assert vsig.Signing(key).check(ours, 1, 1) == vsig.REPLAY  # 2015: over a minute old


# -- key files ---------------------------------------------------------------------------
def test_signing_setup_writes_a_private_key_file(tmp_path, capsys):
    path = tmp_path / "cfg" / "quadfc" / "signing.key"
    assert gcs_main(["signing", "setup", "--key-file", str(path)]) == 0
    out = capsys.readouterr().out
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert stat.S_IMODE(path.parent.parent.stat().st_mode) == 0o700
    key = gsig.load_key_file(path)
    assert vsig.load_key_file(path) == key and len(key) == 32  # one format, both sides
    assert vsig.fingerprint(key) in out and f"--signing-key-file {path}" in out
    # no silent replacement: a new key would lock out whoever uses the old one
    assert gcs_main(["signing", "setup", "--key-file", str(path)]) == 2
    assert gsig.load_key_file(path) == key
    assert gcs_main(["signing", "setup", "--key-file", str(path), "--force",
                     "--passphrase", "correct horse battery"]) == 0
    assert gsig.load_key_file(path) == gsig.key_from_passphrase("correct horse battery") == \
        vsig.key_from_passphrase("correct horse battery")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert gcs_main(["signing", "show", "--key-file", str(path)]) == 0
    assert "0600" in capsys.readouterr().out


def test_key_files_readable_by_others_or_malformed_are_refused(tmp_path):
    path = tmp_path / "k"
    path.write_text(KEY.hex() + "\n")
    os.chmod(path, 0o644)
    with pytest.raises(PermissionError, match="chmod 600"):
        vsig.load_key_file(path)
    with pytest.raises(gsig.KeyFileError, match="chmod 600"):
        gsig.load_key_file(path)
    os.chmod(path, 0o600)
    assert vsig.load_key_file(path) == gsig.load_key_file(path) == KEY
    for text in ("", "# only a comment\n", "abcd\n", "zz" * 32 + "\n"):
        path.write_text(text)
        with pytest.raises(ValueError):
            vsig.load_key_file(path)
        with pytest.raises(gsig.KeyFileError):
            gsig.load_key_file(path)


# -- end to end: python -m fc --signing-key-file, the ground tools, an unsigned client ----
def test_emulator_with_a_key_file(tmp_path, capsys):
    from tests.gcs_tools.conftest import start_emulator

    key_file = tmp_path / "keys" / "signing.key"
    assert gcs_main(["signing", "setup", "--key-file", str(key_file)]) == 0
    emu = start_emulator(tmp_path / "emu", "--signing-key-file", str(key_file))
    try:
        key = gsig.load_key_file(key_file)
        assert f"MAVLink signing on (key {gsig.fingerprint(key)})" in emu.banner
        capsys.readouterr()
        code = gcs_main(["param", "get", "MIS_TAKEOFF_ALT", "--url", emu.url,
                         "--signing-key-file", str(key_file)])
        assert code == 0, capsys.readouterr()
        assert "MIS_TAKEOFF_ALT" in capsys.readouterr().out
        # without the key: the vehicle's frames are signed, ours are not -> nothing works
        code = gcs_main(["param", "set", "MIS_TAKEOFF_ALT", "7", "--url", emu.url,
                         "--timeout", "3"])
        err = capsys.readouterr().err
        assert code == 3, err
        assert "the vehicle signs its frames" in err and "no PARAM_VALUE" in err
        code = gcs_main(["param", "get", "MIS_TAKEOFF_ALT", "--url", emu.url,
                         "--signing-key-file", str(key_file)])
        assert code == 0 and "7" not in capsys.readouterr().out.split()[-1]
    finally:
        assert emu.stop() == 0


def test_emulator_refuses_a_key_file_others_can_read(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o640)
    r = subprocess.run([sys.executable, "-m", "fc", "--signing-key-file", str(key_file),
                        "--data-dir", str(tmp_path / "d"), "--duration", "0.1", "--quiet",
                        "--out", "udp:127.0.0.1:9"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "chmod 600" in r.stderr


MAVPROXY = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


def test_mavproxy_signing_key_passphrase(tmp_path, capsys):
    """MAVProxy 1.8.75: `signing key PASSPHRASE` (key = SHA-256 of it) talks to a vehicle
    started with the key file `signing setup --passphrase` wrote; unsigned, it cannot."""
    from tests.emulator_process import ChildProcess
    from tests.emulator_process import free_udp_port as free_port

    passphrase = "quadfc test passphrase"  # MAVProxy takes one word: spaces become args
    word = passphrase.replace(" ", "-")
    key_file = tmp_path / "signing.key"
    assert gcs_main(["signing", "setup", "--key-file", str(key_file), "--passphrase",
                     word]) == 0
    port = free_port()
    emu = ChildProcess([sys.executable, "-m", "fc", "--out", f"udp:127.0.0.1:{port}",
                   "--data-dir", str(tmp_path / "data"), "--duration", "600", "--quiet",
                   "--speedup", "2", "--signing-key-file", str(key_file)], cwd=os.getcwd())
    emu.expect(r"quadfc: .*MAVLink signing on", timeout=30)
    mp = ChildProcess([MAVPROXY, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}",
                  "--default-modules=signing,cmdlong,arm,param,wp"], cwd=tmp_path, stdin=True)
    try:
        mp.expect(r"online system 1", timeout=15)  # unsigned pymavlink accepts signed frames
        mp.send("arm throttle")
        with pytest.raises(AssertionError):
            mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", timeout=2.5)  # dropped unsigned
        mp.send(f"signing key {word}")
        mp.expect(r"Setup signing key")
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", timeout=5)
        mp.send("signing setup another-passphrase")  # SETUP_SIGNING over the link: refused
        mp.expect(r"SETUP_SIGNING refused", timeout=5)
    finally:
        mp.stop(quit_command="exit", grace_s=1.0, kill=True)
        emu.stop()
