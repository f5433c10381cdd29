"""Start the real emulator (`python -m fc`) as a child process for integration tests.

One helper for every test that needs a running vehicle (tests/integration,
tests/gcs_tools, tests/mavlink/test_clients.py), and one for an interactive client
(MAVProxy) driven through its console. Ports are picked free on 127.0.0.1 and
checked: a port something already listens on is refused, since two listeners on one UDP
port split the traffic. The child gets its own data and log directories, is waited for
until it prints its banner, and is stopped with SIGTERM (it then saves and closes its
files) or killed when it does not exit; its exit status and output are kept.
"""

from __future__ import annotations

import os
import queue
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_port_free(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise RuntimeError(f"UDP port {port} is busy; refusing to share it") from exc


class EmulatorProcess:
    """``python -m fc`` sending to ``ports`` on 127.0.0.1, with its own data directory.

    ``extra`` are more command-line arguments (``--controller lqr``, ``--lockstep`` ...).
    """

    def __init__(self, tmp_path: Path, ports: list[int] | None = None, speedup: float = 4.0,
                 extra: list[str] | tuple[str, ...] = (), start_timeout_s: float = 60.0):
        self.ports = ports or [free_udp_port()]
        for port in self.ports:
            assert_port_free(port)
        self.data_dir = Path(tmp_path) / "data"
        self.log_dir = Path(tmp_path) / "logs"
        args = [sys.executable, "-m", "fc", "--speedup", f"{speedup:g}", "--quiet",
                "--data-dir", str(self.data_dir), "--log-dir", str(self.log_dir)]
        for port in self.ports:
            args += ["--out", f"udp:127.0.0.1:{port}"]
        args += list(extra)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT)
        self.banner = self._read_banner(start_timeout_s)
        self.output = ""

    @property
    def port(self) -> int:
        return self.ports[0]

    @property
    def url(self) -> str:
        """pymavlink URL of the first output (what a ground station listens on)."""
        return f"udpin:127.0.0.1:{self.port}"

    def _read_banner(self, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        line = b""
        while time.monotonic() < deadline and not line.endswith(b"\n"):
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                chunk = os.read(self.proc.stdout.fileno(), 1)
                if not chunk:
                    break
                line += chunk
            elif self.proc.poll() is not None:
                break
        banner = line.decode(errors="replace").strip()
        if not banner.startswith("quadfc:"):
            self.proc.kill()
            rest = self.proc.communicate()[0].decode(errors="replace")
            raise RuntimeError(f"emulator did not start: {banner!r}\n{rest[-2000:]}")
        return banner

    def ulogs(self) -> list[Path]:
        return sorted(self.log_dir.glob("*.ulg"))

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        self.output = out.decode(errors="replace") if out else ""
        return self.proc.returncode


class ChildProcess:
    """An interactive program (MAVProxy) whose output lines a thread reads into a queue;
    :meth:`expect` waits for a pattern, :meth:`send` types a line."""

    def __init__(self, args: list[str], cwd: Path, stdin: bool = False):
        self.proc = subprocess.Popen(args, cwd=cwd, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self._t0 = time.monotonic()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def expect(self, pattern: str, timeout: float = 10.0) -> re.Match:
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while (left := end - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            self.seen.append(f"{time.monotonic() - self._t0:6.2f} {line}")
            if m := rx.search(line):
                return m
        raise AssertionError(f"{pattern!r} not seen in {timeout} s; last lines:\n"
                             + "\n".join(self.seen[-30:]))

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stop(self, quit_command: str | None = None, grace_s: float = 3.0,
             kill: bool = False) -> None:
        """Quit command, then SIGTERM (or SIGKILL with ``kill``: MAVProxy ignores TERM)."""
        if self.proc.poll() is None and quit_command is not None:
            try:
                self.send(quit_command)
                self.proc.wait(grace_s)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if self.proc.poll() is None and kill:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
