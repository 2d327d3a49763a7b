"""Faults: bad measurements, stale data, dying nodes, plant faults — each with its expected behaviour."""
import contextlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, MotionIntent, ValveCommand
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from hydroexo_control.ros import topics as T
from ros_helpers import ROOT, LineWatcher, Procs, alive, ros_env

pytestmark = pytest.mark.ros  # starts ROS 2 processes (make test-fast leaves these out)

Q0 = [-2.2, 0.3, -0.2]


class Harness:
    """An in-process node that plays a driver + intent and collects what the motion node answers."""

    def __init__(self, env, publish=True):
        """``publish``: play the driver and the intent (publishers on their topics); without it the
        harness only listens (a graph with a plant and an intent node of its own)."""
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("safety_harness", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.pubs = {t: self.node.create_publisher(c, t, T.QOS) for t, c in
                     ((T.JOINT_STATES, JointState), (T.ACTUATOR_STATE, ActuatorState), (T.WRENCH, WrenchStamped),
                      (T.MOTION_INTENT, MotionIntent))} if publish else {}
        self.commands, self.diag = {}, []
        self.answers: dict[int, int] = {}  # stamp -> how many commands answered it

        def on_command(m):
            ns = T.stamp_ns(m.header)
            self.commands[ns] = m
            self.answers[ns] = self.answers.get(ns, 0) + 1

        self.sub_cmd = self.node.create_subscription(ValveCommand, T.VALVE_COMMAND, on_command, T.QOS_RECORD)
        self.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, lambda m: self.diag.extend(m.status),
                                      T.QOS_RECORD)
        self.node.create_subscription(JointState, T.JOINT_STATES, lambda m: None, T.QOS)  # counts as a listener

    def matched(self) -> bool:
        """Discovery is complete both ways: the motion node reads every topic this harness publishes
        and this harness reads the motion node's commands (reliable QoS then delivers every sample)."""
        # joint states: our own listener matches at once, so wait for a second reader (the motion
        # node); counting ours as enough lost sample 0 under load (its joint states went unread)
        return (all(p.get_subscription_count() >= (2 if t == T.JOINT_STATES else 1) for t, p in self.pubs.items())
                and self.sub_cmd.get_publisher_count() >= 1)

    def spin_until(self, cond, timeout=30.0, what=None):
        """Spin until ``cond()``; after ``timeout`` s fail, saying ``what()`` (what was seen) if given."""
        t0 = time.monotonic()
        while not cond():
            self.ex.spin_once(timeout_sec=0.05)
            if time.monotonic() - t0 > timeout:
                raise AssertionError("condition not met in time" + (f"; {what()}" if what else ""))

    def diag_messages(self, node):
        return sorted({s.message for s in self.diag if s.name == node})

    def sample(self, k, q=Q0, p1=2e7, n_pos=3, stamp_ns=None, intent=True, wait=True, only=None):
        """Publish sample ``k`` (``only``: just these topics of it) and, with ``wait``, return the
        command that answers it."""
        ns = k * 1_000_000 if stamp_ns is None else stamp_ns
        st = T.to_stamp(ns)
        js = JointState(name=["ankle", "knee", "hip"][:n_pos], position=list(q)[:n_pos], velocity=[0.0] * n_pos,
                        effort=[0.0] * n_pos)
        js.header.stamp = st
        act = ActuatorState(name=["ankle", "knee", "hip"], p1=[p1] * 3, p2=[2e7] * 3, load_force=[0.0] * 3,
                            cylinder_displacement=[0.0] * 3)
        act.header.stamp = st
        wr = WrenchStamped()
        wr.header.stamp = st
        it = MotionIntent(x_m=[0.0] * 3, q_m=list(Q0), force_integral=[0.0] * 3, theta_f=[0.0] * 6, z1=[0.0] * 3)
        it.header.stamp = st
        for topic, msg in ((T.JOINT_STATES, js), (T.ACTUATOR_STATE, act), (T.WRENCH, wr), (T.MOTION_INTENT, it)):
            if (intent or topic != T.MOTION_INTENT) and (only is None or topic in only):
                self.pubs[topic].publish(msg)
        if not wait:
            return None
        self.spin_until(lambda: ns in self.commands)
        return self.commands[ns]

    def clear(self):
        cli = self.node.create_client(Trigger, "/hydroexo_motion/clear_fault")
        assert cli.wait_for_service(timeout_sec=20)
        fut = cli.call_async(Trigger.Request())
        self.spin_until(fut.done)
        return fut.result()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@contextlib.contextmanager
