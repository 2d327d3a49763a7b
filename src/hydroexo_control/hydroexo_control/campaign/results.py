"""A campaign's results folder: every finished run kept, whatever stops the campaign.

``runs.jsonl`` is the journal: one JSON row per finished run, appended and flushed to disk
(``fsync``) as each run finishes, so a killed campaign keeps every finished row (a torn last
line, from a kill mid-write, is ignored). ``runs.parquet`` is rebuilt from it atomically at most
once a second while runs finish and at the end (``--resume`` and ``report`` rebuild it too); its
columns: :data:`~.tasks.HEAD`, ``factor.<name>``, then every metric flattened (``force_rms[0]``,
``hydraulics.max_pressure_Pa``, ...). ``campaign.json`` holds what defines the campaign (a resumed
one must match), ``summary.json`` the statistics per pair, ``series/`` the kept time series.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .tasks import HEAD, META

__all__ = ["compare_pairs", "ResultStore", "read_rows", "write_parquet", "summarize", "SUMMARY_METRICS"]

#: the metrics summarised per pair (p5/p50/p95 over the stable runs), with their units
SUMMARY_METRICS = {
    "force_rms[0]": "N", "force_rms[1]": "N", "force_rms[2]": "N m",
    "track_rms[0]": "rad", "track_rms[1]": "rad", "track_rms[2]": "rad",
}


def read_rows(folder: Path) -> list[dict]:
    """The journal's rows, first occurrence of each run_id (a run re-sent after a lost worker is
    recorded once); a torn last line is skipped."""
    path = Path(folder) / "runs.jsonl"
    if not path.is_file():
        return []
    rows, seen = [], set()
    with path.open("rb") as f:
        for line in f:
            try:
                row = json.loads(line)
            except ValueError:
                continue  # torn (the campaign was killed while writing it)
            if row.get("run_id") in seen:
                continue
            seen.add(row["run_id"])
            rows.append(row)
    return rows


class ResultStore:
    """Appends rows to the journal as runs finish; keeps runs.parquet and series/ up to date."""

    def __init__(self, folder: Path, parquet_every_s: float = 1.0):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.rows = read_rows(self.folder)
        self.done = {r["run_id"] for r in self.rows}
        self._journal = (self.folder / "runs.jsonl").open("ab")
        self._every = parquet_every_s
        self._written_at = 0.0
        self._dirty = False

    def add(self, row: dict) -> bool:
        """Record one finished run (False if it was recorded already)."""
        if row["run_id"] in self.done:
            return False
        series = row.pop("series", None)
        if series is not None:
            sdir = self.folder / "series"
            sdir.mkdir(exist_ok=True)
            path = sdir / (row["run_id"].replace("/", "__") + ".json")
            tmp = path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(series))
            os.replace(tmp, path)
        line = json.dumps(row, default=_jsonable, allow_nan=True).encode() + b"\n"
        self._journal.write(line)
        self._journal.flush()
        os.fsync(self._journal.fileno())
        self.rows.append(row)
        self.done.add(row["run_id"])
        self._dirty = True
        if time.monotonic() - self._written_at >= self._every:
            self.write_parquet()
        return True

    def write_parquet(self) -> None:
        if self._dirty or not (self.folder / "runs.parquet").exists():
            write_parquet(self.rows, self.folder / "runs.parquet")
        self._written_at, self._dirty = time.monotonic(), False

    def close(self) -> None:
        self.write_parquet()
        self._journal.close()


def _jsonable(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _column_type(values: list) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if not present:
        return pa.float64()
    if all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def write_parquet(rows: list[dict], path: Path) -> None:
    """All rows as one Parquet file, written to a temporary name and renamed (never half a file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names: list[str] = []
    seen: set[str] = set()
    for key in (*HEAD, *(k for r in rows for k in r)):
        if key not in seen:
            seen.add(key)
            names.append(key)
    head = [n for n in names if n in HEAD]
    factors = [n for n in names if n.startswith("factor.")]
    rest = [n for n in names if n not in HEAD and not n.startswith("factor.")]
    arrays, fields = [], []
    for name in head + factors + rest:
        values = [r.get(name) for r in rows]
        typ = _column_type(values)
        if typ == pa.string():
            values = [None if v is None else (v if isinstance(v, str) else json.dumps(v)) for v in values]
        elif typ == pa.float64():
            values = [None if v is None else float(v) for v in values]
        arrays.append(pa.array(values, type=typ))
        fields.append(pa.field(name, typ))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _percentiles(values: list[float | None]) -> dict:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"p5": None, "p50": None, "p95": None, "n": 0}
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return {"p5": float(p5), "p50": float(p50), "p95": float(p95), "n": int(x.size)}


