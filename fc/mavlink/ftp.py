"""MAVLink FTP (FILE_TRANSFER_PROTOCOL, mavlink.io/en/services/ftp.html), read-only.

The payload of every message is one FTP packet: a 12-byte header (seq, session, opcode,
size, req_opcode, burst_complete, padding, offset) and up to 239 bytes of data; each reply
carries ``seq + 1`` and the request's opcode. What is served (fc/mavlink/files.py):
``/`` lists the directories ``log`` (the ULog files, the one being written left out) and
``params`` (the saved parameters, mission, fence and rally points, JSON).

- ListDirectory: entries ``F<name>\\t<size>\\0`` / ``D<name>\\0`` from entry ``offset``, as
  many as fit; past the last entry NAK EOF.
- OpenFileRO: a session (``MAX_SESSIONS`` at once) and the file size; ReadFile at any
  offset (NAK EOF past the end); BurstReadFile streams the file from ``offset`` in
  239-byte ACKs, ``BURST_PER_TICK`` a tick, the last one (end of file) with
  burst_complete = 1; a new request on the session replaces the burst in progress.
- CalcFileCRC32: PX4's crc32part (the CRC-32 polynomial, started at 0 and not inverted at
  the end, which MAVSDK's are_files_identical computes too); TerminateSession, ResetSessions.
- Every write (CreateFile, WriteFile, RemoveFile, CreateDirectory, RemoveDirectory,
  OpenFileWO, TruncateFile, Rename): NAK FileProtected. A path outside the exposed roots,
  with ``..``, or a file being written: NAK FileNotFound. ``@PARAM/param.pck`` (MAVProxy's
  parameter download) is not served, so MAVProxy falls back to PARAM_REQUEST_LIST at once.
- Unknown opcodes: NAK UnknownCommand. Replies (ACK/NAK) from the ground are ignored.

A lost reply is the client's to retry: every request is answered from the file again, the
same request twice gives the same answer (a re-sent ReadFile reads the same bytes).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from fc.mavlink.transport import Destination, Source

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, ofs
DATA_MAX = 251 - HEADER.size  # 239

# opcodes
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, \
    TRUNCATE, RENAME, CRC32, BURST = range(16)
ACK, NAK = 128, 129
WRITES = {CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME}
# NAK error codes
ERR_FAIL, ERR_INVALID_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS, ERR_EOF = 1, 3, 4, 5, 6
ERR_UNKNOWN_COMMAND, ERR_PROTECTED, ERR_NOT_FOUND = 7, 9, 10

MAX_SESSIONS = 4
#: burst ACKs per update (every receive tick: 1 kHz in real time -> 1.9 MB/s at most)
BURST_PER_TICK = 8


@dataclass
class _Session:
    file: object
    size: int
    dest: Destination
    sysid: int
    compid: int
    burst_ofs: int | None = None  # a burst in progress from here
    burst_seq: int = 0


def px4_crc32(data: bytes) -> int:
    """PX4's ``crc32part(data, len, 0)``: the raw table CRC-32 (init 0, no final XOR),
    which is zlib's CRC with both inversions undone."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