def _motion_node_and_harness(tmp_path, motion_params=None, autostart=True):
    """A motion node (Set1, C2, lockstep) and a Harness connected to it. Yields a namespace with
    ``h`` (the harness) and, once the block is left and the node stopped by SIGINT, ``motion``
    (its process) and ``out`` (its output)."""
    env = ros_env(tmp_path)
    params = tmp_path / "p.yaml"
    data = {"/**": {"ros__parameters": {"scenario": "set1", "high_level": "none", "low_level": "c2",
                                        # the harness plays the plant and the intent (ros/trust.py)
                                        "trusted_plant": "safety_harness", "trusted_intent": "safety_harness"}},
            "hydroexo_motion": {"ros__parameters": {"autostart": autostart} | (motion_params or {})}}
    params.write_text(yaml.safe_dump(data))
    run = SimpleNamespace()
    with Procs() as procs:
        run.motion = procs.start(["-m", "hydroexo_control.nodes.motion_node", "--ros-args", "--params-file",
                                  str(params)], env)
        run.h = Harness(env)
        try:
            if autostart:
                run.h.spin_until(run.h.matched)
            yield run
        finally:
            run.h.close()
        run.motion.send_signal(signal.SIGINT)
        run.out, _ = run.motion.communicate(timeout=20)


def test_bad_measurements_latch_the_safe_state_until_cleared(tmp_path):
    with _motion_node_and_harness(tmp_path) as run:
        h = run.h
        good = [h.sample(k) for k in range(5)]
        assert not any(c.safe_state for c in good)
        bad = h.sample(5, q=[np.nan, 0.3, -0.2])                   # NaN
        assert bad.safe_state and list(bad.u) == [0.0, 0.0, 0.0]
        held = [h.sample(k) for k in range(6, 9)]                  # good data, still latched
        assert all(c.safe_state and list(c.u) == [0.0] * 3 for c in held)
        h.spin_until(lambda: any(s.name == "hydroexo_motion" and s.level == b"\x02" and "not finite" in s.message
                                 for s in h.diag))
        assert "not finite" in h.clear().message
        assert not h.sample(9).safe_state                          # re-activated
        cases = [dict(p1=7e7), dict(n_pos=2), dict(q=[-2.2, -0.1, -0.2])]  # range, length, workspace
        k = 10
        for case in cases:
            assert not h.sample(k).safe_state
            assert h.sample(k + 1, **case).safe_state, case
            h.clear()
            k += 2
        # a sample stamped before the newest one is rejected, not answered and not latched: the
        # next sample is answered for real (it used to latch the node for good)
        assert not h.sample(k).safe_state
        first_answer = h.commands[1_000_000]  # sample 1 was answered long ago
        h.sample(k + 1, stamp_ns=1_000_000, wait=False)
        assert not h.sample(k + 1).safe_state
        assert h.commands[1_000_000] is first_answer  # the late copy got no second answer
    assert max(h.answers.values()) == 1  # every sample answered exactly once
    assert run.motion.returncode == 0, run.out  # the node never died
    assert run.out.count("FAULT") == 4, run.out  # each fault logged once (no flood), 1 + 3 cases
    assert "Traceback" not in run.out


def test_after_a_short_outage_the_controller_resumes_and_after_a_long_one_it_restarts(tmp_path):
    """A missing intent puts the motion node in the safe state; each sample is answered once, so
    the sample that ends the outage is answered safe and the next one for real. Back within
    stale_reset_after_s, the controller goes on where it stopped; after a longer outage it
    restarts from the measured state (bumpless, estimates kept); after clear_fault it is reset.
    Restarts and resets are counted as activations in its diagnostics."""

    def activations_reach(h, n):  # the motion node's diagnostics, every 0.5 s
        def seen():
            vals = [{kv.key: kv.value for kv in st.values} for st in h.diag if st.name == "hydroexo_motion"]
            return bool(vals) and vals[-1].get("activations") == str(n)
        h.spin_until(seen, 10)

    with _motion_node_and_harness(tmp_path, {"lockstep_intent_timeout_s": 0.05, "stale_reset_after_s": 2.0}) as run:
        h = run.h
        assert not any(h.sample(k).safe_state for k in range(5))
        activations_reach(h, 1)                              # the first sample activated it
        assert h.sample(5, intent=False).safe_state          # no intent: safe after 50 ms
        assert h.sample(6).safe_state                        # answered at once, still latched; data are back
        assert not h.sample(7).safe_state                    # resumed where it stopped
        assert h.sample(8, intent=False).safe_state
        t0 = time.monotonic()
        h.spin_until(lambda: time.monotonic() - t0 > 2.5)
        assert h.sample(9).safe_state
        assert not h.sample(10).safe_state                   # back after 2.5 s: restarted
        activations_reach(h, 2)                              # the short outage did not restart it
        assert h.sample(11, intent=False).safe_state
        h.clear()
        assert not h.sample(12).safe_state                   # cleared: reset, whatever the outage
        activations_reach(h, 3)
    assert run.motion.returncode == 0, run.out
    resumes = [line for line in run.out.splitlines() if "data resumed after" in line]
    assert len(resumes) == 2, run.out
    assert "controller resumed where it stopped" in resumes[0], resumes
    assert "controller restarted from the measured state" in resumes[1], resumes
    assert max(h.answers.values()) == 1  # every sample answered exactly once

