"""Persistence of parameters and the mission, off the loop.

The tick only takes a snapshot (a dict of values, a tuple of frozen items) and queues it; a
writer thread turns it into a file with an atomic replace (fc.params.atomic_write_text), so
an fsync never stalls the fixed-rate loop and a crash at any moment leaves either the old
or the new file. Files (JSON) in the vehicle's data directory:

- ``params.json``: parameters that differ from their defaults,
- ``mission.json``: the mission items verbatim (NaN kept as JSON NaN),
- ``fence.json``, ``rally.json``: the geofence and rally items (mission types 1, 2), alike.

Every write gets a ticket (1, 2, ...) when queued; :attr:`Storage.saved` is the ticket of
the last write finished, in queue order. The parameter protocol holds a PARAM_SET's echo
until the write that holds the new value is on disk (fc/mavlink/params.py), so a client
that saw the echo can kill the vehicle at once and find the value after a restart.
"""

from __future__ import annotations

import dataclasses
import json
import queue
import threading
from pathlib import Path

from fc.mission import MissionItem
from fc.params import ParamStore, atomic_write_text

PARAMS_FILE = "params.json"
MISSION_FILE = "mission.json"
#: file of each mission store (the FlightController attribute names)
MISSION_FILES = {"mission": MISSION_FILE, "fence": "fence.json", "rally": "rally.json"}


def mission_to_json(items) -> str:
    return json.dumps({"format": "quadfc-mission-1",
                       "items": [dataclasses.asdict(it) for it in items]}, indent=1) + "\n"


def mission_from_json(text: str) -> list[MissionItem]:
    data = json.loads(text)
    return [MissionItem(**it) for it in data["items"]]


class Storage:
    """A data directory with a background writer."""

    def __init__(self, data_dir: str | Path):
        self.dir = Path(data_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in self.dir.glob(".*.tmp"):  # left by a save that was killed mid-write
            stale.unlink(missing_ok=True)
        self._queue: queue.Queue = queue.Queue()
        #: ticket of the last write queued (loop thread) and of the last one finished,
        #: written or failed (writer thread; an int, read without a lock)
        self.queued = 0
        self.saved = 0
        self._thread = threading.Thread(target=self._writer, name="quadfc-storage", daemon=True)
        self._thread.start()
        self.errors: list[str] = []

    @property
    def params_path(self) -> Path:
        return self.dir / PARAMS_FILE

    @property
    def mission_path(self) -> Path:
        return self.dir / MISSION_FILE

    def load_params(self, store: ParamStore) -> list[str]:
        """Apply saved parameters; returns the problems found (never raises on a bad file)."""
        if not self.params_path.exists():
            return []
        try:
            return store.load(self.params_path)
        except (ValueError, OSError) as exc:
            return [f"{self.params_path}: {exc}"]

    def load_mission(self, kind: str = "mission") -> tuple[list[MissionItem], str | None]:
        path = self.dir / MISSION_FILES[kind]
        if not path.exists():
            return [], None
        try:
            return mission_from_json(path.read_text()), None
        except (ValueError, TypeError, KeyError, OSError) as exc:
            return [], f"{path}: {exc}"

    def queue_params(self, store: ParamStore) -> int:
        """Snapshot the parameters now and write them in the background; the ticket."""
        snapshot = ParamStore(store.specs)
        for name, value in store.items():
            snapshot._values[name] = value  # a copy, already validated
        return self._put(self.params_path, snapshot.save)

    def queue_mission(self, items, kind: str = "mission") -> int:
        """Write a mission store (mission, fence or rally) in the background; the ticket."""
        text = mission_to_json(items)
        return self._put(self.dir / MISSION_FILES[kind],
                         lambda path: atomic_write_text(path, text))

    def _put(self, path: Path, write) -> int:
        self.queued += 1
        self._queue.put((path, write, self.queued))
        return self.queued

    def _writer(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            path, write, ticket = job
            try:
                write(path)
            except OSError as exc:  # disk full, permissions: report, keep flying
                self.errors.append(f"{path}: {exc}")
            self.saved = ticket

    def close(self) -> None:
        """Finish pending writes."""
        self._queue.put(None)
        self._thread.join(timeout=10)
