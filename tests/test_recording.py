"""BagRecorder / recover / bag CLI: round trip of real rclpy messages, standard-file cross-checks
(mcap_ros2, metadata.yaml, rosidl type hashes), crash safety under SIGKILL and byte-level truncation.
"""
from __future__ import annotations

import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ControllerState, MotionIntent, PlantTruth, ValveCommand
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from hydroexo_control.bag import bag_info, read_bag
from hydroexo_control.recording import (
    BagBusyError,
    BagError,
    BagRecorder,
    NotABagError,
    UnclosedBagError,
    hydroexo_msg_dir,
    needs_recovery,
    recover,
)
from ros_helpers import ros_env

TOPICS = {
    "/hydroexo/joint_states": "sensor_msgs/msg/JointState",
    "/hydroexo/actuator_state": "hydroexo_msgs/msg/ActuatorState",
    "/hydroexo/wrench": "geometry_msgs/msg/WrenchStamped",
    "/hydroexo/plant_truth": "hydroexo_msgs/msg/PlantTruth",
    "/hydroexo/motion_intent": "hydroexo_msgs/msg/MotionIntent",
    "/hydroexo/valve_command": "hydroexo_msgs/msg/ValveCommand",
    "/hydroexo/controller_state": "hydroexo_msgs/msg/ControllerState",
    "/hydroexo/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
JOINTS = ["ankle", "knee", "hip"]
DT_NS = 1_000_000  # ns: 1 kHz sample period of the synthetic run
T0_NS = 1_765_000_000_000_000_000  # ns: bag (receive) time of sample 0, wall-clock-like


def _stamp(msg, i):
    msg.header.stamp.sec = i // 1000  # s: sim time of sample i at 1 kHz
    msg.header.stamp.nanosec = (i % 1000) * DT_NS


def make_messages(i: int) -> dict:
    """One sample of every project topic, deterministic in i (sim time i ms)."""
    t = i * 1e-3  # s
    js = JointState()
    _stamp(js, i)
    js.name = JOINTS
    js.position = [0.1 * math.sin(t), -0.4 + 0.2 * math.sin(2 * t), 0.3 * math.cos(t)]  # rad
    if i % 10:  # every 10th sample without velocity/effort: rclpy sizes those 4 bytes too long each
        js.velocity = [0.1 * math.cos(t), 0.4 * math.cos(2 * t), -0.3 * math.sin(t)]  # rad/s
        js.effort = [1.5 * i, -2.0, 1e-5]  # N m
    act = ActuatorState()
    _stamp(act, i)
    act.name = JOINTS
    act.p1 = [5e6 + 1e5 * math.sin(t), 6e6, 7e6 - i]  # Pa
    act.p2 = [4e6, 3e6 + 2e5 * math.cos(t), 2e6 + i]  # Pa
    act.load_force = [1234.5, -987.25, float(i)]  # N
    act.cylinder_displacement = [0.01, 0.02 * math.sin(t), -0.03]  # m
    w = WrenchStamped()
    _stamp(w, i)
    w.header.frame_id = "back_plate"
    w.wrench.force.x = 20.0 * math.sin(3 * t)  # N
    w.wrench.force.y = -5.0 + 10.0 * math.cos(3 * t)  # N
    w.wrench.torque.z = 1.5 * math.sin(t)  # N m
    pt = PlantTruth()
    _stamp(pt, i)
    pt.x_h = [0.1, 0.9 + 0.01 * math.sin(t), 0.05]
    pt.x_e = [0.1001, 0.9, 0.0501]
    pt.fault = i == 150
    pt.fault_reason = "injected: ankle valve stuck" if pt.fault else ""
    mi = MotionIntent()
    _stamp(mi, i)
    mi.x_m = [0.1, 0.9, float(i) * 1e-3]
    mi.q_m = [0.2, -0.5, 0.3]
    mi.force_integral = [1e-3 * i, -2e-3 * i, 3e-4]
    mi.theta_f = [1e-4, 2e-4, 3e-3, 0.0, -0.01, float("nan") if i == 7 else 0.02]
    mi.z1 = [0.5, -0.5, 0.0]
    vc = ValveCommand()
    _stamp(vc, i)
    vc.name = JOINTS
    vc.u = [min(10.0, 0.01 * i), -3.25 * math.sin(t), 10.0 if i % 2 else -10.0]  # V
    vc.saturated = [0.01 * i > 10.0, False, True]
    vc.sequence = i
    vc.safe_state = i % 97 == 0
    cs = ControllerState()
    _stamp(cs, i)
    cs.low_level = ("c1", "c2", "c3")[i % 3]
    cs.q_m_hat = [0.2, -0.5, 0.3]
    cs.tracking_error = [1e-4 * math.sin(t), -2e-4 * math.cos(t), 5e-5]  # rad
    cs.z4 = [100.0, -50.0, float(i)]
    cs.theta_q = [0.01 * k + i for k in range(17)]
    cs.saturation_count = i // 10
    cs.fault = i > 250
    cs.fault_reason = "u saturated: 'knee'" if cs.fault else ""
    diag = DiagnosticArray()
    _stamp(diag, i)
    diag.status = [DiagnosticStatus(level=bytes([i % 3]), name="hydroexo: controller", message="ok",
                                    hardware_id="sim", values=[KeyValue(key="rate_hz", value=str(1000 - i % 5)),
                                                               KeyValue(key="low_level", value="c2")]),
                   DiagnosticStatus(level=b"\x00", name="hydroexo: plant", values=[])]
    return {"/hydroexo/joint_states": js, "/hydroexo/actuator_state": act, "/hydroexo/wrench": w,
            "/hydroexo/plant_truth": pt, "/hydroexo/motion_intent": mi, "/hydroexo/valve_command": vc,
            "/hydroexo/controller_state": cs, "/hydroexo/diagnostics": diag}


def assert_same_message(ref, other, where=""):
    """Every field of the rclpy message ``ref`` equals the one of ``other`` (rosbags or mcap_ros2 object)."""
    for name in ref.get_fields_and_field_types():
        a, b = getattr(ref, name), getattr(other, name)
        here = f"{where}.{name}"
        if hasattr(a, "get_fields_and_field_types"):
            assert_same_message(a, b, here)
        elif isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
            assert len(a) == len(b), here
            for k, (x, y) in enumerate(zip(a, b)):
                assert_same_message(x, y, f"{here}[{k}]")
        elif isinstance(a, bytes) and len(a) == 1:  # byte scalar: rclpy b'\x02', readers 2
            assert (b if isinstance(b, int) else b[0]) == a[0], here
        elif isinstance(a, str):
            assert a == b, here
        else:
            np.testing.assert_array_equal(np.asarray(list(a) if hasattr(a, "__len__") else a),
                                          np.asarray(list(b) if hasattr(b, "__len__") else b), err_msg=here)



N_ROUNDTRIP = 300  # samples per topic (8 topics: 2400 messages)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A closed bag of N_ROUNDTRIP samples of all 8 topics, plus the messages and bytes written."""
    bag = tmp_path_factory.mktemp("rt") / "run1"
    sent = {t: [] for t in TOPICS}  # topic -> [(t_ns, msg, bytes)]
    with BagRecorder(bag, TOPICS) as rec:
        for i in range(N_ROUNDTRIP):
            for k, (topic, msg) in enumerate(make_messages(i).items()):
                data = serialize_message(msg)
                t_ns = T0_NS + i * DT_NS + k * 1000  # receive order within a sample
                rec.write(topic, data, t_ns)
                sent[topic].append((t_ns, msg, data))
        assert rec.counts == {t: N_ROUNDTRIP for t in TOPICS}
    return bag, sent


def test_round_trip_every_field_with_the_project_reader(recorded):
    bag, sent = recorded
    got = read_bag(bag)
    assert set(got) == set(TOPICS)
    for topic, items in sent.items():
        assert len(got[topic]) == len(items), topic
        for (t_ns, ref, _), (t_got, msg) in zip(items, got[topic]):
            assert t_got == t_ns
            assert msg.__msgtype__ == TOPICS[topic]
            assert_same_message(ref, msg, topic)


def test_bag_stores_rclpy_bytes_verbatim(recorded):
    from rosbags.rosbag2 import Reader

    bag, sent = recorded
    raw = {t: [] for t in TOPICS}
    with Reader(bag) as reader:
        for conn, t_ns, data in reader.messages():
            raw[conn.topic].append((t_ns, bytes(data)))
    for topic, items in sent.items():
        assert raw[topic] == [(t, d) for t, _, d in items], topic


def read_with_mcap_ros2(mcap_file: Path):
    """(topic, schema name, log time ns, decoded message) of every message, by the mcap libraries."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(c.topic, s.name, m.log_time, msg) for s, c, m, msg in reader.iter_decoded_messages()]


def test_mcap_ros2_reads_the_same_messages_independently(recorded):
    bag, sent = recorded
    got = {t: [] for t in TOPICS}
    for topic, schema, log_time, msg in read_with_mcap_ros2(bag / f"{bag.name}.mcap"):
        assert schema == TOPICS[topic]
        got[topic].append((log_time, msg))
    for topic, items in sent.items():
        assert [t for t, _ in got[topic]] == [t for t, _, _ in items], topic
        for (_, ref, _), (_, msg) in zip(items, got[topic]):
            assert_same_message(ref, msg, topic)


def test_metadata_yaml_counts_types_and_rosidl_hashes(recorded):
    bag, sent = recorded
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f"{bag.name}.mcap"]
    assert info["message_count"] == N_ROUNDTRIP * len(TOPICS)
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert info["duration"]["nanoseconds"] == (N_ROUNDTRIP - 1) * DT_NS + (len(TOPICS) - 1) * 1000
    by_topic = {x["topic_metadata"]["name"]: x for x in info["topics_with_message_count"]}
    assert set(by_topic) == set(TOPICS)
    for topic, entry in by_topic.items():
        md = entry["topic_metadata"]
        assert entry["message_count"] == N_ROUNDTRIP
        assert md["type"] == TOPICS[topic] and md["serialization_format"] == "cdr"
        assert md["offered_qos_profiles"][0]["reliability"] == "reliable"
        assert md["offered_qos_profiles"][0]["depth"] == 10
        pkg, _, name = TOPICS[topic].split("/")
        if pkg == "hydroexo_msgs":  # cross-check rosbags' hash against rosidl's own
            hashes = json.loads((hydroexo_msg_dir() / f"{name}.json").read_text())["type_hashes"]
            assert md["type_description_hash"] == next(h["hash_string"] for h in hashes
                                                       if h["type_name"] == TOPICS[topic])


def test_bag_info_function(recorded):
    bag, _ = recorded
    info = bag_info(bag)
    assert info["message_count"] == N_ROUNDTRIP * len(TOPICS) and not info["recovered"]
    for k, topic in enumerate(TOPICS):
        d = info["topics"][topic]
        assert d["count"] == N_ROUNDTRIP and d["type"] == TOPICS[topic]
        assert d["first_ns"] == T0_NS + k * 1000
        assert d["last_ns"] == T0_NS + (N_ROUNDTRIP - 1) * DT_NS + k * 1000
        assert d["rate_hz"] == pytest.approx(1000.0, rel=1e-9)  # Hz: 1 ms spacing
    assert info["duration_s"] == pytest.approx(((N_ROUNDTRIP - 1) * DT_NS + 7000) * 1e-9)


# ------------------------------------------------------------------------------------------
# recorder API errors
# ------------------------------------------------------------------------------------------

def test_recorder_rejects_bad_arguments_with_clear_messages(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "x.txt").write_text("x")
    with pytest.raises(FileExistsError, match=str(full)):
        BagRecorder(full, TOPICS)
    with pytest.raises(ValueError, match="hydroexo_msgs/msg/NoSuch"):
        BagRecorder(tmp_path / "a", {"/x": "hydroexo_msgs/msg/NoSuch"})
    with pytest.raises(ValueError, match="absolute"):
        BagRecorder(tmp_path / "b", {"x": "std_msgs/msg/String"})
    with pytest.raises(ValueError, match="empty"):
        BagRecorder(tmp_path / "c", {})
    with pytest.raises(ValueError, match="flush_period"):
        BagRecorder(tmp_path / "d", TOPICS, flush_period=0.0)
    assert not any((tmp_path / n).exists() for n in "abcd")

    empty = tmp_path / "empty"
    empty.mkdir()  # an existing empty directory is fine
    rec = BagRecorder(empty, {"/hydroexo/valve_command": TOPICS["/hydroexo/valve_command"]})
    data = serialize_message(make_messages(0)["/hydroexo/valve_command"])
    with pytest.raises(KeyError, match="/hydroexo/wrench"):
        rec.write("/hydroexo/wrench", data, 0)
    with pytest.raises(TypeError, match="CDR bytes"):
        rec.write("/hydroexo/valve_command", make_messages(0)["/hydroexo/valve_command"], 0)
    with pytest.raises(TypeError):
        rec.write("/hydroexo/valve_command", data, 1.5)
    with pytest.raises(ValueError, match="t_ns"):
        rec.write("/hydroexo/valve_command", data, -1)
    rec.write("/hydroexo/valve_command", data, 5)
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(BagError, match="closed"):
        rec.write("/hydroexo/valve_command", data, 6)
    assert read_bag(empty)["/hydroexo/valve_command"][0][0] == 5


def test_live_bag_is_refused_then_clean_bag_is_left_alone(tmp_path):
    bag = tmp_path / "live"
    rec = BagRecorder(bag, {"/hydroexo/valve_command": TOPICS["/hydroexo/valve_command"]})
    rec.write("/hydroexo/valve_command", serialize_message(make_messages(1)["/hydroexo/valve_command"]), 10)
    rec.flush()
    with pytest.raises(BagBusyError, match="still being recorded"):
        recover(bag)
    with pytest.raises(BagBusyError):
        read_bag(bag)
    rec.close()
    assert not needs_recovery(bag)
    before = (bag / f"{bag.name}.mcap").read_bytes()
    rep = recover(bag)
    assert not rep.recovered and rep.counts == {"/hydroexo/valve_command": 1}
    assert (bag / f"{bag.name}.mcap").read_bytes() == before
    with pytest.raises(NotABagError):
        needs_recovery(tmp_path / "missing")


# ------------------------------------------------------------------------------------------
# crash safety
# ------------------------------------------------------------------------------------------

REC_TOPICS = {t: TOPICS[t] for t in ("/hydroexo/joint_states", "/hydroexo/valve_command",
                                     "/hydroexo/controller_state")}


def _snapshot_as_bag(src_mcap: Path, data: bytes, dst_dir: Path) -> Path:
    """What a SIGKILL at this instant leaves on disk: the kernel's view of the file, no metadata."""
    dst_dir.mkdir()
    (dst_dir / f"{dst_dir.name}.mcap").write_bytes(data)
    return dst_dir


def test_truncation_at_any_byte_keeps_exactly_the_complete_chunks(tmp_path):
    """Recovery of every torn prefix of the file returns the messages of the chunks completed in it."""
    bag = tmp_path / "src"
    rec = BagRecorder(bag, REC_TOPICS, flush_period=3600.0)  # flush only when told to
    mcap = rec.mcap_path
    checkpoints = [(mcap.stat().st_size, 0)]  # (file size, messages per topic) after each flush
    i = 0
    for _ in range(6):
        for _ in range(40):
            for topic in REC_TOPICS:
                rec.write(topic, serialize_message(make_messages(i)[topic]), T0_NS + i * DT_NS)
            i += 1
        rec.flush()
        checkpoints.append((mcap.stat().st_size, i))
    raw = mcap.read_bytes()
    rec.close()
    closed = mcap.read_bytes()
    assert closed[:len(raw)] == raw  # close() only appends the summary

    # (cut, samples expected): at/after flush point k, up to the middle of the next chunk, the
    # first k chunks survive; 1 byte before it only the chunk's message index is torn (rebuilt)
    cuts = [(checkpoints[0][0], 0), (checkpoints[0][0] + 100, 0)]
    for k, (size, count) in enumerate(checkpoints[1:], start=1):
        cuts += [(size - 1, count), (size, count), (size + 1, count), (size + 9, count)]
        if k + 1 < len(checkpoints):
            cuts.append(((size + checkpoints[k + 1][0]) // 2, count))
    cuts = [(c, e) for c, e in cuts if c <= len(raw)]
    assert cuts[-1] == (len(raw), i)
    for n, (cut, expected) in enumerate(cuts):
        d = _snapshot_as_bag(mcap, raw[:cut], tmp_path / f"cut{n}")
        assert needs_recovery(d)
        with pytest.raises(UnclosedBagError):
            read_bag(d)
        rep = recover(d)
        assert rep.recovered and rep.counts == {t: expected for t in REC_TOPICS}, (cut, rep)
        got = read_bag(d)
        for topic in REC_TOPICS:
            assert [t for t, _ in got[topic]] == [T0_NS + k * DT_NS for k in range(expected)]
        if expected:
            assert list(got["/hydroexo/valve_command"][-1][1].u) == list(
                make_messages(expected - 1)["/hydroexo/valve_command"].u)
    # killed while close() was writing the summary: all data is there
    d = _snapshot_as_bag(mcap, closed[:-30], tmp_path / "in_close")
    assert recover(d).counts == {t: i for t in REC_TOPICS}
    # a torn record claiming more bytes than the file holds is dropped and reported
    d = _snapshot_as_bag(mcap, raw + b"\x06" + (10**6).to_bytes(8, "little") + b"\x01" * 40, tmp_path / "torn")
    rep = recover(d)
    assert rep.counts == {t: i for t in REC_TOPICS} and rep.dropped_bytes == 49

    last = tmp_path / f"cut{len(cuts) - 1}"
    assert len(read_with_mcap_ros2(last / f"{last.name}.mcap")) == i * len(REC_TOPICS)
    assert yaml.safe_load((last / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
        "custom_data"]["hydroexo.recovered"] == "true"
    assert bag_info(last)["recovered"]


def test_background_thread_flushes_when_writes_stop(tmp_path):
    bag = tmp_path / "idle"
    rec = BagRecorder(bag, REC_TOPICS, flush_period=0.2)
    try:
        for i in range(10):
            for topic in REC_TOPICS:
                rec.write(topic, serialize_message(make_messages(i)[topic]), T0_NS + i * DT_NS)
        deadline = time.monotonic() + 30.0
        while rec.flushed_counts != rec.counts and time.monotonic() < deadline:
            time.sleep(0.02)
        assert rec.flushed_counts == {t: 10 for t in REC_TOPICS}
        d = _snapshot_as_bag(rec.mcap_path, rec.mcap_path.read_bytes(), tmp_path / "killed_now")
        assert recover(d).counts == {t: 10 for t in REC_TOPICS}
    finally:
        rec.close()


CHILD = r'''
import json, sys, time
from pathlib import Path
from rclpy.serialization import serialize_message
from hydroexo_msgs.msg import ControllerState, ValveCommand
from sensor_msgs.msg import JointState
from hydroexo_control.recording import BagRecorder

bag, rate = Path(sys.argv[1]), float(sys.argv[2])  # rate: Hz, samples per second per topic
rec = BagRecorder(bag, {"/hydroexo/joint_states": "sensor_msgs/msg/JointState",
                        "/hydroexo/valve_command": "hydroexo_msgs/msg/ValveCommand",
                        "/hydroexo/controller_state": "hydroexo_msgs/msg/ControllerState"})
js, vc, cs = JointState(), ValveCommand(), ControllerState()
js.name = vc.name = ["ankle", "knee", "hip"]
i, t0, last = 0, time.monotonic(), 0.0
while True:
    js.position = [float(i), 0.0, 0.0]
    vc.sequence = i
    vc.u = [1e-3 * i, -1e-3 * i, 0.5]
    cs.saturation_count = i
    rec.write("/hydroexo/joint_states", serialize_message(js), 2_000_000 * i)
    rec.write("/hydroexo/valve_command", serialize_message(vc), 2_000_000 * i + 1)
    rec.write("/hydroexo/controller_state", serialize_message(cs), 2_000_000 * i + 2)
    i += 1
    now = time.monotonic()
    if now - last >= 0.02:
        last = now
        print(json.dumps({"t": now, "written": rec.counts, "flushed": rec.flushed_counts}), flush=True)
    pause = t0 + i / rate - time.monotonic()
    if pause > 0:
        time.sleep(pause)
'''


CHILD_OFFSET_NS = {"/hydroexo/joint_states": 0, "/hydroexo/valve_command": 1, "/hydroexo/controller_state": 2}
CHILD_SAMPLE = {"/hydroexo/joint_states": lambda m: int(m.position[0]),
                "/hydroexo/valve_command": lambda m: m.sequence,
                "/hydroexo/controller_state": lambda m: m.saturation_count}


def test_sigkill_mid_recording_keeps_everything_older_than_the_flush_period(tmp_path):
    child = tmp_path / "child.py"
    child.write_text(CHILD)
    bag = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, str(child), str(bag), "500"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ros_env(tmp_path))
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True)
    reader.start()
    reports = []
    try:
        deadline = time.monotonic() + 60.0
        while True:  # run until > 1.5 s of reports and >= 600 samples per topic on disk
            try:
                reports.append(json.loads(lines.get(timeout=max(0.1, deadline - time.monotonic()))))
            except queue.Empty:
                pytest.fail(f"recording child made no progress; stderr: {proc.stderr.read()}")
            r = reports[-1]
            if r["t"] - reports[0]["t"] >= 1.5 and min(r["flushed"].values()) >= 600:
                break
        t_kill = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    reader.join(timeout=30)
    while not lines.empty():  # reports printed before the kill but not yet read
        reports.append(json.loads(lines.get()))
    proc.stdout.close()
    proc.stderr.close()

    assert needs_recovery(bag) and not (bag / "metadata.yaml").exists()
    rep = recover(bag)
    got = read_bag(bag)
    flushed = reports[-1]["flushed"]  # the last flush the child saw completing
    old = [r for r in reports if r["t"] <= t_kill - 1.0][-1]["written"]  # written >= 1 s before the kill
    for topic, msgs in got.items():
        n = len(msgs)
        assert n == rep.counts[topic]
        assert n >= flushed[topic], (topic, n, flushed)
        assert n >= old[topic], (topic, n, old)
        # a gapless prefix of what the child wrote: bag times and contents are the sample numbers
        assert [t for t, _ in msgs] == [2_000_000 * k + CHILD_OFFSET_NS[topic] for k in range(n)]
        assert [CHILD_SAMPLE[topic](m) for _, m in msgs] == list(range(n))
    assert not recover(bag).recovered  # idempotent


# ------------------------------------------------------------------------------------------
# bag CLI
# ------------------------------------------------------------------------------------------

def _cli(tmp_path, *args):
    return subprocess.run([sys.executable, "-m", "hydroexo_control.bag", *map(str, args)], capture_output=True,
                          text=True, env=ros_env(tmp_path), timeout=120)


def test_cli_info_lists_every_topic_with_its_count(recorded, tmp_path):
    bag, _ = recorded
    res = _cli(tmp_path, "info", bag)
    assert res.returncode == 0, res.stderr
    rows = {line.split()[0]: line.split() for line in res.stdout.splitlines() if line.startswith("/hydroexo/")}
    assert set(rows) == set(TOPICS)
    for topic, row in rows.items():
        assert row[1] == TOPICS[topic] and int(row[2]) == N_ROUNDTRIP
        assert float(row[5]) == pytest.approx(1000.0, abs=0.05)  # rate [Hz]
    assert f"messages: {N_ROUNDTRIP * len(TOPICS)}" in res.stdout
    assert "duration: 0.299 s" in res.stdout
    assert "not closed cleanly" not in res.stderr


def test_cli_plot_writes_a_png(recorded, tmp_path):
    bag, _ = recorded
    out = tmp_path / "plots" / "run1.png"
    res = _cli(tmp_path, "plot", bag, "--out", out)
    assert res.returncode == 0, res.stderr
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert "skipped" not in res.stderr


def test_cli_plot_skips_absent_topics_with_a_note(tmp_path):
    bag = tmp_path / "only_valves"
    with BagRecorder(bag, {"/hydroexo/valve_command": TOPICS["/hydroexo/valve_command"]}) as rec:
        for i in range(50):
            rec.write("/hydroexo/valve_command", serialize_message(make_messages(i)["/hydroexo/valve_command"]),
                      T0_NS + i * DT_NS)
    res = _cli(tmp_path, "plot", bag)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "only_valves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for topic in ("/hydroexo/wrench", "/hydroexo/controller_state", "/hydroexo/actuator_state"):
        assert f"{topic} not in the bag" in res.stderr


@pytest.mark.parametrize("what", ["missing", "not_a_bag"])
def test_cli_error_is_one_line_with_exit_code_2(tmp_path, what):
    target = tmp_path / what
    if what == "not_a_bag":
        target.mkdir()
        (target / "notes.txt").write_text("hello")
    for cmd in ("info", "plot"):
        res = _cli(tmp_path, cmd, target)
        assert res.returncode == 2
        assert res.stdout == ""
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
        assert res.stderr.startswith("error:") and str(target) in res.stderr


def test_cli_info_recovers_an_unclosed_bag_and_says_so(tmp_path):
    rec = BagRecorder(tmp_path / "src", REC_TOPICS, flush_period=3600.0)
    for i in range(30):
        for topic in REC_TOPICS:
            rec.write(topic, serialize_message(make_messages(i)[topic]), T0_NS + i * DT_NS)
    rec.flush()
    crashed = _snapshot_as_bag(rec.mcap_path, rec.mcap_path.read_bytes(), tmp_path / "crashed")
    rec.close()
    res = _cli(tmp_path, "info", crashed)
    assert res.returncode == 0, res.stderr
    assert "not closed cleanly" in res.stderr and "recovered 90 messages" in res.stderr
    counts = {line.split()[0]: int(line.split()[2]) for line in res.stdout.splitlines()
              if line.startswith("/hydroexo/")}
    assert counts == {t: 30 for t in REC_TOPICS}
    assert "recovered after an unclean shutdown" in res.stdout
    again = _cli(tmp_path, "info", crashed)
    assert again.returncode == 0 and "not closed cleanly" not in again.stderr


def test_two_different_answers_for_one_sample_are_a_conflict_not_a_silent_pick():
    """The motion node answers each sample once; a second, different command (or controller
    state) for a stamp comes from someone else, or from a fault: it is reported as a conflict and
    the first is kept. The same bytes twice are one message."""
    from hydroexo_control.monitor import SampleLog
    from hydroexo_control.ros import conversions as C
    from hydroexo_control.ros import topics as T
    from test_conversions import _cmd

    cmd = _cmd(np.random.default_rng(1), 0.005, True)
    ns = 5_000_000
    real_u = serialize_message(C.valve_command_msg(ns, cmd.u, cmd.low_level.saturated, 1))
    forged_u = serialize_message(C.valve_command_msg(ns, np.zeros(3), [False] * 3, 2, safe_state=True))
    for mode in ("lockstep", "realtime"):
        log = SampleLog(mode)
        for data in (real_u, real_u, forged_u):
            log.add(T.VALVE_COMMAND, data)
        log.ingest()
        np.testing.assert_array_equal(log.samples[ns]["u"], cmd.u)
        assert log.conflicts == ["/hydroexo/valve_command at 0.005 s"]
