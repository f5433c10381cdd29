"""Log download (LOG_*) and MAVLink FTP over UDP with pymavlink: what is listed, byte-exact
downloads (also when a fifth of the answers is lost and re-requested), the file being
written never served, writes and escapes refused."""

from __future__ import annotations

import os
import random
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import ftp
from fc.mavlink.files import ExposedFiles

M = mavlink


@pytest.fixture
def files(tmp_path, vehicle):
    logs, data = tmp_path / "logs", tmp_path / "data"
    logs.mkdir()
    data.mkdir()
    rng = random.Random(5)
    contents = {}
    for i, size in enumerate((0, 1, 89, 90, 91, 5000, 40_123)):
        p = logs / f"2026-12-17_10-00-{i:02d}_vehicle1_{i:03d}.ulg"
        contents[p.name] = bytes(rng.randrange(256) for _ in range(size))
        p.write_bytes(contents[p.name])
    busy = logs / "2026-12-17_11-00-00_vehicle1_007.ulg"  # the flight in progress
    busy.write_bytes(b"ULog partial")
    (data / "params.json").write_text('{"format": "quadfc-params-2", "params": {}}\n')
    (data / "mission.json").write_text("{}\n")
    (tmp_path / "secret.txt").write_text("outside the roots")
    os.symlink(tmp_path / "secret.txt", data / "escape.json")  # a link out of its root
    exposed = ExposedFiles({"log": (logs, "*.ulg"), "params": (data, "*.json")},
                           busy=lambda: {busy})
    vehicle.loop.call(lambda: setattr(vehicle.ep, "files", exposed))
    return vehicle, contents, busy


# -- LOG_* -------------------------------------------------------------------------------
def entries(g):
    g.send(g.mav.log_request_list_encode(1, 1, 0, 0xFFFF))
    first = g.recv_match("LOG_ENTRY")
    got = [first]
    while len(got) < first.num_logs:
        got.append(g.recv_match("LOG_ENTRY"))
    return got


def download(g, log_id, size, drop=0.0, seed=1):
    """MAVSDK's way: ask for what is missing until every byte arrived; drop a fraction
    of the answers on purpose (the client side of a lossy link)."""
    rng = random.Random(seed)
    have: dict[int, bytes] = {}
    requests = 0
    while sum(map(len, have.values())) < size:
        missing = next(o for o in range(0, size, 90) if o not in have)
        g.send(g.mav.log_request_data_encode(1, 1, log_id, missing, size - missing))
        requests += 1
        while True:
            m = g.recv_match("LOG_DATA", timeout=0.3)
            if m is None:
                break
            if rng.random() < drop:
                continue
            have[m.ofs] = bytes(m.data[:m.count])
            if m.ofs + m.count >= size:
                break
        assert requests < 500
    return b"".join(have[o] for o in sorted(have)), requests


def test_log_list_leaves_out_the_log_being_written(files):
    v, contents, busy = files
    got = entries(v.gcs)
    names = sorted(contents)
    assert [e.id for e in got] == list(range(len(names)))
    assert [(e.num_logs, e.last_log_num) for e in got] == [(7, 6)] * 7
    assert [e.size for e in got] == [len(contents[n]) for n in names]
    assert all(e.time_utc > 1_600_000_000 for e in got)


@pytest.mark.parametrize("drop", [0.0, 0.2])
def test_log_download_is_byte_exact(files, drop):
    v, contents, _ = files
    names = sorted(contents)
    for log_id in (1, 3, 4, 6):
        data, requests = download(v.gcs, log_id, len(contents[names[log_id]]), drop, log_id)
        assert data == contents[names[log_id]]
        if drop and log_id == 6:
            assert requests > 1  # the losses were re-requested


def test_log_data_past_the_end_and_bad_ids(files):
    g = files[0].gcs
    g.send(g.mav.log_request_data_encode(1, 1, 5, 5000, 90))  # exactly at the end
    m = g.recv_match("LOG_DATA")
    assert (m.id, m.ofs, m.count) == (5, 5000, 0)
    g.send(g.mav.log_request_data_encode(1, 1, 7, 0, 90))  # the busy one has no id
    assert g.recv_match("LOG_DATA", timeout=0.5) is None
    g.send(g.mav.log_request_data_encode(1, 1, 6, 0, 0xFFFFFFFF))
    first = g.recv_match("LOG_DATA")
    g.send(g.mav.log_request_end_encode(1, 1))  # stops the rest
    time.sleep(0.2)
    g.drain()
    assert g.recv_match("LOG_DATA", timeout=0.3) is None and first.ofs == 0


