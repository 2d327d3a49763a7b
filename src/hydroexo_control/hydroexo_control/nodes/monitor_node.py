"""hydroexo_monitor: live status line, recording of every /hydroexo topic, and the run summary.

The summary (``summary.json``) has the experiment runner's metrics schema, computed by the same
function from the samples seen on the topics, plus the plant's timing statistics. It is written
when the plant reports its last sample, or — for whatever was run — on Ctrl-C/SIGTERM.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ControllerState, MotionIntent, PlantReport, PlantTruth, ValveCommand
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hydroexo_sim.config import Field

from ..controllers import nominal_theta_q
from ..ros import topics as T
from ..ros.conversions import plant_report_from_msg
from ..ros.params import COMMON, read_node_parameters
from ..ros.run_config import resolve_run
from ..ros.runtime import hosted_nodes, run_node
from ..ros.wire import Decoder
from ..runs.metrics import hydraulics_metrics, run_metrics
from ..runs.record import series_from_samples

SCHEMA = COMMON | {
    "record_dir": Field("str", "rosbag2 (MCAP) output folder; empty = do not record", default=""),
    "summary_path": Field("str", "where to write summary.json; empty = do not write", default=""),
    "status_period_s": Field("float", "status line period [s] (wall clock); 0 = silent", ge=0.0, default=1.0),
    "drain_period_s": Field("float", "how often the queued messages are taken and recorded [s] (wall clock); "
                            "short, so that sharing a process with the control loop it never blocks it "
                            "for long; the readers keep 5000 samples", gt=0.0, le=2.0, default=0.002),
    "niceness": Field("int", "added to the process's nice value at start (0: unchanged), so that on a small "
                      "machine the control loop wins the CPU over recording; only applied when the "
                      "monitor has a process of its own", ge=0, le=19, default=10),
}

_TYPES = {T.JOINT_STATES: JointState, T.ACTUATOR_STATE: ActuatorState, T.WRENCH: WrenchStamped,
          T.PLANT_TRUTH: PlantTruth, T.MOTION_INTENT: MotionIntent, T.VALVE_COMMAND: ValveCommand,
          T.CONTROLLER_STATE: ControllerState, T.DIAGNOSTICS: DiagnosticArray, T.PLANT_REPORT: PlantReport}
_DECODED_LIVE = (T.DIAGNOSTICS, T.PLANT_REPORT)  # rare messages, decoded as they come


class MonitorNode(Node):
    ends_run = True  # the process hosting it may end when it is finished

    def __init__(self):
        super().__init__("hydroexo_monitor", automatically_declare_parameters_from_overrides=True)
        self.p = read_node_parameters(self, SCHEMA)
        self.run = resolve_run(self.p)
        self.finished, self.exit_code = False, 0
        self.samples: dict[int, dict] = {}
        # per topic, the CDR bytes in arrival order: bytes are not tracked by the garbage collector,
        # (topic, bytes) tuples would be — 7000 more per second for every full collection to walk
        self.raw: dict[str, list[bytes]] = {topic: [] for topic in _TYPES}
        self.decoders = {topic: Decoder(typ) for topic, typ in _TYPES.items() if topic not in _DECODED_LIVE}
        self.truth_seen = False
        self.f_sq, self.f_n, self.last_ns = [0.0, 0.0, 0.0], 0, None  # running Σ F², count, newest stamp
        self.last_controller_state = None
        self.node_faults: dict[str, str] = {}
        self.fault = ""
        self.final_stamp = None
        self.final_seen_at = None
        self.plant_timing: dict = {}
        self.plant_events: dict | None = None  # the hydraulic events of the plant's newest report
        self.plant_flow_law = ""
        self.saturation_count = 0
        self.recorder = None
        if self.p["record_dir"]:
            from ..recording import BagRecorder

            self.recorder = BagRecorder(Path(self.p["record_dir"]), T.TOPICS)
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.t_wall0 = time.monotonic()
        self._status_last = (0, time.monotonic())
        if self.p["niceness"] and hosted_nodes() == ["hydroexo_monitor"]:  # never the control loop's process
            os.nice(self.p["niceness"])
        # The readers live on a tap node that no executor spins: nothing wakes this process per
        # message (at 1 kHz that is ~7000 wake-ups/s); a timer takes whatever queued every drain
        # period and handles it in receive order.
        self.tap = Node("hydroexo_monitor_tap", context=self.context, start_parameter_services=False)
        self.readers = [(topic, self.tap.create_subscription(typ, topic, lambda _m: None, T.QOS_RECORD, raw=True))
                        for topic, typ in _TYPES.items()]
        self.create_timer(self.p["drain_period_s"], self.drain, clock=self.wall)
        if self.p["status_period_s"] > 0:
            self.create_timer(self.p["status_period_s"], self.print_status, clock=self.wall)
        self.create_timer(0.2, self.check_final, clock=self.wall)

    # ------------------------------------------------------------------ data
    def drain(self):
        """Take every queued message of every reader (raw CDR bytes) and hand them to :meth:`on_raw`
        in the order they were received (the bag's log time is the DDS receive time, as rosbag2's)."""
        batch = []
        for topic, sub in self.readers:
            while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                batch.append((taken[1]["received_timestamp"], topic, taken[0]))
        batch.sort(key=lambda m: m[0])
        truths = []
        for recv_ns, topic, data in batch:
            self.on_raw(topic, data, recv_ns)
            if topic == T.PLANT_TRUTH:
                truths.append(data)
        if truths and not self.finished:
            # only the plant's last message of a run says finished (or fault): decode the newest one
            msg = self.decoders[T.PLANT_TRUTH](truths[-1])
            # a fault report carries no pose; any truth before it did
            self.truth_seen = self.truth_seen or len(truths) > 1 or not msg.fault
            if msg.fault:
                self.fault = msg.fault_reason
            if msg.finished and self.final_stamp is None:
                self.final_stamp, self.final_seen_at = T.stamp_ns(msg.header), time.monotonic()

    def on_raw(self, topic: str, data: bytes, recv_ns: int):
        """Record, and keep the bytes: messages are decoded in bulk at the end (a 1 kHz graph sends
        ~7000 messages/s). Live, only the wrench (running RMS) and diagnostics are decoded;
        :meth:`drain` decodes the newest plant truth."""
        if self.finished:  # the summary is written and the bag closed: late messages are not part of the run
            return
        if self.recorder is not None:
            self.recorder.write(topic, data, recv_ns)
        if topic == T.WRENCH:
            w = self.decoders[T.WRENCH](data)
            self.last_ns, f, tau = T.stamp_ns(w.header), w.wrench.force, w.wrench.torque
            fx, fy, tz = f.x, f.y, tau.z
            sq = self.f_sq
            sq[0] += fx * fx
            sq[1] += fy * fy
            sq[2] += tz * tz
            self.f_n += 1
        elif topic == T.PLANT_REPORT:
            if self.plant_timing.get("final") is True:
                return  # the plant's final report is its account of the run
            report = deserialize_message(data, PlantReport)
            self.plant_timing, self.plant_events = plant_report_from_msg(report)
            self.plant_flow_law = report.flow_law
            if self.plant_timing["final"] and self.final_stamp is None:
                # the run's end when no plant truth is published (publish_truth false, or a
                # driver that reports its end this way): after the last wrench seen
                if self.plant_timing["fault"] and not self.fault:
                    self.fault = self.plant_timing["fault"]
                self.final_stamp = self.last_ns or 0
                self.final_seen_at = time.monotonic()
            return
        elif topic == T.DIAGNOSTICS:
            msg = deserialize_message(data, DiagnosticArray)
            for st in msg.status:
                if st.name != "hydroexo_plant" and st.level == b"\x02" and self.final_stamp is None:
                    self.node_faults.setdefault(st.name, st.message)  # a controller node's ERROR during the run
            return
        elif topic == T.CONTROLLER_STATE:
            self.last_controller_state = data
        self.raw[topic].append(data)

    def ingest(self):
        """Decode the buffered messages into per-stamp samples."""
        raw, self.raw = self.raw, {topic: [] for topic in _TYPES}
        # A sample may be answered twice: during a stale-data fault the motion node answers safe at
        # once and for real when the sample is complete; after a realtime run its watchdog answers
        # the last sample safe once more. Keep the answer the plant applied: in lockstep the first
        # (it steps on it), in realtime the latest non-safe one (each tick takes the newest command;
        # the end-of-run answer comes after the last tick).
        lockstep = self.run.mode == "lockstep"
        for topic, data in ((topic, data) for topic, items in raw.items() for data in items):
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
                    continue  # keep the answer the plant applied (see above)
                slot["u"] = np.array(msg.u)
            elif topic == T.MOTION_INTENT:
                slot["x_m"], slot["theta_f"] = np.array(msg.x_m), np.array(msg.theta_f)
            elif topic == T.CONTROLLER_STATE:
                if "q_ref" in slot and (lockstep or msg.fault):
                    continue  # as for the command
                slot["q_ref"], slot["theta_q"], slot["theta_o"] = (np.array(msg.q_m_hat), np.array(msg.theta_q),
                                                                  np.array(msg.theta_q_observer))
                self.saturation_count = msg.saturation_count
            elif topic == T.PLANT_TRUTH and not msg.fault:
                slot["x_h"], slot["x_e"] = np.array(msg.x_h), np.array(msg.x_e)

    def series(self) -> dict:
        """The run's record from the samples seen (the batch runner's record, :mod:`..runs.record`)."""
        keys = ("q", "p1", "p2", "f", "u", "q_ref", "theta_q", "theta_o", "x_h", "x_e")
        need = keys + (("x_m", "theta_f") if self.run.spec.high_level is not None else ())
        if not self.truth_seen:  # a hardware driver publishes no ground truth
            need = tuple(k for k in need if k not in ("x_h", "x_e"))
        return series_from_samples(self.run.scenario, self.samples, need, relative_time=self.run.mode == "realtime")

    # ------------------------------------------------------------------ status and end
    def print_status(self):
        if self.finished:
            return
        if self.f_n == 0:
            print("[monitor] waiting for the first sample ...", flush=True)
            return
        n_now, t_now = self.f_n, time.monotonic()
        n_prev, t_prev = self._status_last
        self._status_last = (n_now, t_now)
        rate = (n_now - n_prev) / (t_now - t_prev) if t_now > t_prev else 0.0
        f_rms = np.sqrt(np.array(self.f_sq) / self.f_n)
        err = "-"
        if self.last_controller_state is not None:
            e = self.decoders[T.CONTROLLER_STATE](self.last_controller_state).tracking_error
            err = "[" + ", ".join(f"{x:.2e}" for x in e) + "] rad"
        print(f"[monitor] t = {self.last_ns * 1e-9:7.3f} s | F_rms = [{f_rms[0]:.3g} N, {f_rms[1]:.3g} N, {f_rms[2]:.3g} N m]"
              f" | tracking error {err} | {rate:6.0f} samples/s | faults: {self._faults() or 'none'}", flush=True)

    def _faults(self) -> str:
        parts = ([f"plant: {self.fault}"] if self.fault else []) + [f"{n}: {m}" for n, m in self.node_faults.items()]
        return "; ".join(parts)

    def check_final(self):
        # lockstep: the motion node answers the last sample within milliseconds of the plant's report
        if self.final_stamp is None or self.finished:
            return
        if self.fault or time.monotonic() - self.final_seen_at > 0.5:
            self.finalize(interrupted=False)

    def finalize(self, interrupted: bool):
        if self.finished:
            return
        self.finished = True
        self.ingest()
        s = self.series()
        low = self.run.spec.low_level
        theta_nom = nominal_theta_q(self.run.nominal) if low in ("c2", "c3") else None
        hydraulics = None
        if self.plant_events is not None:
            plant_params = self.run.nominal.params  # the machine's constants; flow law as the plant reported it
            hydraulics = hydraulics_metrics(self.plant_events, plant_params) | {
                "flow_law": self.plant_flow_law or plant_params.flow_law}
        metrics = run_metrics(self.run.scenario, self.run.spec, s, self.fault or None, theta_nom,
                              self.saturation_count, hydraulics) if s["t"].size else {"label": self.run.spec.label,
                                                                                      "stable": False}
        summary = {"scenario": self.run.scenario.name, "description": self.run.scenario.description,
                   "mode": self.run.mode, "interrupted": interrupted, "runs": [metrics],
                   "timing": self.plant_timing, "samples": int(s["t"].size), "node_faults": self.node_faults,
                   "wall_time_s": time.monotonic() - self.t_wall0}
        if self.recorder is not None:
            summary["bag"] = {"path": self.p["record_dir"], "counts": dict(self.recorder.counts)}
            self.recorder.close()
        if self.p["summary_path"]:
            path = Path(self.p["summary_path"])
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(_finite(summary), indent=2, default=_json_default, allow_nan=False))
            os.replace(tmp, path)
            print(f"[monitor] summary written to {path}", flush=True)
        if self.p["status_period_s"] > 0 and s["t"].size:
            m = metrics
            print(f"[monitor] {m['label']}: stable={m['stable']} F_rms={_fmt(m['force_rms'])} "
                  f"track_rms={_fmt(m['track_rms'])} u_peak={_fmt(m['u_peak'])}"
                  + (f" fault: {self.fault}" if self.fault else ""), flush=True)

    def close(self):
        self.drain()
        self.finalize(interrupted=self.final_stamp is None)
        self.tap.destroy_node()


def _finite(x):
    """NaN/Inf -> None, recursively (JSON has no NaN; safe-state samples carry NaN internals)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


def _fmt(v):
    return "[" + ", ".join("-" if x is None else f"{x:.3g}" for x in v) + "]"


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    raise TypeError(f"not JSON serializable: {type(x)}")


def main(args=None) -> int:
    return run_node(MonitorNode, "hydroexo_monitor", args)


if __name__ == "__main__":
    sys.exit(main())
