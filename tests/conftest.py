"""Suite-wide teardown: no mavsdk_server outlives its test.

MAVSDK-Python starts a mavsdk_server child per ``System`` and stops it in ``System.__del__``.
When a test fails, the traceback pytest keeps holds the ``System`` alive, so its server
keeps running (printing "Sending message failed" once the emulator is gone) and its gRPC
threads can keep the pytest process from exiting: a failed test must not stall the run.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest


def _children_named(name: str) -> list[int]:
    me = str(os.getpid())
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        # pid (comm) state ppid ...: comm may hold spaces, so split after its ')'
        comm = stat[stat.index("(") + 1 : stat.rindex(")")]
        if comm == name and stat[stat.rindex(")") + 2 :].split()[1] == me:
            found.append(int(entry.name))
    return found


@pytest.fixture(autouse=True)
def _no_stray_mavsdk_server():
    yield
    if "mavsdk" not in sys.modules or not Path("/proc").is_dir():
        return
    for pid in _children_named("mavsdk_server"):
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
