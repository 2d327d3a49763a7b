"""Shared fixtures: the project's model and gains (immutable, so one instance serves every test)."""
import pytest

from hydroexo_control.controllers import ControllerGains
from hydroexo_sim.model import ExoModel


@pytest.fixture(scope="session")
def model():
    return ExoModel.default()


@pytest.fixture(scope="session")
def gains():
    return ControllerGains.default()


# ------------------------------------------------------------------ no graph outlives its test
def _graph_processes() -> dict[int, str]:
    """Processes of ours that host hydroexo nodes or launchers: pid -> command line. With this
    process a child subreaper (below), a launcher's orphaned children are our children too."""
    import os

    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == os.getpid() and ("hydroexo_control.nodes" in cmd or "hydroexo_control.bringup" in cmd):
            out[int(d)] = cmd
    return out


def pytest_configure(config):
    import ctypes

    try:  # PR_SET_CHILD_SUBREAPER: orphans of processes we started are re-parented to us, not to init
        ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


@pytest.fixture(autouse=True)
def _no_graph_outlives_its_test(request):
    """A graph left running (a launcher killed by a timeout leaves its node processes) would sit on
    its domain id, and a later test given the same id found "another hydroexo graph" there (seen in
    a full run under load). After each ROS test, such processes are ended by pid and reaped."""
    if request.node.get_closest_marker("ros") is None:
        yield
        return
    before = set(_graph_processes())
    yield
    import os
    import signal
    import time

    left = {pid: cmd for pid, cmd in _graph_processes().items() if pid not in before}
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + 10
    for pid in left:
        while time.monotonic() < deadline:
            try:
                if os.waitpid(pid, os.WNOHANG) != (0, 0):
                    break
            except ChildProcessError:
                break
            time.sleep(0.05)
    if left:
        import warnings

        warnings.warn(f"{request.node.nodeid} left {len(left)} graph process(es) running; ended: "
                      + "; ".join(c[:80] for c in left.values()), stacklevel=1)
