"""Message conversions: lossless, and a message filled in place equals a fresh one (the nodes reuse
their messages every sample, so nothing of the previous sample may survive)."""
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from hydroexo_control.controllers.cascade import MotionCommand
from hydroexo_control.controllers.differentiator import DesiredTrajectory
from hydroexo_control.controllers.intent import IntentOutput
from hydroexo_control.controllers.types import LowLevelOutput
from hydroexo_control.ros import conversions as C
from hydroexo_sim.interfaces import Measurements


def _same(a, b, path=""):
    """Field-by-field equality, NaN equal to NaN (serialized bytes hold uninitialized padding)."""
    assert type(a) is type(b), path
    if hasattr(a, "get_fields_and_field_types"):
        for name in a.get_fields_and_field_types():
            _same(getattr(a, name), getattr(b, name), f"{path}.{name}")
    elif isinstance(a, (str, bytes, bool, int)):
        assert a == b, path
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=path)


def _roundtrip(m):
    return deserialize_message(serialize_message(m), type(m))


def _meas(rng, t):
    return Measurements(t, *(rng.normal(size=3) for _ in range(2)), rng.uniform(1e6, 4e7, 3), rng.uniform(1e6, 4e7, 3),
                        rng.normal(scale=30, size=3))


def _cmd(rng, t, arc: bool):
    ref = DesiredTrajectory(*(rng.normal(size=3) for _ in range(4)))
    diag = {"observer_velocity": rng.normal(size=3), "z3": rng.normal(size=3), "z4": rng.normal(size=3),
            "P_Ld": rng.normal(size=3)} if arc else {}
    u = rng.uniform(-10, 10, 3)
    return MotionCommand(t, u, ref, LowLevelOutput(t, u, u, np.array([True, False, True]), rng.normal(size=3), diag))


def test_messages_filled_in_place_equal_fresh_ones():
    rng = np.random.default_rng(2)
    js_etc = intent = cmd_msg = state = truth = None
    for k, arc in enumerate([True, False, True, False]):  # C2/C3 then C1: fields must not carry over
        ns = 10**9 * k + 123
        meas = _meas(rng, ns * 1e-9)
        extra = [rng.normal(size=3) for _ in range(3)]
        fresh = C.measurement_msgs(ns, meas, *extra)
        js_etc = C.measurement_msgs(ns, meas, *extra, js_etc)
        for a, b in zip(fresh, js_etc):
            _same(_roundtrip(a), _roundtrip(b))
        got = C.measurements_from_msgs(*js_etc)
        for name in ("q", "qd", "p1", "p2", "f_hm"):
            np.testing.assert_array_equal(getattr(got, name), getattr(meas, name))
        assert got.t == ns * 1e-9

        out = IntentOutput(meas.t, *(rng.normal(size=3) for _ in range(4)), rng.normal(size=6), False)
        intent = C.intent_msg(ns, out, intent)
        _same(_roundtrip(intent), _roundtrip(C.intent_msg(ns, out)))
        np.testing.assert_array_equal(C.q_m_from_intent(intent), out.q_m)

        cmd = _cmd(rng, meas.t, arc)
        cmd_msg = C.valve_command_msg(ns, cmd.u, cmd.low_level.saturated, k, msg=cmd_msg)
        _same(_roundtrip(cmd_msg), _roundtrip(C.valve_command_msg(ns, cmd.u, cmd.low_level.saturated, k)))
        np.testing.assert_array_equal(C.u_from_valve_command(cmd_msg), cmd.u)

        th = (rng.normal(size=17), rng.normal(size=17)) if arc else (None, None)
        fault = "" if arc else "a fault"
        state = C.controller_state_msg(ns, "c3" if arc else "c1", cmd, *th, k, fault, msg=state)
        fresh_state = C.controller_state_msg(ns, "c3" if arc else "c1", cmd, *th, k, fault)
        _same(_roundtrip(state), _roundtrip(fresh_state))
        if not arc:
            assert np.isnan(_roundtrip(state).z3).all() and _roundtrip(state).fault_reason == "a fault"

        truth = C.plant_truth_msg(ns, rng.normal(size=3), rng.normal(size=3), finished=bool(k % 2), msg=truth)
        again = C.plant_truth_msg(ns, np.asarray(truth.x_h), np.asarray(truth.x_e), finished=bool(k % 2))
        _same(_roundtrip(truth), _roundtrip(again))
