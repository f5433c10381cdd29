"""Fixtures: a real emulator process on 127.0.0.1, and a way to run the CLI in-process.

The emulator is started as a user would (``python -m fc --speedup 4 --out
udp:127.0.0.1:<port> --data-dir <tmp> --log-dir <tmp> --quiet``) on a port nobody holds;
the fixture waits for its banner line, and stops it with SIGTERM (the emulator closes its
ULog then) or kills it when it does not exit. Ground tools talk to it with
``--url udpin:127.0.0.1:<port>``: MAVLink over UDP only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from gcs_tools.__main__ import main
from tests.emulator_process import EmulatorProcess, free_udp_port  # noqa: F401 - for tests

#: the 20 m square at 5 m the mission tests fly (local NED about home)
SQUARE = """takeoff: 5
waypoints:
  - [20, 0, 5]
  - [20, 20, 5]
  - [0, 20, 5]
  - [0, 0, 5]
"""


def start_emulator(tmp: Path, *extra: str, speedup: float = 4.0) -> EmulatorProcess:
    return EmulatorProcess(tmp, speedup=speedup, extra=extra)


@pytest.fixture
def emulator(tmp_path):
    """A fresh emulator for one test."""
    emu = start_emulator(tmp_path / "emu")
    yield emu
    emu.stop()


@pytest.fixture(scope="module")
def shared_emulator(tmp_path_factory):
    """One emulator for the read-mostly tests of a module."""
    emu = start_emulator(tmp_path_factory.mktemp("shared"))
    yield emu
    emu.stop()


@dataclass
class Result:
    code: int
    out: str
    err: str
    seconds: float


@pytest.fixture
def gcs(capsys):
    """Run ``python -m gcs_tools ARGS`` in this process; returns code, stdout, stderr."""

    def run(*args: str) -> Result:
        capsys.readouterr()
        t0 = time.monotonic()
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse: --help, usage errors
            code = exc.code if isinstance(exc.code, int) else 2
        seconds = time.monotonic() - t0
        cap = capsys.readouterr()
        return Result(int(code), cap.out, cap.err, seconds)

    return run
