"""Looking at a run: the live Foxglove stream of a running graph, and the 3-D scene in its bag."""
import asyncio
import glob
import json
import re
import signal
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import MarkerArray

from hydroexo_sim.model import ExoModel
from ros_helpers import LineWatcher, Procs, ros_env

pytestmark = pytest.mark.ros  # starts ROS 2 processes (make test-fast leaves these out)


async def _first_messages(port: int, topics: tuple[str, ...], timeout: float = 60.0) -> dict[str, bytes]:
    """Connect as a Foxglove client (protocol foxglove.sdk.v1), subscribe to ``topics`` and return
    the payload of the first message of each (opcode 1: subscription id u32, log time u64, data)."""
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        channels: dict[str, dict] = {}
        got: dict[str, bytes] = {}
        subscribed: dict[int, str] = {}
        async with asyncio.timeout(timeout):
            while len(got) < len(topics):
                frame = await ws.recv()
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        channels |= {c["topic"]: c for c in msg["channels"]}
                        todo = [t for t in topics if t in channels and t not in subscribed.values()]
                        subs = [{"id": len(subscribed) + k + 1, "channelId": channels[t]["id"]} for k, t in enumerate(todo)]
                        subscribed |= {s["id"]: t for s, t in zip(subs, todo, strict=True)}
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif frame[0] == 1:
                    sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
                    got.setdefault(subscribed[sub_id], frame[13:])
    assert channels[topics[0]]["encoding"] == "cdr" and channels[topics[0]]["schemaEncoding"] == "ros2msg"
    return got


def test_a_foxglove_client_receives_the_live_scene_and_the_wrench(tmp_path):
    out, env = tmp_path / "run", ros_env(tmp_path)
    with Procs() as procs:
        p = procs.start(["-m", "hydroexo_control.bringup", "--out", str(out), "--scenario", "set3",
                         "--duration", "60", "--foxglove", "0"], env)
        watch = LineWatcher(p)
        port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", watch.wait_for("[monitor] foxglove: ws://")).group(1))
        watch.wait_for("[monitor] t =")  # samples flow
        got = asyncio.run(_first_messages(port, ("/hydroexo/markers", "/hydroexo/wrench", "/robot_description")))
        p.send_signal(signal.SIGINT)
        p.wait(timeout=60)
    markers = {m.ns: m for m in deserialize_message(got["/hydroexo/markers"], MarkerArray).markers}
    assert {"leg", "back_plate", "wrench/force", "human", "cylinders/rod"} <= set(markers)
    leg = markers["leg"].points
    assert len(leg) == 4 and (leg[0].x, leg[0].y) == (0.0, 0.0)  # the ankle is the world's origin
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import String

    assert deserialize_message(got["/hydroexo/wrench"], WrenchStamped).header.frame_id == "back_plate"
    assert "<robot name=\"hydroexo\">" in deserialize_message(got["/robot_description"], String).data
    summary = json.loads((out / "summary.json").read_text())
    assert summary["view"]["foxglove"]["port"] == port and summary["view"]["foxglove"]["messages_sent"] > 0


def test_the_bag_holds_the_robot_description_and_a_scene_that_follows_the_joints(tmp_path):
    """Every bag: the URDF once, markers and transforms through the run; each drawn leg is the
    model's skeleton at the joint state of the sample its text names."""
    from mcap_ros2.reader import read_ros2_messages

    out = tmp_path / "run"
    with Procs() as procs:
        p = procs.start(["-m", "hydroexo_control.bringup", "--out", str(out), "--scenario", "set3",
                         "--duration", "2", "--quiet"], ros_env(tmp_path))
        assert p.wait(timeout=180) == 0
    bag = glob.glob(str(out / "bag" / "*.mcap"))[0]
    q_at: dict[int, np.ndarray] = {}
    drawn, descriptions, tf = [], 0, 0
    for m in read_ros2_messages(bag):
        topic = m.channel.topic
        if topic == "/hydroexo/joint_states":
            q_at[m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec] = np.array(m.ros_msg.position)
        elif topic == "/hydroexo/markers":
            drawn.append({mk.ns: mk for mk in m.ros_msg.markers})
        elif topic == "/robot_description":
            descriptions += 1
            assert "<joint name=\"knee\" type=\"revolute\">" in m.ros_msg.data
        elif topic == "/tf":
            tf += 1
            assert {t.child_frame_id for t in m.ros_msg.transforms} >= {"shank", "thigh", "upper_body", "back_plate"}
    assert descriptions == 1 and len(drawn) >= 5 and tf == len(drawn)
    # in time order, as a bag recovered after a crash is read: the view's messages used to be
    # logged at "now", ahead of the loop's (logged at receive time, drained in batches)
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    with open(bag, "rb") as f:
        times = [r.log_time for r in StreamReader(f).records if isinstance(r, Message)]
    assert len(times) > 1000 and all(b >= a for a, b in zip(times, times[1:]))
    from hydroexo_control.bag import plot_scene

    png = plot_scene(out / "bag", tmp_path / "scene.png", frames=4)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    model = ExoModel.default()
    for markers in drawn:
        t_ns = round(float(re.search(r"t = ([\d.]+) s", markers["text"].text).group(1)) * 1e9)
        q = q_at[min(q_at, key=lambda s: abs(s - t_ns))]  # the text rounds t to 1 ms: the sample period
        joints = model.skeleton(q)[0]
        leg = np.array([[pt.x, pt.y] for pt in markers["leg"].points[:3]])
        np.testing.assert_allclose(leg, joints[:, :3].T, atol=1e-12)
