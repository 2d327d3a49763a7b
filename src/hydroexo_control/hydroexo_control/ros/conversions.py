"""Messages <-> the controllers' plain-Python types. Lossless (float64 throughout), no control logic."""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import WrenchStamped
from hydroexo_msgs.msg import ActuatorState, ControllerState, MotionIntent, PlantReport, PlantTruth, ValveCommand
from sensor_msgs.msg import JointState

from hydroexo_sim.interfaces import JOINT_NAMES, Measurements

from ..validation import MeasurementError
from .topics import WRENCH_FRAME, set_stamp, stamp_ns

if TYPE_CHECKING:
    from ..controllers.cascade import MotionCommand
    from ..controllers.intent import IntentOutput

__all__ = ["measurement_msgs", "measurements_from_msgs", "intent_msg", "q_m_from_intent", "valve_command_msg",
           "u_from_valve_command", "controller_state_msg", "plant_truth_msg",
           "plant_report_msg", "plant_report_from_msg", "REPORT_EVENT_FIELDS", "joint_order", "joint_positions"]


def _arr(values: npt.ArrayLike, name: str, n: int = 3) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.shape != (n,):
        raise MeasurementError(f"{name} must have {n} elements, got {a.size}")
    return a


def measurement_msgs(ns: int, meas: Measurements, torque: npt.ArrayLike, load_force: npt.ArrayLike, displacement: npt.ArrayLike,
                     out: Sequence[Any] | None = None) -> tuple[Any, Any, Any]:
    """(JointState, ActuatorState, WrenchStamped) of one sample, all stamped ``ns``.

    ``out``: three messages of these types — a tuple returned by an earlier call, or
    ``ros.wire.WireMessage``s made from one — filled in place and returned.
    """
    if out is None:
        js, act, wr = JointState(), ActuatorState(), WrenchStamped()
        js.name, act.name, wr.header.frame_id = list(JOINT_NAMES), list(JOINT_NAMES), WRENCH_FRAME
    else:
        js, act, wr = out
    for m in (js, act, wr):
        set_stamp(m, ns)
    js.position, js.velocity, js.effort = (np.asarray(v, float).tolist() for v in (meas.q, meas.qd, torque))
    act.p1, act.p2 = meas.p1.tolist(), meas.p2.tolist()
    act.load_force, act.cylinder_displacement = np.asarray(load_force, float).tolist(), np.asarray(displacement, float).tolist()
    f = wr.wrench
    f.force.x, f.force.y, f.torque.z = (float(v) for v in meas.f_hm)
    return js, act, wr


def joint_order(js: Any) -> list[int]:
    """Indices of ankle, knee, hip in a JointState: by name when names are given (a driver may
    order its joints its own way), else the first three. A missing joint or a position count that
    does not match the names is a :class:`MeasurementError`."""
    order = [0, 1, 2]
    if js.name:
        try:
            order = [list(js.name).index(n) for n in JOINT_NAMES]
        except ValueError:
            raise MeasurementError(f"joint_states names {list(js.name)} must contain {list(JOINT_NAMES)}") from None
    if len(js.position) != len(js.name or order):
        raise MeasurementError(f"joint_states has {len(js.position)} positions for {len(js.name or order)} joints")
    return order


def joint_positions(js: Any) -> np.ndarray:
    """q (3,) [rad] of a JointState, ankle, knee, hip (:func:`joint_order`)."""
    return _arr(np.asarray(js.position, float)[joint_order(js)], "joint_states.position")


def measurements_from_msgs(js: JointState, act: ActuatorState | None, wr: WrenchStamped) -> Measurements:
    """The controllers' Measurements from the three measurement messages of one stamp.

    ``act`` may be None for a consumer that needs no pressures (the high level): p1, p2 are NaN then.

    Joints are taken in the message's name order when names are given (a driver may order them
    differently); a wrong length or a missing joint is a :class:`MeasurementError`.
    """
    order = joint_order(js)
    if len(js.velocity) != len(js.position):
        raise MeasurementError(f"joint_states has {len(js.position)} positions, {len(js.velocity)} velocities "
                               f"for {len(js.name or order)} joints")
    q = _arr(np.asarray(js.position, float)[order], "joint_states.position")
    qd = _arr(np.asarray(js.velocity, float)[order], "joint_states.velocity")
    f = np.array([wr.wrench.force.x, wr.wrench.force.y, wr.wrench.torque.z])
    if act is None:
        p1 = p2 = np.full(3, np.nan)
    else:
        p1, p2 = _arr(act.p1, "actuator_state.p1"), _arr(act.p2, "actuator_state.p2")
    return Measurements(stamp_ns(js.header) * 1e-9, q, qd, p1, p2, f)


