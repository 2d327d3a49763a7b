"""A hardware stand-in that is not the simulator: an 'ideal valve' machine of its own.

each joint a valve-driven velocity with a lag, τ q̈ + q̇ = G·u, constant chamber pressures, no
interaction force. It meets the driver contract (docs/hardware_contract.md: topics, types, units,
stamps). Lockstep (default): publish sample k, wait for the ValveCommand stamped like it,
integrate, go on. ``--realtime``: publish a sample every 1 ms of its own clock, stamped with that
clock, and apply the newest command (zero-order hold), or 0 V once it is older than STALE_S, as
the contract asks of a driver. Prints one JSON line with what happened,
then exits. Usage: standin_driver.py N [--realtime] [-v]
"""
import json
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ValveCommand
from sensor_msgs.msg import JointState

from hydroexo_control.ros import topics as T

N = int(sys.argv[1]) if len(sys.argv) > 1 else 300
DT_NS, GAIN, TAU = 1_000_000, 3.0, 0.05  # rad/s per V (about the real valves), velocity lag [s]
STALE_S = 0.005  # realtime: a command older than this is not applied (valves closed), as the simulator does


def main():
    rclpy.init()
    node = rclpy.create_node("standin_driver")
    q = np.array([-2.2, 0.3, -0.2])
    got = {}
    pubs = [node.create_publisher(t, n, T.QOS) for t, n in
            ((JointState, T.JOINT_STATES), (ActuatorState, T.ACTUATOR_STATE), (WrenchStamped, T.WRENCH))]
    arrived = {"at": None}

    def on_command(m):
        got[T.stamp_ns(m.header)] = np.array(m.u)
        arrived["at"] = time.monotonic()

    sub = node.create_subscription(ValveCommand, T.VALVE_COMMAND, on_command, T.QOS)

    def connected() -> bool:
        """Every link of the graph is matched: intent and motion read joint states and wrench, the
        motion node the pressures and the intent, this driver the commands."""
        return (pubs[0].get_subscription_count() >= 2 and pubs[1].get_subscription_count() >= 1
                and pubs[2].get_subscription_count() >= 2 and sub.get_publisher_count() >= 1
                and node.count_publishers(T.MOTION_INTENT) >= 1 and node.count_subscribers(T.MOTION_INTENT) >= 1)

    t0 = time.monotonic()
    while not connected():
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - t0 > 30:
            print(json.dumps({"error": "controller nodes not found"}))
            return 1
    traj_err = []
    qd = np.zeros(3)
    realtime = "--realtime" in sys.argv
    u = np.zeros(3)
    t0_ns = time.time_ns() if realtime else 0
    next_tick = time.monotonic()
    for k in range(N):
        ns = t0_ns + k * DT_NS
        js = JointState(name=["hip", "knee", "ankle"])  # a driver may order joints its own way
        js.header.stamp = T.to_stamp(ns)
        js.position, js.velocity, js.effort = q[::-1].tolist(), qd[::-1].tolist(), [0.0] * 3
        act = ActuatorState(name=["ankle", "knee", "hip"], p1=[2e7] * 3, p2=[2e7] * 3, load_force=[0.0] * 3,
                            cylinder_displacement=[0.0] * 3)
        act.header.stamp = T.to_stamp(ns)
        wr = WrenchStamped()
        wr.header.stamp, wr.header.frame_id = T.to_stamp(ns), T.WRENCH_FRAME
        for p, m in zip(pubs, (js, act, wr)):
            p.publish(m)
        if realtime:  # the machine goes on: hold the newest command one period
            next_tick += DT_NS * 1e-9
            while True:
                left = next_tick - time.monotonic()
                rclpy.spin_once(node, timeout_sec=max(0.0, min(left, 0.0005)))
                if left <= 0:
                    break
            fresh = arrived["at"] is not None and time.monotonic() - arrived["at"] <= STALE_S
            u = got[max(got)] if got and fresh else np.zeros(3)
        else:
            t_wait = time.monotonic()
            while ns not in got:
                rclpy.spin_once(node, timeout_sec=0.05)
                if time.monotonic() - t_wait > 10:
                    print(json.dumps({"error": f"no command for sample {k}", "answered": len(got)}))
                    return 1
            u = got[ns]
        qd = qd + DT_NS * 1e-9 / TAU * (GAIN * u - qd)
        q = q + DT_NS * 1e-9 * qd
        x2d = np.array([-2.0, 0.5, 0.0]) + 0.2 * np.sin(np.pi / 2 * (k * DT_NS * 1e-9) - np.pi / 2)
        traj_err.append(np.abs(q - x2d).max())
        if "-v" in sys.argv and k % 50 == 0:
            print(k, np.round(q - x2d, 4), np.round(u, 3), file=sys.stderr)
    print(json.dumps({"samples": N, "answered": len(got),
                      "stamps_match": sorted(got) == [t0_ns + k * DT_NS for k in range(N)],
                      "max_error_rad": float(max(traj_err)), "final_error_rad": float(traj_err[-1])}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
