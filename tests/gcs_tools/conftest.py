"""Fixtures: a real emulator process on 127.0.0.1, and a way to run the CLI in-process.

The emulator is started as a user would (``python -m fc --speedup 4 --out
udp:127.0.0.1:<port> --data-dir <tmp> --log-dir <tmp> --quiet``) on a port nobody holds;
the fixture waits for its banner line, and stops it with SIGTERM (the emulator closes its
ULog then) or kills it when it does not exit. Ground tools talk to it with
``--url udpin:127.0.0.1:<port>``: MAVLink over UDP only.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from gcs_tools.__main__ import main

ROOT = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nobody holds right now (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Emulator:
    proc: subprocess.Popen
    port: int
    data_dir: Path
    log_dir: Path
    banner: str

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.port}"

    def stop(self, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode

    def ulogs(self) -> list[Path]:
        return sorted(self.log_dir.glob("*.ulg"))


def start_emulator(tmp: Path, *extra: str, speedup: float = 4.0) -> Emulator:
    port = free_udp_port()
    data, logs = tmp / "data", tmp / "logs"
    data.mkdir(parents=True, exist_ok=True)
    logs.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "fc", "--speedup", f"{speedup:g}", "--out",
           f"udp:127.0.0.1:{port}", "--data-dir", str(data), "--log-dir", str(logs), "--quiet",
           *extra]
    stderr = open(tmp / "emulator.stderr", "wb")  # noqa: SIM115 - lives as long as the process
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=stderr,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    stderr.close()
    deadline = time.monotonic() + 60.0
    line = b""
    while time.monotonic() < deadline and not line.endswith(b"\n"):
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)
        if ready:
            chunk = os.read(proc.stdout.fileno(), 4096)
            if not chunk:
                break
            line += chunk
        elif proc.poll() is not None:
            break
    banner = line.decode(errors="replace").strip()
    if not banner.startswith("quadfc"):
        proc.kill()
        err = (tmp / "emulator.stderr").read_text(errors="replace")
        raise RuntimeError(f"emulator did not start: {banner!r}\n{err[-2000:]}")
    return Emulator(proc, port, data, logs, banner)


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
