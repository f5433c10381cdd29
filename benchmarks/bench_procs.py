"""Child processes and scratch directories of a benchmark run, cleaned up whatever happens.

Every child is started in its own session (so a Ctrl-C in the terminal reaches only the
benchmark, which then stops its children itself, in order) and registered here; on normal
exit, on an exception, on Ctrl-C and on SIGTERM each registered child still alive gets
SIGINT (the emulator's clean stop), then SIGTERM, then SIGKILL — by its own pid, never by
name. Scratch directories (the vehicles' --data-dir) are removed at the end.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_children: list[subprocess.Popen] = []
_dirs: list[Path] = []
REPO = Path(__file__).resolve().parent.parent


def scratch_dir(prefix: str = "quadfc-bench-") -> Path:
    d = Path(tempfile.mkdtemp(prefix=prefix))
    _dirs.append(d)
    return d


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def spawn(args: list[str], stdin=subprocess.DEVNULL, **kwargs) -> subprocess.Popen:
    """Start ``python args...`` (this interpreter), registered for cleanup."""
    proc = subprocess.Popen([sys.executable, *args], cwd=str(REPO), env=child_env(),
                            stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, **kwargs)
    _children.append(proc)
    return proc


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> tuple[str, str]:
    """Stop a child cleanly (SIGINT, then SIGTERM, then SIGKILL); return its output."""
    out = err = ""
    if proc.poll() is None:
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(sig)
            try:
                out, err = proc.communicate(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue
    else:
        with contextlib.suppress(ValueError, OSError):
            out, err = proc.communicate(timeout=1.0)
    with contextlib.suppress(ValueError):
        _children.remove(proc)
    return out or "", err or ""


def cleanup() -> None:
    for proc in list(_children):
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 3.0
    for proc in list(_children):
        left = max(0.1, deadline - time.monotonic())
        try:
            proc.wait(timeout=left)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=2.0)
    _children.clear()
    for d in _dirs:
        shutil.rmtree(d, ignore_errors=True)
    _dirs.clear()


def _on_sigterm(_signum, _frame):
    raise KeyboardInterrupt


def install() -> None:
    atexit.register(cleanup)
    signal.signal(signal.SIGTERM, _on_sigterm)
    # Ctrl-C even when started in the background of a script (where SIGINT is ignored)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def cpu_seconds(pid: int) -> float | None:
    """CPU time of every thread of ``pid`` [s]: /proc schedstat (ns), else stat (ticks)."""
    total = 0
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
                total += int(f.read().split()[0])
        return total / 1e9
    except (OSError, ValueError, IndexError):
        pass
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def machine_jiffies() -> tuple[int, int, int] | None:
    """(busy, total, n_cpus) jiffies of the whole machine from /proc/stat."""
    try:
        with open("/proc/stat") as f:
            lines = f.read().splitlines()
        v = [int(x) for x in lines[0].split()[1:]]
        n = sum(1 for ln in lines if ln.startswith("cpu") and ln[3:4].isdigit())
        idle = v[3] + (v[4] if len(v) > 4 else 0)
        return sum(v[:8]) - idle, sum(v[:8]), n
    except (OSError, ValueError, IndexError):
        return None
