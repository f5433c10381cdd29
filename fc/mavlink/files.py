"""The vehicle's files as the ground sees them: a few read-only directories, nothing else.

The LOG_* protocol (fc/mavlink/logs.py) serves the ULog files of ``/log``; MAVLink FTP
(fc/mavlink/ftp.py) lists and reads ``/log`` and ``/params`` (the data directory's saved
parameters, mission, fence and rally points). A path names one of the roots and a file in
it, nothing more: ``..``, ``.``, empty components, anything that resolves (symlinks
included) outside its root, and files the vehicle is writing right now (the ULog of the
flight in progress) are refused as not found. Nothing can be written.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class ExposedFiles:
    """Read-only roots: ``name -> (directory, glob pattern of the files shown)``."""

    roots: dict[str, tuple[Path, str]]
    #: the files being written now (never listed, opened or served)
    busy: Callable[[], set[Path]] = field(default=lambda: set())

    def _busy(self) -> set[Path]:
        return {Path(p).resolve() for p in self.busy()}

    def files(self, root: str) -> list[Path]:
        """The files of ``root`` shown to the ground, sorted by name; busy ones and links
        that lead out of the root left out."""
        directory, pattern = self.roots[root]
        if not directory.is_dir():
            return []
        inside, busy = directory.resolve(), self._busy()
        return sorted(p for p in directory.glob(pattern)
                      if p.is_file() and p.resolve() not in busy
                      and p.resolve().is_relative_to(inside))

    def resolve(self, path: str) -> tuple[str, Path | None] | None:
        """``"/log/x.ulg"`` -> ``("log", Path)``; ``"/log"`` -> ``("log", None)``;
        ``"/"`` -> ``("", None)``; None when it names nothing exposed."""
        parts = path.split("/")
        if parts and parts[0] == "":
            parts = parts[1:]
        if parts and parts[-1] == "":
            parts = parts[:-1]
        if not parts:
            return "", None
        if any(p in ("", ".", "..") or "\\" in p for p in parts) or parts[0] not in self.roots:
            return None
        if len(parts) == 1:
            return parts[0], None
        if len(parts) != 2:
            return None
        for candidate in self.files(parts[0]):
            if candidate.name == parts[1]:
                return parts[0], candidate
        return None

    def listing(self, path: str) -> list[tuple[str, str, int]] | None:
        """``[("D" | "F", name, size)]`` of a directory, None when it is not one."""
        where = self.resolve(path)
        if where is None or where[1] is not None:
            return None
        if where[0] == "":
            return [("D", name, 0) for name in self.roots]
        return [("F", p.name, p.stat().st_size) for p in self.files(where[0])]
