"""Mission storage: the items exactly as the ground sent them, and which one is current.

The MAVLink mission protocol (fc/mavlink/mission.py) fills a :class:`MissionStore` only
when an upload completes, in one assignment, so a failed or abandoned upload leaves the
previous mission in force. Execution (fc/navigator.py) reads the items; it never edits
them, so a download returns what was uploaded, NaN parameters included.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

MAX_ITEMS = 2000  # ArduCopter SITL holds 650; clients expect >= 1000


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, verbatim (x, y: int lat/lon 1e7 or local 1e4 m; z: float)."""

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


class MissionStore:
    """The mission in force. Replaced whole; never partially written."""

    def __init__(self) -> None:
        self.items: tuple[MissionItem, ...] = ()
        self.current_seq: int = 0
        self.version: int = 0  # bumped on every replace/clear, so executors notice
        self.listeners: list = []  # called with the new items after each replace (persistence)

    def __len__(self) -> int:
        return len(self.items)

    def replace(self, items) -> None:
        items = tuple(replace(it, seq=i) if it.seq != i else it for i, it in enumerate(items))
        if len(items) > MAX_ITEMS:
            raise ValueError(f"mission has {len(items)} items, at most {MAX_ITEMS} fit")
        self.items = items
        self.current_seq = 0
        self.version += 1
        for fn in self.listeners:
            fn(items)

    def clear(self) -> None:
        self.replace(())

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current_seq = seq
        return True