def test_log_erase_keeps_the_log_being_written(files):
    v, contents, busy = files
    g = v.gcs
    g.send(g.mav.log_erase_encode(1, 1))
    assert "erased: 7" in g.recv_match("STATUSTEXT").text
    assert busy.exists()
    g.send(g.mav.log_request_list_encode(1, 1, 0, 0xFFFF))
    e = g.recv_match("LOG_ENTRY")
    assert (e.num_logs, e.size) == (0, 0)


# -- FTP ---------------------------------------------------------------------------------
class FtpClient:
    def __init__(self, g):
        self.g, self.seq = g, 0

    def send(self, opcode, data=b"", session=0, offset=0, size=None):
        self.seq = (self.seq + 1) & 0xFFFF
        packet = ftp.HEADER.pack(self.seq, session, opcode, len(data) if size is None else size,
                                 0, 0, 0, offset) + data
        self.g.send(self.g.mav.file_transfer_protocol_encode(0, 1, 1, packet.ljust(251, b"\0")))
        return self.seq

    def reply(self, timeout=1.0):
        m = self.g.recv_match("FILE_TRANSFER_PROTOCOL", timeout=timeout)
        if m is None:
            return None
        raw = bytes(m.payload)
        seq, session, opcode, size, req, burst, _pad, offset = ftp.HEADER.unpack_from(raw)
        return dict(seq=seq, session=session, opcode=opcode, req=req, burst=burst,
                    offset=offset, data=raw[ftp.HEADER.size:ftp.HEADER.size + size])

    def call(self, opcode, data=b"", **kw):
        seq = self.send(opcode, data, **kw)
        r = self.reply()
        assert r is not None and r["seq"] == (seq + 1) & 0xFFFF and r["req"] == opcode
        return r

    def listing(self, path):
        out, offset = [], 0
        while True:
            r = self.call(ftp.LIST, path.encode(), offset=offset)
            if r["opcode"] == ftp.NAK:
                assert r["data"][0] == ftp.ERR_EOF
                return out
            names = [e for e in r["data"].split(b"\0") if e]
            out += [e.decode() for e in names]
            offset += len(names)


