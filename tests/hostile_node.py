"""A hostile (or careless) publisher on a running graph, for the tests of trust on the wire.

    hostile_node.py MODE [N]

It listens to the plant's joint states and, for the first N samples it sees (default 3), sends:
  malformed       a JointState with two positions, stamped like the sample
  shadow          the sample's JointState with q + 0.05 rad, same stamp (a second 'plant')
  forge_command   a ValveCommand of 5 V stamped like the sample (racing the motion node)
It prints "hostile ready" once subscribed and matched to every reader and "hostile done K" after K messages, then keeps
running (its publishers stay in the graph) until SIGINT.
"""
import sys

import rclpy
from hydroexo_msgs.msg import ValveCommand
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from hydroexo_control.ros import topics as T


def main() -> int:
    mode = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    rclpy.init()
    node = rclpy.create_node("hostile_publisher")
    js_pub = node.create_publisher(JointState, T.JOINT_STATES, T.QOS)
    cmd_pub = node.create_publisher(ValveCommand, T.VALVE_COMMAND, T.QOS)
    sent = [0]

    def on_sample(m: JointState) -> None:
        if sent[0] >= n:
            return
        if mode == "malformed":
            bad = JointState(name=["ankle", "knee"], position=[0.0, 0.5], velocity=[0.0, 0.0], effort=[0.0, 0.0])
            bad.header = m.header
            js_pub.publish(bad)
        elif mode == "shadow":
            m.position = [q + 0.05 for q in m.position]
            js_pub.publish(m)
        elif mode == "forge_command":
            c = ValveCommand(name=["ankle", "knee", "hip"], u=[5.0, 5.0, 5.0], saturated=[False] * 3, sequence=1)
            c.header = m.header
            cmd_pub.publish(c)
        sent[0] += 1
        if sent[0] == n:
            print(f"hostile done {n}", flush=True)

    sub = node.create_subscription(JointState, T.JOINT_STATES, on_sample, T.QOS_RECORD)

    def matched() -> bool:
        # a message sent before discovery has matched a reader is lost for it (volatile): under load
        # the first malformed ones used to reach only some nodes. Wait for the plant, and for our
        # publishers to reach every reader the graph shows on their topics (our own included).
        return (sub.get_publisher_count() >= 1
                and js_pub.get_subscription_count() >= node.count_subscribers(T.JOINT_STATES)
                and cmd_pub.get_subscription_count() >= node.count_subscribers(T.VALVE_COMMAND))

    while rclpy.ok() and not matched():
        rclpy.spin_once(node, timeout_sec=0.05)
    print("hostile ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