def _f64(x: npt.ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def intent_msg(ns: int, out: IntentOutput, msg: MotionIntent | None = None) -> MotionIntent:
    """MotionIntent of one intent output (``msg``: filled in place when given)."""
    m = set_stamp(msg if msg is not None else MotionIntent(), ns)
    m.x_m, m.q_m, m.force_integral = _f64(out.x_m), _f64(out.q_m), _f64(out.x1)
    m.theta_f, m.z1 = _f64(out.theta_f), _f64(out.z1)
    return m


def q_m_from_intent(msg: MotionIntent) -> np.ndarray:
    return _arr(msg.q_m, "motion_intent.q_m")


def valve_command_msg(ns: int, u: npt.ArrayLike, saturated: Iterable[bool | np.bool_], sequence: int, safe_state: bool = False,
                      msg: ValveCommand | None = None) -> ValveCommand:
    """ValveCommand answering sample ``ns`` (``msg``: filled in place when given)."""
    m = set_stamp(msg if msg is not None else ValveCommand(), ns)
    if not m.name:
        m.name = list(JOINT_NAMES)
    m.u = np.asarray(u, float).tolist()
    m.saturated = [bool(s) for s in saturated]
    m.sequence = int(sequence) & 0xFFFFFFFF
    m.safe_state = bool(safe_state)
    return m


def u_from_valve_command(msg: ValveCommand) -> np.ndarray:
    return _arr(msg.u, "valve_command.u")


_NAN3, _NAN17 = np.full(3, np.nan), np.full(17, np.nan)


def controller_state_msg(ns: int, kind: str, cmd: MotionCommand, theta_q: npt.ArrayLike | None = None,
                         theta_o: npt.ArrayLike | None = None, saturation_count: int = 0,
                         fault: str = "", msg: ControllerState | None = None) -> ControllerState:
    """ControllerState of one motion-stage sample (ARC internals where the law has them; NaN where
    not). ``msg``: filled in place when given."""
    m = set_stamp(msg if msg is not None else ControllerState(), ns)
    m.low_level = kind
    ref, out = cmd.reference, cmd.low_level
    m.q_m_hat, m.qd_m_hat = _f64(ref.q), _f64(ref.qd)
    m.tracking_error = _f64(out.tracking_error)
    d = out.diagnostics
    m.observer_velocity = _f64(d["observer_velocity"]) if "observer_velocity" in d else _NAN3
    if "z3" in d:
        m.z3, m.z4, m.load_force_desired = _f64(d["z3"]), _f64(d["z4"]), _f64(d["P_Ld"])
    else:
        m.z3 = m.z4 = m.load_force_desired = _NAN3
    m.theta_q = _f64(theta_q) if theta_q is not None else _NAN17
    m.theta_q_observer = _f64(theta_o) if theta_o is not None else _NAN17
    m.saturation_count = int(saturation_count) & 0xFFFFFFFF
    m.fault, m.fault_reason = bool(fault), fault
    return m


def plant_truth_msg(ns: int, x_h: npt.ArrayLike, x_e: npt.ArrayLike, fault: str = "", finished: bool = False,
                    msg: PlantTruth | None = None) -> PlantTruth:
    """PlantTruth of sample ``ns`` (``msg``: filled in place when given)."""
    m = set_stamp(msg if msg is not None else PlantTruth(), ns)
    m.x_h, m.x_e = _f64(x_h), _f64(x_e)
    m.fault, m.fault_reason, m.finished = bool(fault), fault, bool(finished)
    return m


#: PlantReport array field -> the plant's hydraulic-event name (HydraulicEvents / metrics.hydraulics_metrics)
REPORT_EVENT_FIELDS = {"p_max_pa": "p_max_Pa", "p_min_pa": "p_min_Pa", "time_above_supply_s": "time_above_supply_s",
                       "relief_open_s": "relief_open_s", "relief_volume_m3": "relief_volume_m3",
                       "relief_openings": "relief_openings", "check_open_s": "check_open_s",
                       "check_volume_m3": "check_volume_m3", "check_openings": "check_openings"}
_REPORT_TIMING = {"steps": "steps", "samples_published": "samples_published", "wall_s": "wall_s",
                  "rate_hz": "rate_hz", "t_s": "t_s", "commands_received": "commands_received",
                  "late": "commands_late", "missing": "commands_missing", "stale_ticks": "stale_ticks",
                  "latency_ms_p50": "latency_ms_p50", "latency_ms_p99": "latency_ms_p99",
                  "latency_ms_max": "latency_ms_max"}


def plant_report_msg(ns: int, final: bool, fault: str, timing: dict, flow_law: str, events: dict,
                     relief_open: Iterable[bool | np.bool_]) -> PlantReport:
    """PlantReport stamped ``ns`` from the plant node's timing dict (keys of :data:`_REPORT_TIMING`;
    missing or None: 0 / NaN) and the plant's hydraulic events ({name: (6,)}); ``relief_open`` (6,) bool."""
    msg = PlantReport(final=bool(final), fault=fault, mode=str(timing.get("mode", "")), flow_law=flow_law)
    set_stamp(msg, ns)
    for key, field in _REPORT_TIMING.items():
        value = timing.get(key)
        integer = isinstance(getattr(msg, field), int)
        if value is None:
            value = 0 if integer else float("nan")
        setattr(msg, field, int(value) if integer else float(value))
    for field, name in REPORT_EVENT_FIELDS.items():
        values = np.asarray(events[name], dtype=float)
        setattr(msg, field, values.astype(np.uint32) if field.endswith("openings") else values)
    msg.relief_open = [bool(b) for b in relief_open]
    return msg


def plant_report_from_msg(msg: PlantReport) -> tuple[dict, dict]:
    """(timing, events) of a PlantReport: the plant node's timing dict (NaN latencies as None, plus
    ``mode``, ``final``, ``fault``) and {hydraulic-event name: (6,) array}."""
    timing = {"mode": msg.mode, "final": bool(msg.final), "fault": msg.fault}
    for key, field in _REPORT_TIMING.items():
        value = getattr(msg, field)
        timing[key] = None if isinstance(value, float) and not np.isfinite(value) else value
    events = {name: np.asarray(getattr(msg, field), dtype=float) for field, name in REPORT_EVENT_FIELDS.items()}
    return timing, events
