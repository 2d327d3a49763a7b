"""Managed controller nodes and declared parameters, as a ROS 2 user drives them: the standard
lifecycle services, describe_parameters, set_parameters; and the launcher's use of them."""
import json
import subprocess
import sys

import pytest
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters

from hydroexo_control.ros import topics as T
from hydroexo_control.ros.lifecycle import change_state, get_state
from ros_helpers import ROOT, ros_env
from test_safety import _motion_node_and_harness

pytestmark = pytest.mark.ros  # starts ROS 2 processes (make test-fast leaves these out)


def _call(h, srv_type, name, request):
    cli = h.node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=30), name
    fut = cli.call_async(request)
    h.spin_until(fut.done)
    h.node.destroy_client(cli)
    return fut.result()


def _spin(h):
    return lambda t: h.ex.spin_once(timeout_sec=t)


def test_a_managed_node_starts_unconfigured_and_moves_through_its_states(tmp_path):
    with _motion_node_and_harness(tmp_path, autostart=False) as run:
        h = run.h
        h.spin_until(lambda: "hydroexo_motion" in h.node.get_node_names())
        assert get_state(h.node, "hydroexo_motion", _spin(h)) == "unconfigured"
        assert h.node.count_publishers(T.VALVE_COMMAND) == 0  # nothing is published before configure
        assert change_state(h.node, "hydroexo_motion", "configure", _spin(h))
        assert get_state(h.node, "hydroexo_motion", _spin(h)) == "inactive"
        assert h.pubs[T.ACTUATOR_STATE].get_subscription_count() == 0  # not subscribed, not answering yet
        assert change_state(h.node, "hydroexo_motion", "activate", _spin(h))
        h.spin_until(h.matched)
        assert not h.sample(0).safe_state
        assert change_state(h.node, "hydroexo_motion", "deactivate", _spin(h))
        assert change_state(h.node, "hydroexo_motion", "cleanup", _spin(h))
        assert get_state(h.node, "hydroexo_motion", _spin(h)) == "unconfigured"
        assert not change_state(h.node, "hydroexo_motion", "activate", _spin(h))  # not from unconfigured


def test_deactivating_the_motion_node_closes_the_valves_at_once_and_activating_resumes(tmp_path):
    """An operator deactivates the motion node mid-run: the very next sample is answered with the
    safe command (u = 0, safe_state); after activate the controller starts again from the measured
    state, as after a cleared fault (one more activation), and answers for real."""
    with _motion_node_and_harness(tmp_path) as run:
        h = run.h
        for k in range(5):
            assert not h.sample(k).safe_state
        assert change_state(h.node, "hydroexo_motion", "deactivate", _spin(h))
        for k in range(5, 9):
            c = h.sample(k)
            assert c.safe_state and list(c.u) == [0.0, 0.0, 0.0]
        assert change_state(h.node, "hydroexo_motion", "activate", _spin(h))
        c = h.sample(9)
        assert not c.safe_state
        h.spin_until(lambda: any(s.name == "hydroexo_motion" and any(kv.key == "activations" and kv.value == "2"
                                                                     for kv in s.values) for s in h.diag))
    assert "deactivate: now inactive" in run.out and "activate: now active" in run.out


def test_describe_parameters_gives_type_description_range_and_read_only(tmp_path):
    with _motion_node_and_harness(tmp_path, autostart=False) as run:
        h = run.h
        req = DescribeParameters.Request(names=["stale_reset_after_s", "low_level", "duration_s", "autostart"])
        d = {p.name: p for p in _call(h, DescribeParameters, "/hydroexo_motion/describe_parameters", req).descriptors}
        assert d["stale_reset_after_s"].type == ParameterType.PARAMETER_DOUBLE
        assert "[s]" in d["stale_reset_after_s"].description and not d["stale_reset_after_s"].read_only
        assert d["stale_reset_after_s"].floating_point_range[0].from_value == 0.0
        assert d["low_level"].read_only and "one of: c1, c2, c3" in d["low_level"].additional_constraints
        assert d["duration_s"].floating_point_range[0].to_value == 3600.0
        assert d["autostart"].type == ParameterType.PARAMETER_BOOL


def test_setting_a_read_only_or_out_of_range_parameter_is_refused_with_the_reason(tmp_path):
    with _motion_node_and_harness(tmp_path, autostart=False) as run:
        h = run.h

        def set_(name, value, kind):
            field = {ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value"}
            pv = ParameterValue(type=kind, **{field[kind]: value})
            req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
            return _call(h, SetParameters, "/hydroexo_motion/set_parameters", req).results[0]

        r = set_("low_level", "c1", ParameterType.PARAMETER_STRING)
        assert not r.successful and "read-only" in r.reason
        r = set_("stale_reset_after_s", -1.0, ParameterType.PARAMETER_DOUBLE)
        assert not r.successful and r.reason
        r = set_("stale_reset_after_s", 0.25, ParameterType.PARAMETER_DOUBLE)
        assert r.successful


def test_the_launcher_names_a_node_that_refuses_to_configure(tmp_path):
    """The motion node's own section contradicts the common one (Set1 feeds its trajectory to the
    low level, so no high level): the launcher's check of the common parameters passes, the node
    refuses to configure, and the launcher says which node and why."""
    base = yaml.safe_load((ROOT / "config/ros/hydroexo.yaml").read_text())
    base["hydroexo_motion"] = {"ros__parameters": {"scenario": "set1"}}
    params = tmp_path / "bad.yaml"
    params.write_text(yaml.safe_dump(base))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hydroexo_control.bringup", "--out", str(out), "--quiet",
                        "--params", str(params), "--duration", "0.2", "--no-record"],
                       env=ros_env(tmp_path), cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 8, r.stdout + r.stderr  # ExitCode.TRANSITION_FAILED
    assert "node hydroexo_motion refused to configure" in r.stderr and "high_level none" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"]["name"] == "TRANSITION_FAILED"