def test_stale_intent_makes_the_motion_node_command_zero_flow(tmp_path):
    """A relay stops forwarding the motion intent at t = 0.3 s; the lockstep graph goes on with safe commands."""
    env = ros_env(tmp_path)
    params = tmp_path / "p.yaml"
    params.write_text(yaml.safe_dump({
        # the relay forwards the intent: it is the intent's publisher here (ros/trust.py)
        "/**": {"ros__parameters": {"scenario": "set3", "duration_s": 0.6, "trusted_intent": "fault_relay"}},
        "hydroexo_plant": {"ros__parameters": {"min_subscribers": 3}},
        "hydroexo_intent": {"ros__parameters": {"autostart": True}},
        # 2 s: only a stall of the intent path longer than that before 0.3 s would read as stale
        "hydroexo_motion": {"ros__parameters": {"lockstep_intent_timeout_s": 2.0, "autostart": True}}}))
    with Procs() as procs:
        args = ["--ros-args", "--params-file", str(params)]
        h = Harness(env, publish=False)
        try:
            procs.start(["-m", "hydroexo_control.nodes.intent_node", *args, "-r",
                         "/hydroexo/motion_intent:=/relay/motion_intent"], env)
            relay = LineWatcher(procs.start([str(ROOT / "tests" / "relay_node.py"), "/relay/motion_intent",
                                             "/hydroexo/motion_intent", "300000000"], env))
            motion = procs.start(["-m", "hydroexo_control.nodes.motion_node", *args], env)
            # the harness must hear the motion node before the (fast) run starts: its reader has
            # matched the motion node's writer, and the relay has matched the intent and the motion node
            h.spin_until(lambda: h.sub_cmd.get_publisher_count() >= 1, 60)
            relay.wait_for("relay matched")
            plant = procs.start(["-m", "hydroexo_control.nodes.plant_node", *args], env)
            h.spin_until(lambda: plant.poll() is not None, 120)  # collect while it runs
            h.spin_until(lambda: any(s.name == "hydroexo_motion" and "stale" in s.message for s in h.diag), 10,
                         what=lambda: f"motion diagnostics: {h.diag_messages('hydroexo_motion')}")
            h.spin_until(lambda: len(h.commands) >= 601, 10)  # the last answers may still be on their way
        finally:
            h.close()
        motion.send_signal(signal.SIGINT)
        out, _ = motion.communicate(timeout=20)
    cmds = h.commands
    assert plant.returncode == 0 and len(cmds) == 601  # every sample answered, the run completed
    before = [c for ns, c in cmds.items() if ns < 300_000_000]
    after = [c for ns, c in cmds.items() if ns > 300_000_000]
    assert not any(c.safe_state for c in before)
    assert after and all(c.safe_state and list(c.u) == [0.0] * 3 for c in after)
    assert out.count("FAULT") == 1 and "motion intent stale" in out


def test_realtime_plant_closes_the_valves_when_commands_stop(tmp_path):
    """A fake controller answers for 0.3 s, then stops: the realtime plant applies 0 V and reports it."""
    env = ros_env(tmp_path)
    params = tmp_path / "p.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"scenario": "set3", "duration_s": 1.0,
                                                                   "mode": "realtime",
                                                                   "trusted_motion": "safety_harness"}},
                                      # 50 ms: a late answer of this Python test harness in the first
                                      # 0.3 s must not count; the stop at 0.3 s must
                                      "hydroexo_plant": {"ros__parameters": {"min_subscribers": 2,
                                                                             "stale_command_s": 0.05}}}))
    with Procs() as procs:
        h = Harness(env)
        pub = h.node.create_publisher(ValveCommand, T.VALVE_COMMAND, T.QOS)
        answered = []

        def answer(m):
            if len(answered) < 300:
                cmd = ValveCommand(name=["ankle", "knee", "hip"], u=[0.0] * 3, saturated=[False] * 3)
                cmd.header = m.header
                pub.publish(cmd)
                answered.append(1)

        h.node.create_subscription(JointState, T.JOINT_STATES, answer, T.QOS)
        try:
            plant = procs.start(["-m", "hydroexo_control.nodes.plant_node", "--ros-args", "--params-file", str(params)], env)
            h.spin_until(lambda: plant.poll() is not None, 60)
            h.spin_until(lambda: any(s.name == "hydroexo_plant" and any(kv.key == "final" and kv.value == "True"
                                                                        for kv in s.values) for s in h.diag), 10)
        finally:
            h.close()
        out, _ = plant.communicate(timeout=20)
    assert plant.returncode in (0, 4), out
    assert "valve command stale" in out
    assert out.rfind("valve command stale") > out.rfind("valve commands resumed")  # stale to the end
    final = [s for s in h.diag if s.name == "hydroexo_plant" and any(kv.key == "final" and kv.value == "True"
                                                                     for kv in s.values)]
    stale = {kv.key: kv.value for kv in final[-1].values}["stale_ticks"]
    assert int(stale) > 100


