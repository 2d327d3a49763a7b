"""Declared, validated node parameters (ros2_control style): unknown or invalid ones stop the node.

Every node reads its parameters from a ``ros__parameters`` YAML file (``config/ros/hydroexo.yaml``,
or the one the launcher writes for a run). The schema uses the same :class:`~hydroexo_control.config.Field`
declarations as every other config file, so the rules and messages are the same.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from hydroexo_sim.config import ConfigError, Field, check_value

__all__ = ["COMMON", "read_node_parameters", "params_file_from_argv"]

#: Parameters every hydroexo node takes (``/**`` section of the params file).
COMMON = {
    "scenario": Field("str", "scenario name (config/scenarios) or path to a scenario file", default="set3"),
    "high_level": Field("str", "farc | fdrc | none (none: the scenario's trajectory drives the low level)",
                        choices=("farc", "fdrc", "none"), default="farc"),
    "low_level": Field("str", "c1 | c2 | c3", choices=("c1", "c2", "c3"), default="c2"),
    "shank_load": Field("bool", "apply the scenario's shank load to the simulated plant", default=True),
    "mode": Field("str", "lockstep (simulated time, deterministic) | realtime (1 kHz wall clock)",
                  choices=("lockstep", "realtime"), default="lockstep"),
    "duration_s": Field("float", "run length [s]; 0 = the scenario's", ge=0.0, le=3600.0, default=0.0),
    "gains_file": Field("str", "controller gains YAML; empty = config/controllers.yaml", default=""),
}

_ROS_OWN = {"use_sim_time", "start_type_description_service"}


def params_file_from_argv(argv: Sequence[str] | None = None) -> str | None:
    """The ``--params-file`` given to this process, for error messages."""
    argv = sys.argv if argv is None else argv
    for i, a in enumerate(argv[:-1]):
        if a == "--params-file":
            return argv[i + 1]
    return None


def read_node_parameters(node: Any, schema: dict) -> dict:
    """Declare ``schema`` on ``node`` (created with automatically_declare_parameters_from_overrides),
    reject unknown names, validate every value. Raises :class:`ConfigError` naming file, node and key."""
    source = f"{params_file_from_argv() or '<command line>'} [node {node.get_name()}]"
    names = node.list_parameters([], 0).names
    given = {name: node.get_parameter(name).value for name in names if name not in _ROS_OWN}
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise ConfigError(source, unknown[0], f"unknown parameter (allowed: {', '.join(sorted(schema))})")
    out = {}
    for name, f in schema.items():
        if name in given and given[name] is not None:
            value = given[name]
            if f.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            out[name] = check_value(value, f, source, name)
        elif f.required:
            raise ConfigError(source, name, "missing" + (f" ({f.doc})" if f.doc else ""))
        else:
            out[name] = f.default
    return out
