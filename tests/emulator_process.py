"""Start the real emulator (`python -m fc`) as a child process for integration tests.

Ports are picked free on 127.0.0.1 (and checked: a port something already listens on is
refused, since two listeners on one UDP port split the traffic); the child is stopped with
SIGTERM and its exit status and output kept for the test to check.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_port_free(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise RuntimeError(f"UDP port {port} is busy; refusing to share it") from exc


class EmulatorProcess:
    """``python -m fc`` sending to ``ports`` on 127.0.0.1, with its own data directory."""

    def __init__(self, tmp_path: Path, ports: list[int], speedup: float = 4.0,
                 extra: list[str] | None = None):
        for port in ports:
            assert_port_free(port)
        self.ports = ports
        self.data_dir = tmp_path / "data"
        self.log_dir = tmp_path / "logs"
        args = [sys.executable, "-m", "fc", "--speedup", str(speedup), "--data-dir",
                str(self.data_dir), "--log-dir", str(self.log_dir)]
        for port in ports:
            args += ["--out", f"udp:127.0.0.1:{port}"]
        args += extra or []
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.banner = self.proc.stdout.readline().strip()
        if not self.banner.startswith("quadfc:"):
            self.proc.kill()
            raise RuntimeError(f"emulator did not start: {self.banner}\n{self.proc.stdout.read()}")
        self.output = ""

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.output, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.output, _ = self.proc.communicate()
        return self.proc.returncode