def _bringup(tmp_path, args, env, quiet=True):
    out = tmp_path / "run"
    return out, [sys.executable, "-m", "hydroexo_control.bringup", "--out", str(out), *(["--quiet"] if quiet else []),
                 *args]


def _published(log_text: str, what: str) -> int:
    import re

    m = re.search(rf"published (\d+) {what}", log_text)
    assert m, log_text[-2000:]
    return int(m.group(1))


@pytest.mark.parametrize("victim", ["hydroexo_motion", "hydroexo_monitor"])
def test_a_killed_node_stops_the_graph_and_the_bag_keeps_what_was_recorded(tmp_path, victim):
    from hydroexo_control.bag import bag_info

    env = ros_env(tmp_path)
    out, cmd = _bringup(tmp_path, ["--scenario", "set3", "--duration", "60", "--layout", "separate"], env,
                        quiet=False)
    with Procs() as procs:
        p = procs.start(cmd[1:], env)
        watch = LineWatcher(p)
        watch.wait_for("nodes up")  # the launcher saw every node start
        watch.wait_for("[monitor] t =")  # samples flow: the monitor has seen some
        pid = None
        mod = "monitor_node" if victim == "hydroexo_monitor" else "motion_node"
        for proc in Path("/proc").iterdir():
            try:
                cmdline = (proc / "cmdline").read_bytes().decode(errors="replace").replace("\0", " ")
            except OSError:
                continue
            if proc.name.isdigit() and mod in cmdline and str(out) in cmdline:
                pid = int(proc.name)
        assert pid is not None
        subprocess.run(["kill", "-KILL", str(pid)], check=True)
        t_kill = time.monotonic()
        p.wait(timeout=60)
        text = watch.text
        t_done = time.monotonic()
    assert p.returncode == 1, text
    assert f"node {victim} died" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["died"]["process"] == victim and summary["died"]["nodes"] == [victim]
    assert summary["died"]["exit_code"] == -9
    assert t_done - t_kill < 30  # no hang: noticed (50 ms polling), the others stopped cleanly
    assert all(not alive(q["pid"]) for q in summary["processes"].values())
    info = bag_info(out / "bag")   # readable (recovered if the recorder was the victim)
    counts = {t: v["count"] for t, v in info["topics"].items()}
    plant_log = (out / "logs" / "hydroexo_plant.log").read_text()
    samples = _published(plant_log, "samples")
    if victim == "hydroexo_monitor":
        assert summary["bag"]["recovered"] is True
        assert samples - 1000 < counts["/hydroexo/joint_states"] <= samples  # ≤ 0.25 s of data lost
    else:
        assert summary["bag"]["recovered"] is False
        assert counts["/hydroexo/joint_states"] == samples  # every sample the plant published
        intents = _published((out / "logs" / "hydroexo_intent.log").read_text(), "motion intents")
        # every intent it reported is in the bag; its count is logged as it shuts down, and the
        # SIGINT that stops it can land between a publish and the count (seen once: 257 vs 256)
        assert intents <= counts["/hydroexo/motion_intent"] <= intents + 1


def test_a_plant_fault_ends_the_run_with_its_cause(tmp_path):
    """A squat beyond the actuators' reach: the leg collapses until the knee leaves (0, π)."""
    env = ros_env(tmp_path)
    scenario = tmp_path / "beyond_reach.yaml"
    scenario.write_text("name: beyond_reach\nduration_s: 3.0\nreference: intent\n"
                        "trajectory: {amplitude_rad: [0.3, 0.3, 0.3], angular_frequency_rad_per_s: 3.14159}\n"
                        "disturbances: {d2: {offset: [2.0, -3.0, 2.0], amplitude: [3.0, 3.0, 3.0], "
                        "frequency_hz: 1.3}}\nruns: [{label: FARC+C2, high_level: farc, low_level: c2}]\n")
    out, cmd = _bringup(tmp_path, ["--scenario", str(scenario), "--low-level", "c2"], env)
    r = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert r.returncode == 3, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    run = summary["runs"][0]
    assert run["stable"] is False and "knee angle" in run["fault"] and "\n" not in run["fault"]
    assert 1.0 < run["duration_s"] < 1.5  # the batch runner: 1.26 s
    assert summary["timing"]["fault"] == run["fault"]
    counts = summary["bag"]["counts"]
    assert counts["/hydroexo/joint_states"] == counts["/hydroexo/valve_command"]
