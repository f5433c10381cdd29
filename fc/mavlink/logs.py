"""Log download with the LOG_* messages, serving the vehicle's ULog files (PX4's
mavlink_log_handler.cpp does the same for its SD card's logs).

    GCS  LOG_REQUEST_LIST(start, end)   vehicle  LOG_ENTRY(id, num_logs, last, time, size)...
    GCS  LOG_REQUEST_DATA(id, ofs, n)   vehicle  LOG_DATA(id, ofs, count <= 90, data) ...
    GCS  LOG_REQUEST_END                vehicle  (stops sending)
    GCS  LOG_ERASE                      vehicle  deletes every log not being written

Ids are 0-based indices into the log directory sorted by name (the names start with the
wall-clock time, so oldest first), as PX4's. The log of a flight in progress is not listed
(it is being written); it appears once the vehicle disarms. With no logs, one LOG_ENTRY
with ``num_logs`` 0 answers (PX4). A data request is answered in 90-byte LOG_DATA frames,
``DATA_PER_TICK`` a tick, from ``ofs`` to ``ofs + n`` or the end of the file; a request at
or beyond the end gets one LOG_DATA with ``count`` 0. The protocol has no acknowledgement:
a client that lost frames asks for the missing range again (MAVSDK's log_files does), and
a new request replaces the one in progress. Each request is served from a fresh read of
the file, so a lost answer costs nothing but the re-request.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.transport import Destination, Source

M = mavlink
LOG_ROOT = "log"
CHUNK = 90  # LOG_DATA.data
#: LOG_DATA frames per call of :meth:`LogProtocol.update` (every receive tick: 1 kHz in real
#: time -> 720 kB/s at most, a burst the client's 4 MB socket buffers take)
DATA_PER_TICK = 8


@dataclass
class _Transfer:
    dest: Destination
    sysid: int
    compid: int
    log_id: int
    file: object  # an open binary file
    ofs: int
    end: int


class LogProtocol:
    def __init__(self, ep):
        self.ep = ep
        self.transfer: _Transfer | None = None

    @property
    def files(self):
        return self.ep.files

    def _for_us(self, msg) -> bool:
        ok = msg.target_system in (0, self.ep.sysid) and msg.target_component in (0, self.ep.compid)
        if not ok:
            self.ep.stats.rx_ignored += 1
        return ok

    def _logs(self) -> list[Path]:
        return self.files.files(LOG_ROOT) if self.files is not None else []

    def handle_request_list(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        logs = self._logs()
        n = len(logs)
        if n == 0:
            self.ep.send("LOG_ENTRY", 0, 0, 0, 0, 0, dest=src.dest)
            return
        start, end = int(msg.start), min(int(msg.end), n - 1)
        for i in range(start, end + 1):
            st = logs[i].stat()
            self.ep.send("LOG_ENTRY", i, n, n - 1, int(st.st_mtime) & 0xFFFFFFFF,
                         min(st.st_size, 0xFFFFFFFF), dest=src.dest)

    def handle_request_data(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        self._stop()
        logs = self._logs()
        log_id, ofs, count = int(msg.id), int(msg.ofs), int(msg.count)
        if not 0 <= log_id < len(logs):
            self.ep.statustext(M.MAV_SEVERITY_WARNING, f"Log {log_id} not found", dest=src.dest)
            return
        try:
            f = open(logs[log_id], "rb")  # noqa: SIM115 - closed by _stop
            size = f.seek(0, 2)
        except OSError:
            self.ep.statustext(M.MAV_SEVERITY_WARNING, f"Log {log_id} unreadable", dest=src.dest)
            return
        if ofs >= size or count == 0:
            f.close()
            self.ep.send("LOG_DATA", log_id, ofs, 0, bytes(CHUNK), dest=src.dest)
            return
        self.transfer = _Transfer(src.dest, src.sysid, src.compid, log_id, f, ofs,
                                  min(size, ofs + count))

    def handle_request_end(self, msg, src: Source) -> None:
        if self._for_us(msg):
            self._stop()

    def handle_erase(self, msg, src: Source) -> None:
        if not self._for_us(msg):
            return
        self._stop()
        removed = 0
        for path in self._logs():
            try:
                path.unlink()
                removed += 1
            except OSError:
                pass
        self.ep.statustext(M.MAV_SEVERITY_INFO, f"Logs erased: {removed}", dest=src.dest)

    def _stop(self) -> None:
        if self.transfer is not None:
            self.transfer.file.close()
            self.transfer = None

    def update(self) -> None:
        """Send the next LOG_DATA frames of the transfer in progress."""
        t = self.transfer
        if t is None:
            return
        for _ in range(DATA_PER_TICK):
            n = min(CHUNK, t.end - t.ofs)
            t.file.seek(t.ofs)
            data = t.file.read(n)
            if not data:
                break
            self.ep.send("LOG_DATA", t.log_id, t.ofs, len(data), data.ljust(CHUNK, b"\0"),
                         dest=t.dest)
            t.ofs += len(data)
            if t.ofs >= t.end:
                break
        if t.ofs >= t.end:
            self._stop()
