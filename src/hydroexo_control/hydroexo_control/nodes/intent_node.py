"""hydroexo_intent: the high level (FARC/FDRC, eqs. (7)–(12)) as a node.

Subscribes to joint states and the wrench, and for every complete sample publishes the motion
intent (x_m, q_m = invkine(x_m), the force integral, θ̂_F) stamped like the sample. For a scenario
whose trajectory drives the low level (Set1, high_level none) it publishes q_m = x_2d(t) instead.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import MotionIntent
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..controllers.intent import IntentOutput
from ..experiments.runner import build_intent
from ..interfaces import MeasurementError
from ..model import WorkspaceError
from ..ros import topics as T
from ..ros.conversions import intent_msg, measurements_from_msgs
from ..ros.params import COMMON, read_node_parameters
from ..ros.run_config import resolve_run
from ..ros.runtime import run_node
from ..ros.sync import StampSynchronizer


class IntentNode(Node):
    def __init__(self):
        super().__init__("hydroexo_intent", automatically_declare_parameters_from_overrides=True)
        self.p = read_node_parameters(self, COMMON)
        self.run = resolve_run(self.p)
        self.intent = build_intent(self.run.scenario, self.run.spec, self.run.gains, self.run.nominal)
        self.finished, self.exit_code = False, 0
        self.active = False
        self.sync = StampSynchronizer((T.JOINT_STATES, T.WRENCH))  # the high level needs no pressures
        self.pub = self.create_publisher(MotionIntent, T.MOTION_INTENT, T.QOS)
        for typ, topic in ((JointState, T.JOINT_STATES), (WrenchStamped, T.WRENCH)):
            self.create_subscription(typ, topic, lambda msg, topic=topic: self.on_message(topic, msg), T.QOS)

    def on_message(self, topic, msg):
        done = self.sync.add(topic, T.stamp_ns(msg.header), msg)
        if done is None:
            return
        ns, msgs = done
        try:
            meas = measurements_from_msgs(msgs[T.JOINT_STATES], None, msgs[T.WRENCH])
        except MeasurementError as exc:
            self.get_logger().error(f"rejected sample at {ns * 1e-9:.3f} s: {exc}", throttle_duration_sec=1.0)
            return
        model = self.run.nominal
        if self.intent is None:  # the scenario's trajectory is the motion intent (Set1)
            q_m = self.run.scenario.trajectory(meas.t)
            z = np.zeros(3)
            out = IntentOutput(meas.t, model.contact_pose(q_m), q_m, z, z, np.zeros(6), False)
        else:
            if not self.active:
                self.intent.reset(model.contact_pose(meas.q), meas.t)
                self.active = True
            try:
                out = self.intent.update(meas.t, meas)
            except WorkspaceError as exc:
                self.get_logger().error(f"intent outside the workspace: {exc}", throttle_duration_sec=1.0)
                return
        self.pub.publish(intent_msg(ns, out))

    def close(self):
        """Nothing to release."""


def main(args=None) -> int:
    return run_node(IntentNode, "hydroexo_intent", args)


if __name__ == "__main__":
    raise SystemExit(main())
