"""A campaign's figures: the distributions per pair, and metrics against the factors."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from .results import SUMMARY_METRICS
from .spec import CampaignSpec

__all__ = ["write_figures"]

_LABELS = {"force_rms[0]": "F_x RMS", "force_rms[1]": "F_y RMS", "force_rms[2]": "τ_z RMS",
           "track_rms[0]": "ankle tracking RMS", "track_rms[1]": "knee tracking RMS",
           "track_rms[2]": "hip tracking RMS"}


def _values(rows: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] if isinstance(r.get(key), (int, float)) and r.get(key) is not None else np.nan
                     for r in rows], dtype=float)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def write_figures(spec: CampaignSpec, rows: list[dict], pairs: list[str], folder: Path) -> list[Path]:
    """Write the figures into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    by_pair = {p: [r for r in rows if r.get("pair") == p] for p in pairs}
    colors = {p: f"C{i}" for i, p in enumerate(pairs)}

    # distributions over the stable runs, one box per pair; the stable fraction under each name
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (metric, unit) in zip(axes.ravel(), SUMMARY_METRICS.items(), strict=True):
        data, names = [], []
        for p in pairs:
            stable = [r for r in by_pair[p] if r.get("stable") is True]
            v = _values(stable, metric)
            data.append(v[np.isfinite(v) & (v > 0)])
            n = len(by_pair[p])
            names.append(f"{p}\n{len(stable)}/{n} stable")
        ax.boxplot([d if d.size else [np.nan] for d in data], whis=(5, 95), showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=8)
        ax.set_yscale("log")
        ax.set_ylabel(f"{_LABELS.get(metric, metric)} [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"campaign {spec.name}: {len(rows)} runs; boxes p25–p75, whiskers p5–p95, stable runs only")
    fig.tight_layout()
    path = folder / "distributions.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    out.append(path)

    out.append(_stability_figure(plt, spec, by_pair, colors, folder))

    plots = list(spec.plots)
    if not plots and spec.method == "grid":
        plots = [{"x": f.name, "y": "force_rms[0]", "log_x": f.kind == "logspace", "log_y": True, "title": ""}
                 for f in spec.factors]
    for plot in plots:
        out.append(_metric_against_factor(plt, spec, plot, by_pair, colors, folder))
    if spec.series_fields:
        series_path = _series_figure(plt, spec, rows, pairs, folder)
        if series_path is not None:
            out.append(series_path)
    return out


def stable_fraction_by_bin(x: np.ndarray, stable: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fraction of stable runs (``stable`` 0/1) per bin of ``x`` between ``edges``; (centres, fractions)
    with NaN for an empty bin. The last bin includes its upper edge."""
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    frac = np.array([stable[idx == i].mean() if np.any(idx == i) else np.nan for i in range(edges.size - 1)])
    return 0.5 * (edges[:-1] + edges[1:]), frac


def _stability_figure(plt: Any, spec: CampaignSpec, by_pair: dict, colors: dict, folder: Path) -> Path:
    """The fraction of stable runs against each factor (quintiles of a random factor, each value
    of a grid one), a line per pair: which factor takes a pair down."""
    n = len(spec.factors)
    cols = min(n, 4)
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(3.4 * cols, 2.6 * math.ceil(n / cols)),
                             squeeze=False)
    for ax, f in zip(axes.ravel(), spec.factors, strict=False):
        key = f"factor.{f.name}"
        for p, rows in by_pair.items():
            x = _values(rows, key)
            ok = np.isfinite(x)
            if not ok.any():
                continue
            st = np.array([r.get("stable") is True for r in rows], dtype=float)[ok]
            x = x[ok]
            levels = np.unique(x)
            if levels.size <= 12:  # a grid: each value
                frac = np.array([st[x == v].mean() for v in levels])
                ax.plot(levels, frac, "o-", color=colors[p], label=p, ms=3)
            else:
                edges = np.quantile(x, np.linspace(0, 1, 6))
                centres, frac = stable_fraction_by_bin(x, st, edges)
                ax.plot(centres, frac, "o-", color=colors[p], label=p, ms=3)
        ax.set_title(f.name, fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        if f.kind in ("log_uniform", "logspace"):
            ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    axes.ravel()[0].set_ylabel("fraction stable")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(f"campaign {spec.name}: fraction of runs that went their full length, against each factor")
    fig.tight_layout()
    path = folder / "stability.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _metric_against_factor(plt: Any, spec: CampaignSpec, plot: dict, by_pair: dict, colors: dict,
                           folder: Path) -> Path:
    x_key, y_key = f"factor.{plot['x']}", plot["y"]
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for pair, rows in by_pair.items():
        x, y = _values(rows, x_key), _values(rows, y_key)
        ok = np.array([r.get("stable") is True for r in rows], dtype=bool)
        if spec.method == "grid":  # the median over the other factors at each grid value, p5–p95 shaded
            xs = np.unique(x[ok & np.isfinite(y)])
            med = [np.median(y[ok & (x == v)]) for v in xs]
            lo = [np.percentile(y[ok & (x == v)], 5) for v in xs]
            hi = [np.percentile(y[ok & (x == v)], 95) for v in xs]
            ax.plot(xs, med, "o-", color=colors[pair], label=pair)
            if any(np.sum(ok & (x == v)) > 1 for v in xs):
                ax.fill_between(xs, lo, hi, color=colors[pair], alpha=0.15)
        else:
            ax.plot(x[ok], y[ok], "o", ms=3, alpha=0.6, color=colors[pair], label=pair)
        bad = ~ok
        if bad.any():
            ax.plot(x[bad], np.full(bad.sum(), np.nanmax(y[ok]) if ok.any() and np.isfinite(y[ok]).any() else 1.0),
                    "x", color=colors[pair], alpha=0.8, label=f"{pair}: not stable ({bad.sum()})")
    if plot["log_x"]:
        ax.set_xscale("log")
    if plot["log_y"]:
        ax.set_yscale("log")
    ax.set_xlabel(plot["x"])
    ax.set_ylabel(_LABELS.get(y_key, y_key))
    ax.set_title(plot["title"] or f"{_LABELS.get(y_key, y_key)} against {plot['x']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = folder / f"{_safe(y_key)}_vs_{_safe(plot['x'])}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _series_figure(plt: Any, spec: CampaignSpec, rows: list[dict], pairs: list[str], folder: Path) -> Path | None:
    """Δ̂1n (θ̂_F[3:6]) against x_h over time, one panel per pair and axis, a line per value of the
    first factor (the others at the nominal, scale 1, where their grid has it, else their first
    value): does the high level learn the motion?"""
    if not {"theta_f", "x_h"} <= set(spec.series_fields):
        return None
    first = spec.factors[0]

    def held(f: Any) -> float | None:
        if not f.is_grid:
            return None
        grid = f.grid_values()
        return 1.0 if f.apply == "scale" and any(math.isclose(v, 1.0) for v in grid) else grid[0]

    others = {f"factor.{f.name}": held(f) for f in spec.factors[1:]}
    chosen = [r for r in rows if all(v is None or math.isclose(r.get(k, math.nan), v) for k, v in others.items())]
    values = sorted({r[f"factor.{first.name}"] for r in chosen})
    if not values:
        return None
    fig, axes = plt.subplots(3, len(pairs), figsize=(5.5 * len(pairs), 8), sharex=True, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for j, pair in enumerate(pairs):
        for i, axis in enumerate(("x [m]", "y [m]", "θ_z [rad]")):
            ax = axes[i, j]
            ref_drawn = False
            for k, v in enumerate(values):
                r = next((r for r in chosen if r["pair"] == pair and r[f"factor.{first.name}"] == v), None)
                path = folder.parent / "series" / (r["run_id"].replace("/", "__") + ".json") if r else None
                if path is None or not path.is_file():
                    continue
                s = json.loads(path.read_text())
                t, th, xh = np.array(s["t"]), np.array(s["theta_f"]), np.array(s["x_h"])
                if not ref_drawn:
                    ax.plot(t, xh[:, i], "k--", lw=1.2, label="x_h (the human)")
                    ref_drawn = True
                ax.plot(t, th[:, 3 + i], color=cmap(k / max(1, len(values) - 1)), lw=1,
                        label=f"Δ̂1n, {first.name} = {v:.3g}")
            ax.set_ylabel(axis)
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title(pair)
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    at = ", ".join(f"{k.removeprefix('factor.')} = {v:g}" for k, v in others.items() if v is not None)
    fig.suptitle(f"campaign {spec.name}: the high level's estimate Δ̂1n against the human's motion x_h"
                 + (f" ({at})" if at else ""))
    fig.tight_layout()
    path = folder / "delta_1n_vs_x_h.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
