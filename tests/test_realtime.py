"""Linux real-time settings (hydroexo_control/realtime.py) and how the launcher applies them."""
import json
import os
import subprocess
import sys

import pytest

from hydroexo_control.realtime import CpuWakeupLatency, set_fifo_priority, wakeup_lateness
from ros_helpers import ROOT, ros_env

pytestmark = pytest.mark.ros  # starts ROS 2 processes (make test-fast leaves these out)

ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0


def test_bad_settings_are_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError):
        CpuWakeupLatency(-1)
    with pytest.raises(ValueError):
        set_fifo_priority(0)
    r = subprocess.run([sys.executable, "-m", "hydroexo_control.bringup", "--out", str(tmp_path / "run"),
                        "--rt-priority", "120"], env=ros_env(tmp_path), cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "--rt-priority must be in [1, 99]" in r.stderr


def test_the_wakeup_probe_counts_every_period():
    res = wakeup_lateness(0.2, 1e-3)
    assert res["wakeups"] == 200
    assert 0.0 <= res["late_ms_p50"] <= res["late_ms_p99"] <= res["late_ms_max"]
    assert res["over_5ms"] <= res["over_1ms"] <= res["wakeups"]


@pytest.mark.skipif(not ROOT_USER, reason="SCHED_FIFO and /dev/cpu_dma_latency need root")
def test_rt_priority_reaches_the_control_loop_processes_only(tmp_path):
    """In the one-process-per-node layout, the plant, intent and motion processes run their executor
    under SCHED_FIFO; the monitor's process keeps the normal policy; the settings are recorded."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hydroexo_control.bringup", "--out", str(out), "--quiet", "--no-record",
                        "--duration", "0.2", "--layout", "separate", "--rt-priority", "10",
                        "--cpu-wakeup-latency-us", "0"], env=ros_env(tmp_path), cwd=ROOT, capture_output=True,
                       text=True, timeout=150)
    assert r.returncode == 0, r.stdout + r.stderr
    logs = {p.stem: p.read_text() for p in (out / "logs").glob("*.log")}
    for name in ("hydroexo_plant", "hydroexo_intent", "hydroexo_motion"):
        assert "SCHED_FIFO priority 10" in logs[name], name
    assert "SCHED_FIFO" not in logs["hydroexo_monitor"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["realtime_settings"] == {"rt_priority": 10, "cpu_wakeup_latency_us": 0}
