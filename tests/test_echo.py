"""python -m hydroexo_control.echo against a real publisher process: fields printed equal the fields
published, --count / --once / --type, a missing topic times out with exit code 1, Ctrl-C and SIGTERM
end it cleanly; format_message gives YAML that parses back to the message's fields.
"""
from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest
import yaml

from hydroexo_control.echo import format_message
from ros_helpers import ros_env

pytestmark = pytest.mark.ros  # starts ROS 2 processes (make test-fast leaves these out)

TOPIC = "/hydroexo/valve_command"
TOKEN = f"echo-test-{os.getpid()}"  # header.frame_id of this run's publisher

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from hydroexo_msgs.msg import ValveCommand

token = sys.argv[1]
rclpy.init()
node = rclpy.create_node("test_echo_publisher")
pub = node.create_publisher(ValveCommand, "/hydroexo/valve_command", 10)
print("ready", flush=True)
k, stop_at = 0, time.monotonic() + 300.0  # s: never outlive a broken test run
try:
    while rclpy.ok() and time.monotonic() < stop_at:
        m = ValveCommand()
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = k, 1000 * k, token
        m.name = ["ankle", "knee", "hip"]
        m.u = [0.5 * k, -0.25 * k, 1.0 / 3.0]  # V
        m.saturated = [k % 2 == 0, False, True]
        m.sequence, m.safe_state = k, k % 3 == 0
        pub.publish(m)
        k += 1
        time.sleep(0.02)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
except Exception:
    if rclpy.ok():  # publish() fails once Ctrl-C has shut the context down: that is the normal end
        raise
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''


def expected_fields(k: int) -> dict:
    """What the publisher sent as its k-th message, as the YAML echo prints it."""
    return {"header": {"stamp": {"sec": k, "nanosec": 1000 * k}, "frame_id": TOKEN},
            "name": ["ankle", "knee", "hip"], "u": [0.5 * k, -0.25 * k, 1.0 / 3.0],
            "saturated": [k % 2 == 0, False, True], "sequence": k, "safe_state": k % 3 == 0}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return ros_env(tmp_path_factory.mktemp("echo"))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


class _Lines:
    """Lines of a child's stdout, readable with a timeout."""

    def __init__(self, stream):
        self.q: queue.Queue = queue.Queue()
        self.thread = threading.Thread(target=lambda: [self.q.put(x) for x in stream], daemon=True)
        self.thread.start()

    def wait_for(self, text: str, timeout: float) -> list[str]:
        seen, deadline = [], time.monotonic() + timeout
        while True:
            try:
                line = self.q.get(timeout=max(0.05, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no line {text!r} within {timeout} s; got {seen}") from None
            seen.append(line)
            if line.strip() == text:
                return seen


@pytest.fixture(scope="module")
def publisher(env, tmp_path_factory):
    script = tmp_path_factory.mktemp("pub") / "publisher.py"
    script.write_text(PUBLISHER)
    proc = subprocess.Popen([sys.executable, str(script), TOKEN], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        _Lines(proc.stdout).wait_for("ready", timeout=60)
        yield proc
    finally:
        _stop(proc)
        proc.stdout.close()
        proc.stderr.close()


def _echo(env, *args, timeout=90):
    return subprocess.run([sys.executable, "-m", "hydroexo_control.echo", *args], capture_output=True,
                          text=True, env=env, timeout=timeout)


def _messages(stdout: str) -> list[dict]:
    assert stdout.endswith("---\n")
    return [yaml.safe_load(block) for block in stdout.split("---\n")[:-1]]


def test_count_3_prints_the_published_fields(env, publisher):
    res = _echo(env, TOPIC, "--count", "3", "--timeout", "60")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    msgs = _messages(res.stdout)
    assert len(msgs) == 3
    for m in msgs:
        assert m == expected_fields(m["sequence"])
    seqs = [m["sequence"] for m in msgs]
    assert seqs == sorted(set(seqs))  # reliable, in order
    assert "u: [" in res.stdout and "0.3333333333333333" in res.stdout  # inline array, floats in repr


def test_once_with_explicit_type(env, publisher):
    res = _echo(env, TOPIC, "--once", "--type", "hydroexo_msgs/msg/ValveCommand")
    assert res.returncode == 0, res.stderr
    (m,) = _messages(res.stdout)
    assert m == expected_fields(m["sequence"])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_ends_cleanly(env, publisher, sig):
    proc = subprocess.Popen([sys.executable, "-m", "hydroexo_control.echo", TOPIC], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        _Lines(proc.stdout).wait_for("---", timeout=60)  # it is spinning and printing
        proc.send_signal(sig)
        code = proc.wait(timeout=30)
        err = proc.stderr.read()
        assert code == 0 and "Traceback" not in err, (code, err[-2000:])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()


def test_topic_that_never_appears_exits_1_after_the_timeout(env):
    topic = f"/hydroexo/never_published_{os.getpid()}"
    t0 = time.monotonic()
    res = _echo(env, topic, "--timeout", "1.5")
    elapsed = time.monotonic() - t0  # s
    assert res.returncode == 1
    assert res.stdout == ""
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert topic in res.stderr and "did not appear" in res.stderr and "1.5 s" in res.stderr
    assert elapsed >= 1.5  # it waited for the graph, then gave up


def test_unknown_type_exits_1(env):
    res = _echo(env, TOPIC, "--type", "no_such_pkg/msg/Nothing", "--count", "1")
    assert res.returncode == 1
    assert "cannot import message type 'no_such_pkg/msg/Nothing'" in res.stderr
    assert "Traceback" not in res.stderr


def test_format_message_is_yaml_of_the_fields():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from hydroexo_msgs.msg import ControllerState

    d = DiagnosticArray()
    d.header.stamp.sec, d.header.frame_id = 12, ""
    d.status = [DiagnosticStatus(level=b"\x02", name="hydroexo: controller", message="it's fine",
                                 values=[KeyValue(key="rate_hz", value="999.8"), KeyValue(key="x", value="")]),
                DiagnosticStatus(name="plant")]
    text = format_message(d)
    assert yaml.safe_load(text) == {
        "header": {"stamp": {"sec": 12, "nanosec": 0}, "frame_id": ""},
        "status": [{"level": 2, "name": "hydroexo: controller", "message": "it's fine", "hardware_id": "",
                    "values": [{"key": "rate_hz", "value": "999.8"}, {"key": "x", "value": ""}]},
                   {"level": 0, "name": "plant", "message": "", "hardware_id": "", "values": []}]}
    assert text.splitlines()[2] == "    sec: 12"  # nested messages indented by 2 per level

    c = ControllerState()
    c.low_level, c.fault, c.saturation_count = "c3", True, 4
    c.tracking_error = [1e-05, -0.1, float("nan")]
    c.theta_q[16] = 2.5e9
    text = format_message(c)
    assert "tracking_error: [1.0e-05, -0.1, .nan]" in text.splitlines()
    y = yaml.safe_load(text)
    assert y["low_level"] == "c3" and y["fault"] is True and y["saturation_count"] == 4
    assert y["theta_q"] == [0.0] * 16 + [2.5e9] and y["tracking_error"][:2] == [1e-05, -0.1]
    assert list(y) == list(ControllerState.get_fields_and_field_types())  # declaration order
