"""Helpers for tests that start ROS 2 processes: own domain, loopback only, and cleanup by pid."""
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_ids = itertools.count()


def ros_env(tmp_path: Path) -> dict:
    """Environment for one test: a domain id of its own (per process and test), loopback discovery."""
    env = os.environ.copy()
    # HYDROEXO_TEST_DOMAINS=first:count keeps two test runs on one machine apart (default 100:100)
    first, count = (int(x) for x in os.environ.get("HYDROEXO_TEST_DOMAINS", "100:100").split(":"))
    if not (first >= 0 and count >= 1 and first + count - 1 <= 232):  # ROS 2's domain ids are 0..232
        raise ValueError(f"HYDROEXO_TEST_DOMAINS={first}:{count} leaves ROS 2's domain ids [0, 232]")
    env["ROS_DOMAIN_ID"] = str(first + (os.getpid() * 7 + next(_ids)) % count)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is not alive
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


class Procs:
    """Start processes, each in a process group of its own; on exit end every one still running
    (SIGINT to it, then SIGKILL to its whole group) and reap it. Killing only the launcher once left
    its node processes running: a whole graph stayed on the test's domain, and a later test given
    the same domain id found "another hydroexo graph" there (seen under load)."""

    STOP_S = 30.0  # for a launcher to stop its graph after SIGINT, under load

    def __init__(self):
        self.procs = []

    def start(self, args, env, **kw):
        p = subprocess.Popen([sys.executable, *args], env=env, cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True, **kw)
        self.procs.append(p)
        return p

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, self.STOP_S - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                pass
            try:  # whatever of its group is left (its children too), by its group id: ours
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


class LineWatcher:
    """Reads a process's text output in a thread; :meth:`wait_for` blocks until a line contains a
    text (what the process says it did), instead of sleeping a fixed time. ``text`` afterwards
    holds everything read."""

    def __init__(self, proc):
        import threading

        self.proc, self.lines = proc, []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, needle: str, timeout: float = 60.0) -> str:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                hit = next((line for line in self.lines if needle in line), None)
                if hit is not None:
                    return hit
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._thread.is_alive()):
                    raise AssertionError(f"no line with {needle!r} within {timeout:g} s; output:\n" + "".join(self.lines))
                self._cond.wait(min(left, 0.5))

    @property
    def text(self) -> str:
        self._thread.join(timeout=30)
        return "".join(self.lines)