def bitwise_crc32(data: bytes) -> int:
    """PX4's crc32part, bit by bit (reflected polynomial 0xEDB88320, init 0, no XOR out)."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_ftp_lists_the_roots_and_their_files(files):
    v, contents, busy = files
    c = FtpClient(v.gcs)
    assert c.listing("/") == ["Dlog", "Dparams"]
    logs = c.listing("/log")  # more entries than fit one reply: paged by offset
    assert logs == [f"F{n}\t{len(contents[n])}" for n in sorted(contents)]
    assert busy.name not in "".join(logs)
    assert sorted(c.listing("/params/")) == ["Fmission.json\t3", "Fparams.json\t44"]


def read_all(c, path, burst):
    r = c.call(ftp.OPEN_RO, path.encode())
    assert r["opcode"] == ftp.ACK
    session, size = r["session"], struct.unpack("<I", r["data"])[0]
    got = {}
    if burst:
        c.send(ftp.BURST, session=session, offset=0, size=ftp.DATA_MAX)
        while True:
            r = c.reply()
            if r["opcode"] == ftp.NAK:
                assert r["data"][0] == ftp.ERR_EOF and size == 0
                break
            got[r["offset"]] = r["data"]
            if r["burst"]:
                break
    else:
        offset = 0
        while True:
            r = c.call(ftp.READ, session=session, offset=offset, size=ftp.DATA_MAX)
            if r["opcode"] == ftp.NAK:
                assert r["data"][0] == ftp.ERR_EOF
                break
            got[offset] = r["data"]
            offset += len(r["data"])
    assert c.call(ftp.TERMINATE, session=session)["opcode"] == ftp.ACK
    return size, b"".join(got[o] for o in sorted(got))


@pytest.mark.parametrize("burst", [False, True])
def test_ftp_read_and_burst_read_byte_exact_with_crc(files, burst):
    v, contents, _ = files
    c = FtpClient(v.gcs)
    for name in sorted(contents)[2:]:
        size, data = read_all(c, f"/log/{name}", burst)
        assert size == len(contents[name]) and data == contents[name]
        r = c.call(ftp.CRC32, f"/log/{name}".encode())
        assert struct.unpack("<I", r["data"])[0] == bitwise_crc32(contents[name])


@pytest.mark.parametrize("path", ["/log/../secret.txt", "/params/escape.json", "/../x",
                                  "/log/./a.ulg", "@PARAM/param.pck", "/etc/passwd",
                                  "/log/2026-12-17_11-00-00_vehicle1_007.ulg", "/log/a/b",
                                  "/log//x.ulg"])
def test_ftp_paths_outside_escapes_and_the_busy_log_are_not_found(files, path):
    c = FtpClient(files[0].gcs)
    for opcode in (ftp.OPEN_RO, ftp.CRC32):
        r = c.call(opcode, path.encode())
        assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_NOT_FOUND), (opcode, path)


def test_ftp_writes_are_refused_and_change_nothing(files):
    v, contents, _ = files
    c = FtpClient(v.gcs)
    before = c.listing("/log")
    name = sorted(contents)[3]
    for opcode in (ftp.CREATE, ftp.WRITE, ftp.REMOVE, ftp.MKDIR, ftp.RMDIR, ftp.OPEN_WO,
                   ftp.TRUNCATE, ftp.RENAME):
        r = c.call(opcode, f"/log/{name}".encode())
        assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_PROTECTED)
    assert c.listing("/log") == before
    r = c.call(42)
    assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_UNKNOWN_COMMAND)


def test_ftp_sessions_are_limited_and_reset(files):
    v, contents, _ = files
    c = FtpClient(v.gcs)
    path = f"/log/{sorted(contents)[5]}".encode()
    for _ in range(ftp.MAX_SESSIONS):
        assert c.call(ftp.OPEN_RO, path)["opcode"] == ftp.ACK
    r = c.call(ftp.OPEN_RO, path)
    assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_NO_SESSIONS)
    assert c.call(ftp.RESET)["opcode"] == ftp.ACK
    r = c.call(ftp.READ, session=0, offset=0, size=10)
    assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_INVALID_SESSION)
    assert c.call(ftp.OPEN_RO, path)["opcode"] == ftp.ACK


def test_random_ftp_and_log_requests_never_break_the_server(files):
    """2000 random FTP packets (any opcode, session, size, offset, hostile paths) and LOG_*
    requests: every handler error would fail the fixture's teardown; a download still
    works afterwards."""
    v, contents, busy = files
    g = v.gcs
    rng = random.Random(9)
    paths = [b"/log/../../etc/passwd", b"/", b"/log", b"//", b"/params/escape.json",
             b"\xff\xfe", b"/log/" + sorted(contents)[5].encode(), b"@PARAM/param.pck", b""]
    for i in range(2000):
        if i % 10 == 9:
            kind = rng.randrange(3)
            if kind == 0:
                g.send(g.mav.log_request_data_encode(1, 1, rng.randrange(12),
                                                     rng.randrange(2**32), rng.randrange(2**32)))
            elif kind == 1:
                g.send(g.mav.log_request_list_encode(1, 1, rng.randrange(65536),
                                                     rng.randrange(65536)))
            else:
                g.send(g.mav.log_request_end_encode(1, 1))
            continue
        data = rng.choice(paths) if rng.random() < 0.7 else \
            bytes(rng.randrange(256) for _ in range(rng.randrange(240)))
        packet = ftp.HEADER.pack(rng.randrange(65536), rng.randrange(256),
                                 rng.choice([rng.randrange(256), 3, 4, 5, 14, 15, 1, 2]),
                                 rng.randrange(256), 0, 0, 0, rng.randrange(2**32)) + data
        g.send(g.mav.file_transfer_protocol_encode(0, 1, 1, packet[:251].ljust(251, b"\0")))
    time.sleep(0.5)
    g.drain()
    c = FtpClient(g)
    assert c.call(ftp.RESET)["opcode"] == ftp.ACK
    name = sorted(contents)[5]
    assert read_all(c, f"/log/{name}", burst=True)[1] == contents[name]
    assert busy.exists() and all((busy.parent / n).exists() for n in contents)
