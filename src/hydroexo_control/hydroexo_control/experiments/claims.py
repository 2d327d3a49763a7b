"""The paper's claims for Set1–Set4, checked against measured metrics (reproduced or not, and why)."""
from __future__ import annotations

import numpy as np

__all__ = ["evaluate_claims"]

CLAIMS = {
    "set1": "C2 tracks better than C1",
    "set2": "FARC gives a smaller interaction force than FDRC",
    "set3": "FARC+C2 gives a smaller force and a better Δ1n estimate than FARC+C1",
    "set4": "with the 2.72 kg shank load FARC+C3 stays closer to its no-load performance than FARC+C1, "
            "and its β1, β5 estimates move toward the loaded values",
}


def _norm(v) -> float:
    return float(np.linalg.norm(np.asarray(v, dtype=float)))


def _runs(metrics: dict) -> dict:
    return {r["label"]: r for r in metrics["runs"]}


def _unstable(runs: dict, labels) -> str | None:
    bad = [f"{lab}: {runs[lab].get('fault') or 'diverged'}" for lab in labels if lab in runs and not runs[lab]["stable"]]
    missing = [lab for lab in labels if lab not in runs]
    if missing:
        return f"run(s) missing: {', '.join(missing)}"
    return "; ".join(bad) or None


def evaluate_claims(name: str, metrics: dict, loaded_beta=None, nominal_beta=None) -> dict:
    """{"claim", "reproduced" (bool), "evidence" (text)} for scenario ``name`` (set1..set4)."""
    runs = _runs(metrics)
    out = {"claim": CLAIMS.get(name, ""), "reproduced": False, "evidence": ""}
    if name == "set1":
        labels = ("C1", "C2")
    elif name == "set2":
        labels = ("FDRC+C2", "FARC+C2")
    elif name == "set3":
        labels = ("FARC+C1", "FARC+C2")
    elif name == "set4":
        labels = ("FARC+C1", "FARC+C3", "FARC+C1 no-load", "FARC+C3 no-load")
    else:
        out["evidence"] = "no paper claim for this scenario"
        return out
    why = _unstable(runs, labels)
    if why:
        out["evidence"] = f"not evaluable: {why}"
        return out
    if name == "set1":
        a, b = runs["C1"]["track_rms"], runs["C2"]["track_rms"]
        ok = all(y < x for x, y in zip(a, b))
        out.update(reproduced=ok, evidence=f"track RMS [rad] C1 {_fmt(a)} vs C2 {_fmt(b)} (ratio {_norm(a) / _norm(b):.1f})")
    elif name == "set2":
        a, b = runs["FDRC+C2"]["force_rms"], runs["FARC+C2"]["force_rms"]
        ok = all(y < x for x, y in zip(a, b))
        out.update(reproduced=ok, evidence=f"force RMS FDRC {_fmt(a)} vs FARC {_fmt(b)} [N, N, N m]")
    elif name == "set3":
        a, b = runs["FARC+C1"]["force_rms"], runs["FARC+C2"]["force_rms"]
        ea, eb = runs["FARC+C1"]["delta_1n_error_rms"], runs["FARC+C2"]["delta_1n_error_rms"]
        ok = all(y < x for x, y in zip(a, b)) and all(y < x for x, y in zip(ea, eb))
        out.update(reproduced=ok, evidence=f"force RMS C1 {_fmt(a)} vs C2 {_fmt(b)}; RMS(Δ̂1n − x_h) C1 {_fmt(ea)} "
                                           f"vs C2 {_fmt(eb)}")
    elif name == "set4":
        d1 = _norm(np.subtract(runs["FARC+C1"]["force_rms"], runs["FARC+C1 no-load"]["force_rms"]))
        d3 = _norm(np.subtract(runs["FARC+C3"]["force_rms"], runs["FARC+C3 no-load"]["force_rms"]))
        t1 = _norm(np.subtract(runs["FARC+C1"]["track_rms"], runs["FARC+C1 no-load"]["track_rms"]))
        t3 = _norm(np.subtract(runs["FARC+C3"]["track_rms"], runs["FARC+C3 no-load"]["track_rms"]))
        moved = []
        if loaded_beta is not None and nominal_beta is not None:
            for key in ("theta_q_final", "theta_q_observer_final"):
                est = runs["FARC+C3"][key]
                for i in (0, 4):
                    toward = abs(est[i] - loaded_beta[i]) < abs(nominal_beta[i] - loaded_beta[i])
                    moved.append(toward)
        ok = d3 < d1 and bool(moved) and all(moved)
        est = runs["FARC+C3"]
        out.update(reproduced=ok, evidence=(
            f"|ΔF_rms| load vs no-load: C1 {d1:.4g}, C3 {d3:.4g}; |Δtrack_rms| C1 {t1:.3g}, C3 {t3:.3g} rad; "
            f"β1, β5 controller {est['theta_q_final'][0]:.4f}, {est['theta_q_final'][4]:.4f}, observer "
            f"{est['theta_q_observer_final'][0]:.4f}, {est['theta_q_observer_final'][4]:.4f} "
            f"(nominal {nominal_beta[0]:.4f}, {nominal_beta[4]:.4f}; loaded {loaded_beta[0]:.4f}, {loaded_beta[4]:.4f}); "
            f"moved toward loaded: {moved}"))
    return out


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
