"""Validated YAML configuration: one loader, one error type, errors that name file, key and rule.

Every parameter set of the project (model, gains, scenarios, node parameters) is declared as a
schema of :class:`Field` entries; :func:`read_section` checks a mapping against it and returns
plain Python values (floats, tuples of floats, ...). Nothing is ever silently defaulted unless the
schema says the key is optional and gives its default.
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = ["ConfigError", "Field", "read_section", "load_yaml", "config_dir", "config_path", "readonly_array"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of its physical range.

    The message always has the form ``<file>: <key>: <reason>``.
    """

    def __init__(self, source: str | os.PathLike | None, key: str, reason: str):
        self.source = str(source) if source is not None else "<dict>"
        self.key = key
        self.reason = reason
        super().__init__(f"{self.source}: {key}: {reason}")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``5e7`` (PyYAML would give a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$"),
    list("-+0123456789."),
)


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML file into a mapping; a missing file or a syntax error is a :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(path, "<file>", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError(path, "<file>", f"not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, "<file>", f"top level must be a mapping, got {type(data).__name__}")
    return data


@dataclass(frozen=True)
class Field:
    """Declaration of one configuration key.

    kind: ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"vec"`` (list of floats of length ``size``),
    ``"list"`` (any list) or ``"map"`` (a nested mapping); lists and maps are checked by the caller.
    gt/ge/lt/le: bounds applied to the value (every element for ``vec``).
    choices: allowed values for ``str``.
    default: if given (not ``REQUIRED``), the key is optional.
    doc: meaning and units, shown in error messages.
    """

    kind: str
    doc: str = ""
    size: int | None = None
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple | None = None
    default: Any = "__required__"

    @property
    def required(self) -> bool:
        return isinstance(self.default, str) and self.default == "__required__"


def _number(value: Any, source, key: str, kind: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, key, f"expected a number, got {type(value).__name__} {value!r}")
    value = float(value) if kind == "float" else value
    if not math.isfinite(value):
        raise ConfigError(source, key, f"must be finite, got {value!r}")
    return value


def _check_bounds(x: float, f: Field, source, key: str) -> None:
    rules = [(f.gt, lambda v, b: v > b, ">"), (f.ge, lambda v, b: v >= b, ">="),
             (f.lt, lambda v, b: v < b, "<"), (f.le, lambda v, b: v <= b, "<=")]
    for bound, ok, sym in rules:
        if bound is not None and not ok(x, bound):
            raise ConfigError(source, key, f"must be {sym} {bound:g}, got {x:g}" + (f" ({f.doc})" if f.doc else ""))


def check_value(value: Any, f: Field, source, key: str) -> Any:
    """Validate one value against its declaration and return it in canonical form."""
    if f.kind in ("float", "int"):
        x = _number(value, source, key, f.kind)
        if f.kind == "int" and not isinstance(x, int):
            raise ConfigError(source, key, f"expected an integer, got {value!r}")
        _check_bounds(x, f, source, key)
        return x
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {value!r}")
        return value
    if f.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {type(value).__name__} {value!r}")
        if f.choices is not None and value not in f.choices:
            raise ConfigError(source, key, f"must be one of {list(f.choices)}, got {value!r}")
        return value
    if f.kind == "vec":
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"expected a list of {f.size} numbers, got {type(value).__name__} {value!r}")
        if f.size is not None and len(value) != f.size:
            raise ConfigError(source, key, f"expected {f.size} elements, got {len(value)}")
        out = []
        for i, v in enumerate(value):
            x = _number(v, source, f"{key}[{i}]", "float")
            _check_bounds(x, f, source, f"{key}[{i}]")
            out.append(x)
        return tuple(out)
    if f.kind == "list":
        if not isinstance(value, list):
            raise ConfigError(source, key, f"expected a list, got {type(value).__name__} {value!r}")
        return value
    if f.kind == "map":
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__} {value!r}")
        return value
    raise AssertionError(f"unknown field kind {f.kind}")


def read_section(data: Any, schema: Mapping[str, Field], source=None, prefix: str = "") -> dict:
    """Check ``data`` against ``schema``: no missing, unknown, mistyped or out-of-range keys.

    Returns a new dict with every schema key present (optional ones filled with their default).
    """
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(data, dict):
        raise ConfigError(source, where, f"expected a mapping, got {type(data).__name__} {data!r}")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise ConfigError(source, prefix + str(unknown[0]),
                          f"unknown key (allowed here: {', '.join(sorted(schema))})")
    out = {}
    for name, f in schema.items():
        key = prefix + name
        if name not in data:
            if f.required:
                raise ConfigError(source, key, "missing" + (f" ({f.doc})" if f.doc else ""))
            out[name] = f.default
            continue
        out[name] = check_value(data[name], f, source, key)
    return out


def readonly_array(x):
    """A float array that cannot be modified in place (parameters are immutable)."""
    import numpy as np

    a = np.array(x, dtype=float)
    a.setflags(write=False)
    return a


def config_dir() -> Path:
    """The project's ``config/`` folder: ``$HYDROEXO_CONFIG_DIR``, the source tree, or the ament share dir."""
    env = os.environ.get("HYDROEXO_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "config" / "exoskeleton.yaml").is_file():
            return parent / "config"
    try:  # installed by colcon into <prefix>/share/hydroexo_control/config
        from ament_index_python.packages import get_package_share_directory  # type: ignore

        return Path(get_package_share_directory("hydroexo_control")) / "config"
    except Exception:  # noqa: BLE001 - not a ROS install either: say where we looked
        raise FileNotFoundError(
            "cannot find the hydroexo config/ folder; set HYDROEXO_CONFIG_DIR") from None


def config_path(*parts: str) -> Path:
    """Path of a file below :func:`config_dir`."""
    return config_dir().joinpath(*parts)


def check(condition: bool, source, key: str, reason: str) -> None:
    """Raise :class:`ConfigError` unless ``condition`` (cross-field checks)."""
    if not condition:
        raise ConfigError(source, key, reason)