def _cause(fault: str | None) -> str:
    """A fault's kind, for counting: its text without times and numbers."""
    if not fault:
        return ""
    import re

    text = fault.split(" (")[0]
    text = re.sub(r"^plant fault at t = [-0-9.e]+ s: ", "plant fault: ", text)
    text = re.sub(r"at t = [-0-9.e]+ s", "at t", text)
    return re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)[:120]


def summarize(rows: list[dict], pairs: list[str]) -> dict:
    """Per pair: runs, fraction stable, fault kinds, p5/p50/p95 of :data:`SUMMARY_METRICS` over
    the stable runs. The rows' factor and metric columns are compared as the results; the
    :data:`~.tasks.META` columns (time, worker) are not part of a run's result."""
    out: dict[str, Any] = {}
    for pair in pairs:
        mine = [r for r in rows if r.get("pair") == pair]
        stable = [r for r in mine if r.get("stable") is True]
        faults: dict[str, int] = {}
        for r in mine:
            if r.get("stable") is not True:
                key = _cause(r.get("fault")) or "not finite"
                faults[key] = faults.get(key, 0) + 1
        out[pair] = {
            "runs": len(mine), "stable": len(stable),
            "fraction_stable": (len(stable) / len(mine)) if mine else None,
            "faults": dict(sorted(faults.items(), key=lambda kv: -kv[1])),
            "metrics": {m: _percentiles([r.get(m) for r in stable]) | {"unit": u} for m, u in SUMMARY_METRICS.items()},
        }
    return out


def compare_pairs(rows: list[dict], pairs: list[str]) -> dict:
    """Each pair against the first, sample by sample (the same machine, wearer and disturbance):
    per :data:`SUMMARY_METRICS` entry, over the samples where both runs are stable, the fraction
    where this pair's value is lower and the p5/p50/p95 of the ratio (this pair / the first)."""
    if len(pairs) < 2:
        return {}
    by = {(r.get("sample_id"), r.get("pair")): r for r in rows}
    base, out = pairs[0], {}  # type: str, dict[str, Any]
    for pair in pairs[1:]:
        both = [(by[(s, base)], by[(s, pair)]) for (s, p) in by if p == base and (s, pair) in by
                and by[(s, base)].get("stable") is True and by[(s, pair)].get("stable") is True]
        metrics: dict[str, Any] = {}
        out[pair] = {"against": base, "samples": len(both), "metrics": metrics}
        for m in SUMMARY_METRICS:
            vals = [(a.get(m), b.get(m)) for a, b in both]
            ok = [(a, b) for a, b in vals if a is not None and b is not None and math.isfinite(a) and math.isfinite(b)
                  and a > 0]
            metrics[m] = {"fraction_lower": (sum(b < a for a, b in ok) / len(ok)) if ok else None,
                                       "ratio": _percentiles([b / a for a, b in ok])}
    return out


def result_columns(row: dict) -> dict:
    """The row without its :data:`~.tasks.META` columns: what must be equal for the same run."""
    return {k: v for k, v in row.items() if k not in META}
