"""Bare rclpy baseline for the benchmark: a ring of N nodes passing a 3-joint JointState.

Node 0 publishes at 1 kHz from a wall timer and measures the time until the message has gone
round the ring (N hops); the others forward what they receive. Same QoS, executor, message type
and transport (CDR bytes: ``raw=True`` subscriptions, ``publish(bytes)``, ros/wire.py) as the
hydroexo graph's loop, and no control code: the hydroexo graph's latency divided by this one
is its overhead. ``python -m hydroexo_control.bench_ring ROLES N SECONDS`` hosts the nodes ROLES
(comma-separated, e.g. ``1,2``) in this process on one executor, so the ring can be laid out in
processes exactly like the graph it is compared with; the process with node 0 prints one JSON line.
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from .realtime import RT_PRIORITY_ENV, set_fifo_priority
from .ros.topics import QOS
from .ros.wire import Decoder, WireMessage


def main(argv=None) -> int:
    args = argv or sys.argv[1:]
    roles, n, seconds = [int(r) for r in args[0].split(",")], int(args[1]), float(args[2])
    rclpy.init()
    sent: dict[int, float] = {}
    lat: list[float] = []
    state = {"k": 0, "t_first": None, "t_last": None, "done": False}
    ex = EventsExecutor()
    decode = Decoder(JointState)
    nodes, pubs = [], {}
    for role in roles:
        node = rclpy.create_node(f"bench_ring_{role}")
        pubs[role] = pub = node.create_publisher(JointState, f"/bench_ring/hop{(role + 1) % n}", QOS)

        def on_msg(data, role=role, pub=pub):
            if role != 0:
                pub.publish(data)  # forward the bytes, as a node of the graph would its own
                return
            t = sent.pop(decode(data).header.stamp.nanosec, None)
            if t is not None:
                lat.append(time.perf_counter() - t)

        node.create_subscription(JointState, f"/bench_ring/hop{role}", on_msg, QOS, raw=True)
        ex.add_node(node)
        nodes.append(node)
    if os.environ.get(RT_PRIORITY_ENV):  # like the graph's processes (ros/runtime.run_nodes)
        set_fifo_priority(int(os.environ[RT_PRIORITY_ENV]))
    if 0 in roles:
        node, pub = nodes[roles.index(0)], pubs[0]
        t0 = time.monotonic()
        while pub.get_subscription_count() < 1 or node.count_publishers("/bench_ring/hop0") < 1:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() - t0 > 30:
                print(json.dumps({"error": "ring not connected"}), flush=True)
                return 1
        time.sleep(1.0)
        msg = WireMessage(JointState(name=["ankle", "knee", "hip"], position=[0.0] * 3, velocity=[0.0] * 3,
                                     effort=[0.0] * 3))

        def tick():
            if state["t_first"] is None:
                state["t_first"] = time.perf_counter()
            if time.perf_counter() - state["t_first"] > seconds:
                state["done"] = True
                return
            state["k"] += 1
            msg.header.stamp.nanosec = state["k"]
            sent[state["k"]] = time.perf_counter()
            state["t_last"] = time.perf_counter()
            pub.publish(msg.tobytes())

        node.create_timer(1e-3, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        c0 = time.process_time()
        while not state["done"]:
            ex.spin_once(timeout_sec=0.1)
        t_end = time.monotonic() + 0.2
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        wall = state["t_last"] - state["t_first"]
        ms = np.array(lat) * 1e3
        print(json.dumps({"hops": n, "sent": state["k"], "returned": int(ms.size),
                          "rate_hz": state["k"] / wall if wall > 0 else None,
                          "loop_ms_p50": float(np.percentile(ms, 50)) if ms.size else None,
                          "loop_ms_p99": float(np.percentile(ms, 99)) if ms.size else None,
                          "loop_ms_max": float(ms.max()) if ms.size else None,
                          "cpu_cores_process0": (time.process_time() - c0) / max(wall, 1e-9)}), flush=True)
    else:
        try:
            while rclpy.ok():
                ex.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
            pass
    ex.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
