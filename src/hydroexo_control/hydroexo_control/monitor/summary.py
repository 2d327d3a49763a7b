"""``summary.json``: what the monitor says about a run, written atomically, NaN-free."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["build_summary", "trust_violations", "write_summary", "finite"]


def build_summary(scenario, mode: str, interrupted: bool, metrics: dict, timing: dict, samples: int,
                  node_faults: dict, wall_time_s: float, bag: dict | None = None) -> dict[str, Any]:
    """The summary of one run: the experiment runner's metrics schema (``runs``: one entry), the
    plant's timing report, the count of complete samples, controller-node faults, the bag."""
    out: dict[str, Any] = {"scenario": scenario.name, "description": scenario.description, "mode": mode,
                           "interrupted": interrupted, "runs": [metrics], "timing": timing, "samples": samples,
                           "node_faults": node_faults, "wall_time_s": wall_time_s}
    if bag is not None:
        out["bag"] = bag
    return out


def trust_violations(seen: list[str], conflicts: list, plant_fault: str, node_faults: dict[str, str]) -> list[str]:
    """Everything that made the run's input untrusted, one line each: the monitor's own findings
    (``seen``: foreign publishers; ``conflicts``: two different messages for one stamp, first 20),
    then what the plant (``plant_fault``) or a controller node (``node_faults``) refused as
    untrusted input and the monitor had not found itself. The plant may stop the run on a foreign
    publisher before the monitor's periodic check has seen it: the verdict must still say so."""
    out = list(seen) + [f"two different messages for one stamp: {c}" for c in conflicts[:20]]
    reported = ([("hydroexo_plant", plant_fault)] if plant_fault else []) + list(node_faults.items())
    for who, why in reported:
        cause = why.removeprefix("untrusted input: ")
        if cause != why and cause not in out:
            out.append(f"{who}: {why}")
    return out


def finite(x):
    """NaN/Inf -> None, recursively (JSON has no NaN; safe-state samples carry NaN internals)."""
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_summary(path: Path, summary: dict) -> None:
    """Write ``summary`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(finite(summary), indent=2, allow_nan=False))
    os.replace(tmp, path)
