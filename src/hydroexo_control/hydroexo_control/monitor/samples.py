"""The run's samples, assembled from the CDR bytes of the graph's topics (the monitor's record).

Messages are kept as bytes while the run goes (a 1 kHz graph sends ~7000 messages/s; bytes are not
tracked by the garbage collector) and decoded in bulk at the end into one slot per stamp, from
which :func:`hydroexo_control.runs.record.series_from_samples` makes the batch runner's record.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ControllerState, MotionIntent, PlantTruth, ValveCommand
from sensor_msgs.msg import JointState

from ..ros import topics as T
from ..ros.wire import Decoder
from ..runs.record import series_from_samples
from ..runs.scenario import RunSpec, Scenario

__all__ = ["SAMPLE_TYPES", "SampleLog"]

#: the topics a run's samples are made of, and their types
SAMPLE_TYPES = {T.JOINT_STATES: JointState, T.ACTUATOR_STATE: ActuatorState, T.WRENCH: WrenchStamped,
                T.PLANT_TRUTH: PlantTruth, T.MOTION_INTENT: MotionIntent, T.VALVE_COMMAND: ValveCommand,
                T.CONTROLLER_STATE: ControllerState}


class SampleLog:
    """Per-topic bytes in arrival order; :meth:`series` decodes them into the run's record.

    ``mode`` (lockstep | realtime) decides which answer of a sample answered twice is kept: the
    one the plant applied. During a stale-data fault the motion node answers safe at once and for
    real when the sample is complete; after a realtime run its watchdog answers the last sample
    safe once more. Lockstep steps on the first answer; realtime takes the newest command at its
    next tick, so the latest non-safe one (the end-of-run answer comes after the last tick).
    """

    def __init__(self, mode: str):
        self.mode = mode
        self.raw: dict[str, list[bytes]] = {topic: [] for topic in SAMPLE_TYPES}
        self.decoders = {topic: Decoder(typ) for topic, typ in SAMPLE_TYPES.items()}
        self.samples: dict[int, dict[str, Any]] = {}
        self.saturation_count = 0
        self.rejected: dict[str, int] = {}  # messages that could not be decoded or were malformed, per topic

    def add(self, topic: str, data: bytes) -> None:
        self.raw[topic].append(data)

    def ingest(self) -> None:
        """Decode the bytes kept so far into per-stamp slots (idempotent for what was ingested)."""
        raw, self.raw = self.raw, {topic: [] for topic in SAMPLE_TYPES}
        lockstep = self.mode == "lockstep"
        for topic, items in raw.items():
            for data in items:
                msg = self.decoders[topic](data)
                slot = self.samples.setdefault(T.stamp_ns(msg.header), {})
                if topic == T.JOINT_STATES:
                    slot["q"] = np.array(msg.position)
                elif topic == T.ACTUATOR_STATE:
                    slot["p1"], slot["p2"] = np.array(msg.p1), np.array(msg.p2)
                elif topic == T.WRENCH:
                    slot["f"] = np.array([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z])
                elif topic == T.VALVE_COMMAND:
                    if "u" in slot and (lockstep or msg.safe_state):
                        continue  # keep the answer the plant applied (see the class docstring)
                    slot["u"] = np.array(msg.u)
                elif topic == T.MOTION_INTENT:
                    slot["x_m"], slot["theta_f"] = np.array(msg.x_m), np.array(msg.theta_f)
                elif topic == T.CONTROLLER_STATE:
                    if "q_ref" in slot and (lockstep or msg.fault):
                        continue  # as for the command
                    slot["q_ref"], slot["theta_q"], slot["theta_o"] = (
                        np.array(msg.q_m_hat), np.array(msg.theta_q), np.array(msg.theta_q_observer))
                    self.saturation_count = msg.saturation_count
                elif topic == T.PLANT_TRUTH and not msg.fault:
                    slot["x_h"], slot["x_e"] = np.array(msg.x_h), np.array(msg.x_e)

    def series(self, scenario: Scenario, spec: RunSpec, with_truth: bool) -> dict[str, np.ndarray]:
        """The run's record (:mod:`hydroexo_control.runs.record`): the stamps that have every
        quantity the run produces (no x_m, θ̂_F without a high level; no x_h, x_e without truth)."""
        self.ingest()
        keys = ("q", "p1", "p2", "f", "u", "q_ref", "theta_q", "theta_o", "x_h", "x_e")
        need = keys + (("x_m", "theta_f") if spec.high_level is not None else ())
        if not with_truth:  # a hardware driver publishes no ground truth
            need = tuple(k for k in need if k not in ("x_h", "x_e"))
        return series_from_samples(scenario, self.samples, need, relative_time=self.mode == "realtime")