class FtpServer:
    def __init__(self, ep):
        self.ep = ep
        self.sessions: dict[int, _Session] = {}

    @property
    def sending(self) -> bool:
        return any(s.burst_ofs is not None for s in self.sessions.values())

    def _reply(self, src: Source, seq: int, session: int, opcode: int, req: int,
               data: bytes = b"", offset: int = 0, burst_complete: int = 0) -> None:
        packet = HEADER.pack((seq + 1) & 0xFFFF, session, opcode, len(data), req,
                             burst_complete, 0, offset) + data
        self.ep.send("FILE_TRANSFER_PROTOCOL", 0, src.sysid, src.compid,
                     packet.ljust(251, b"\0"), dest=src.dest)

    def _nak(self, src, seq, session, req, error: int, offset: int = 0,
             burst_complete: int = 0) -> None:
        self._reply(src, seq, session, NAK, req, bytes((error,)), offset, burst_complete)

    def handle(self, msg, src: Source) -> None:
        if msg.target_system not in (0, self.ep.sysid) or \
                msg.target_component not in (0, self.ep.compid):
            self.ep.stats.rx_ignored += 1
            return
        payload = bytes(msg.payload)
        seq, session, opcode, size, _req, _burst, _pad, offset = HEADER.unpack_from(payload)
        if opcode in (ACK, NAK):
            return  # a reply, not a request
        data = payload[HEADER.size:HEADER.size + min(size, DATA_MAX)]
        files = self.ep.files
        if opcode in WRITES:
            self._nak(src, seq, session, opcode, ERR_PROTECTED)
        elif opcode in (LIST, OPEN_RO, CRC32):
            path = data.split(b"\0", 1)[0].decode("utf-8", "replace")
            if files is None:
                self._nak(src, seq, session, opcode, ERR_NOT_FOUND)
            elif opcode == LIST:
                self._list(src, seq, session, path, offset)
            elif opcode == OPEN_RO:
                self._open(src, seq, session, path)
            else:
                self._crc(src, seq, session, path)
        elif opcode in (READ, BURST):
            s = self.sessions.get(session)
            if s is None:
                self._nak(src, seq, session, opcode, ERR_INVALID_SESSION)
            elif offset >= s.size:
                s.burst_ofs = None
                self._nak(src, seq, session, opcode, ERR_EOF, offset, int(opcode == BURST))
            elif opcode == READ:
                s.file.seek(offset)
                self._reply(src, seq, session, ACK, READ, s.file.read(min(size or DATA_MAX,
                                                                          DATA_MAX)), offset)
            else:
                s.dest, s.sysid, s.compid = src.dest, src.sysid, src.compid
                s.burst_ofs, s.burst_seq = offset, seq
        elif opcode == TERMINATE:
            s = self.sessions.pop(session, None)
            if s is None:
                self._nak(src, seq, session, opcode, ERR_INVALID_SESSION)
            else:
                s.file.close()
                self._reply(src, seq, session, ACK, opcode)
        elif opcode == RESET:
            for s in self.sessions.values():
                s.file.close()
            self.sessions.clear()
            self._reply(src, seq, session, ACK, opcode)
        elif opcode == NONE:
            self._reply(src, seq, session, ACK, opcode)
        else:
            self._nak(src, seq, session, opcode, ERR_UNKNOWN_COMMAND)

    def _list(self, src, seq, session, path, offset) -> None:
        entries = self.ep.files.listing(path)
        if entries is None:
            self._nak(src, seq, session, LIST, ERR_NOT_FOUND)
            return
        if offset >= len(entries):
            self._nak(src, seq, session, LIST, ERR_EOF)
            return
        out = b""
        for kind, name, size in entries[offset:]:
            entry = (f"F{name}\t{size}" if kind == "F" else f"D{name}").encode() + b"\0"
            if len(out) + len(entry) > DATA_MAX:
                break
            out += entry
        self._reply(src, seq, session, ACK, LIST, out, offset)

    def _open(self, src, seq, session, path) -> None:
        # a refusal echoes the request's session field (MAVProxy matches replies by it)
        where = self.ep.files.resolve(path)
        if where is None or where[1] is None:
            self._nak(src, seq, session, OPEN_RO, ERR_NOT_FOUND)
            return
        free = next((i for i in range(MAX_SESSIONS) if i not in self.sessions), None)
        if free is None:
            self._nak(src, seq, session, OPEN_RO, ERR_NO_SESSIONS)
            return
        try:
            f = open(where[1], "rb")  # noqa: SIM115 - closed by TERMINATE/RESET
            size = f.seek(0, 2)
        except OSError:
            self._nak(src, seq, session, OPEN_RO, ERR_FAIL)
            return
        self.sessions[free] = _Session(f, size, src.dest, src.sysid, src.compid)
        self._reply(src, seq, free, ACK, OPEN_RO, struct.pack("<I", min(size, 0xFFFFFFFF)))

    def _crc(self, src, seq, session, path) -> None:
        where = self.ep.files.resolve(path)
        if where is None or where[1] is None:
            self._nak(src, seq, session, CRC32, ERR_NOT_FOUND)
            return
        try:
            crc = px4_crc32(where[1].read_bytes())
        except OSError:
            self._nak(src, seq, session, CRC32, ERR_FAIL)
            return
        self._reply(src, seq, session, ACK, CRC32, struct.pack("<I", crc))

    def update(self) -> None:
        """The next ACKs of every burst in progress."""
        for number, s in self.sessions.items():
            if s.burst_ofs is None:
                continue
            src = Source(s.sysid, s.compid, s.dest, b"")
            for _ in range(BURST_PER_TICK):
                s.file.seek(s.burst_ofs)
                chunk = s.file.read(DATA_MAX)
                end = s.burst_ofs + len(chunk) >= s.size
                self._reply(src, s.burst_seq, number, ACK, BURST, chunk, s.burst_ofs, int(end))
                s.burst_seq = (s.burst_seq + 1) & 0xFFFF
                s.burst_ofs += len(chunk)
                if end or not chunk:
                    s.burst_ofs = None
                    break
