"""The paper's claims for Set1–Set4, checked against measured metrics (reproduced or not, and why)."""
from __future__ import annotations

import numpy as np

__all__ = ["evaluate_claims"]

CLAIMS = {
    "set1": "C2 tracks better than C1",
    "set2": "FARC gives a smaller interaction force than FDRC",
    "set3": "FARC+C2 gives a smaller force and a better Δ1n estimate than FARC+C1",
    "set4": "when the 2.72 kg shank load is attached, FARC+C3's interaction force stays closer to its no-load "
            "force than FARC+C1's, and C3's β1, β5 estimates move toward the loaded values",
}


def _norm(v) -> float:
    return float(np.linalg.norm(np.asarray(v, dtype=float)))


def _rms(x) -> list:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0)).tolist()


def _windowed(result, t_end: float) -> dict:
    """force, tracking and Δ̂1n − x_h RMS of one run over [0, t_end]."""
    s = result.series
    k = s["t"] <= t_end + 1e-9
    out = {"force_rms": _rms(s["f"][k]), "track_rms": _rms((s["q"] - s["q_ref"])[k])}
    if result.spec.high_level is not None:
        out["delta_1n_error_rms"] = _rms((s["theta_f"][:, 3:6] - s["x_h"])[k])
    return out


def evaluate_claims(name: str, results, loaded_beta=None, nominal_beta=None) -> dict:
    """{"claim", "reproduced", "window_s", "evidence"} for scenario ``name`` (set1..set4).

    ``results`` are the scenario's RunResults. If a run ended early (plant fault), every run is
    compared over the common window [0, first fault] and the evidence says so; a claim that holds
    only over such a window is marked ``"partial": true``.
    """
    runs = {r.spec.label: r for r in results}
    labels = {"set1": ("C1", "C2"), "set2": ("FDRC+C2", "FARC+C2"), "set3": ("FARC+C1", "FARC+C2"),
              "set4": ("FARC+C1", "FARC+C3", "FARC+C1 no-load", "FARC+C3 no-load", "FARC+C1 load at 10 s",
                       "FARC+C3 load at 10 s")}.get(name)
    out = {"claim": CLAIMS.get(name, ""), "reproduced": False, "partial": False, "window_s": None, "evidence": ""}
    if labels is None:
        out["evidence"] = "no paper claim for this scenario"
        return out
    missing = [lab for lab in labels if lab not in runs]
    if missing:
        out["evidence"] = f"not evaluable: run(s) missing: {', '.join(missing)}"
        return out
    ends = {lab: float(runs[lab].series["t"][-1]) for lab in labels}
    window = min(ends.values())
    full = all(runs[lab].fault is None for lab in labels)
    m = {lab: _windowed(runs[lab], window) for lab in labels}
    out["window_s"] = window
    note = "" if full else (f" (over the first {window:.2f} s, before " + ", ".join(
        f"{lab} faulted at {ends[lab]:.2f} s" for lab in labels if runs[lab].fault is not None) + ")")
    if name == "set1":
        a, b = m["C1"]["track_rms"], m["C2"]["track_rms"]
        ok = all(y < x for x, y in zip(a, b))
        ev = f"track RMS [rad] C1 {_fmt(a)} vs C2 {_fmt(b)} (C1/C2 = {_norm(a) / _norm(b):.3g})"
    elif name == "set2":
        a, b = m["FDRC+C2"]["force_rms"], m["FARC+C2"]["force_rms"]
        ok = all(y < x for x, y in zip(a, b))
        ev = f"force RMS [N, N, N m] FDRC {_fmt(a)} vs FARC {_fmt(b)}"
    elif name == "set3":
        a, b = m["FARC+C1"]["force_rms"], m["FARC+C2"]["force_rms"]
        ea, eb = m["FARC+C1"]["delta_1n_error_rms"], m["FARC+C2"]["delta_1n_error_rms"]
        ok = all(y < x for x, y in zip(a, b)) and all(y < x for x, y in zip(ea, eb))
        ev = f"force RMS C1 {_fmt(a)} vs C2 {_fmt(b)}; RMS(Δ̂1n − x_h) C1 {_fmt(ea)} vs C2 {_fmt(eb)}"
    else:  # set4
        d1 = _norm(np.subtract(m["FARC+C1"]["force_rms"], m["FARC+C1 no-load"]["force_rms"]))
        d3 = _norm(np.subtract(m["FARC+C3"]["force_rms"], m["FARC+C3 no-load"]["force_rms"]))
        t1 = _norm(np.subtract(m["FARC+C1"]["track_rms"], m["FARC+C1 no-load"]["track_rms"]))
        t3 = _norm(np.subtract(m["FARC+C3"]["track_rms"], m["FARC+C3 no-load"]["track_rms"]))
        change = {lo: runs[f"FARC+{lo} load at 10 s"].metrics.get("load_change") for lo in ("C1", "C3")}
        rel = {}
        for lo, c in change.items():  # largest relative change of the force RMS over the 2 s after attaching
            if c and c.get("evaluable"):
                rel[lo] = max(abs(d) / ref for d, ref in zip(c["force_rms_after_change"], c["force_rms_after_reference"]))
        c3 = runs["FARC+C3"].series
        moved = {}
        if loaded_beta is not None and nominal_beta is not None:
            for key, col in (("controller", "theta_q"), ("observer", "theta_o")):
                for i, nm in ((0, "β1"), (4, "β5")):
                    est = c3[col][-1, i]
                    moved[f"{key} {nm}"] = (round(float(est), 4),
                                            bool(abs(est - loaded_beta[i]) < abs(nominal_beta[i] - loaded_beta[i])))
        ok = len(rel) == 2 and rel["C3"] < rel["C1"] and bool(moved) and all(v[1] for v in moved.values())
        recov = {lo: c.get("recovery_time_s") for lo, c in change.items() if c}
        ev = ("load attached at 10 s: largest relative change of the force RMS over the next 2 s against the "
              f"no-load run C1 {rel.get('C1', float('nan')):.3%} vs C3 {rel.get('C3', float('nan')):.3%}; recovery times "
              f"[s] per axis {recov}. Load from t = 0: |F_rms(load) − F_rms(no load)| C1 {d1:.4g} vs C3 {d3:.4g} "
              f"[N]; tracking RMS C1 {t1:.3g} vs C3 {t3:.3g} rad. Final estimates of FARC+C3 (value, moved toward "
              f"loaded): {moved}; nominal β1, β5 = {nominal_beta[0]:.4f}, {nominal_beta[4]:.4f}, loaded "
              f"{loaded_beta[0]:.4f}, {loaded_beta[4]:.4f}")
    out.update(reproduced=bool(ok), partial=bool(ok and not full), evidence=ev + note)
    return out


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
