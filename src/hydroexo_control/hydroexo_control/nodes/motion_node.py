"""hydroexo_motion: the output differentiator (13) and the low level (C1, C2 or C3) as a node.

For every sample with all of joint states, actuator state, wrench and motion intent, it publishes
the valve command and the controller state, stamped like the sample.
"""
from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ControllerState, MotionIntent, ValveCommand
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..controllers import ArcController
from ..controllers.cascade import MotionController
from ..interfaces import MeasurementError
from ..ros import topics as T
from ..ros.conversions import controller_state_msg, measurements_from_msgs, q_m_from_intent, valve_command_msg
from ..ros.params import COMMON, read_node_parameters
from ..ros.run_config import resolve_run
from ..ros.runtime import run_node
from ..ros.sync import StampSynchronizer


class MotionNode(Node):
    def __init__(self):
        super().__init__("hydroexo_motion", automatically_declare_parameters_from_overrides=True)
        self.p = read_node_parameters(self, COMMON)
        self.run = resolve_run(self.p)
        self.motion = MotionController(self.run.spec.low_level, self.run.nominal, self.run.gains)
        self.finished, self.exit_code = False, 0
        self.active = False
        self.sequence = 0
        topics = (T.JOINT_STATES, T.ACTUATOR_STATE, T.WRENCH, T.MOTION_INTENT)
        self.sync = StampSynchronizer(topics)
        self.pub_cmd = self.create_publisher(ValveCommand, T.VALVE_COMMAND, T.QOS)
        self.pub_state = self.create_publisher(ControllerState, T.CONTROLLER_STATE, T.QOS)
        for typ, topic in zip((JointState, ActuatorState, WrenchStamped, MotionIntent), topics):
            self.create_subscription(typ, topic, lambda msg, topic=topic: self.on_message(topic, msg), T.QOS)

    def on_message(self, topic, msg):
        done = self.sync.add(topic, T.stamp_ns(msg.header), msg)
        if done is None:
            return
        ns, msgs = done
        try:
            meas = measurements_from_msgs(msgs[T.JOINT_STATES], msgs[T.ACTUATOR_STATE], msgs[T.WRENCH])
            q_m = q_m_from_intent(msgs[T.MOTION_INTENT])
        except MeasurementError as exc:
            self.get_logger().error(f"rejected sample at {ns * 1e-9:.3f} s: {exc}", throttle_duration_sec=1.0)
            return
        if not self.active:  # activate on the first sample: differentiator at q_m(0), observer at q(0)
            self.motion.reset(meas, q_m)
            self.active = True
        cmd = self.motion.update(meas.t, meas, q_m)
        low = self.motion.low_level
        self.sequence += 1
        self.pub_cmd.publish(valve_command_msg(ns, cmd.u, cmd.low_level.saturated, self.sequence))
        arc = isinstance(low, ArcController)
        self.pub_state.publish(controller_state_msg(ns, self.motion.kind, cmd, low.theta if arc else None,
                                                    low.theta_o if arc else None, low.saturation_count))

    def close(self):
        """Nothing to release."""


def main(args=None) -> int:
    return run_node(MotionNode, "hydroexo_motion", args)


if __name__ == "__main__":
    raise SystemExit(main())
