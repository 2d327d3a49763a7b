"""A fault-injecting relay: forwards hydroexo_msgs/MotionIntent from one topic to another and drops
every message stamped at or after DROP_NS (argv: IN OUT DROP_NS). Used by the stale-data tests."""
import sys

import rclpy
from hydroexo_msgs.msg import MotionIntent

from hydroexo_control.ros import topics as T


def main():
    src, dst, drop_ns = sys.argv[1], sys.argv[2], int(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("fault_relay")
    pub = node.create_publisher(MotionIntent, dst, T.QOS)
    sub = node.create_subscription(MotionIntent, src, lambda m: T.stamp_ns(m.header) < drop_ns and pub.publish(m),
                                   T.QOS)
    said = False

    def report():  # say once when both hops are matched, so a test can wait for it
        nonlocal said
        if not said and sub.get_publisher_count() >= 1 and pub.get_subscription_count() >= 1:
            print("relay matched", flush=True)
            said = True

    node.create_timer(0.02, report)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
