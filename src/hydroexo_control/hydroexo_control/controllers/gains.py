"""Controller gains: declared, validated, immutable (``config/controllers.yaml``).

Gains with physical units carry them in their names. Overrides (scenario files, node parameters)
are applied as nested mappings with the same keys before validation, so they are checked too.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydroexo_sim.config import ConfigError, Field, check, config_path, load_yaml, read_section, readonly_array

__all__ = ["ControllerGains", "IntentGains", "PidGains", "ArcGains", "N_THETA_Q", "THETA_Q_NAMES", "deep_merge"]

N_THETA_Q = 17
THETA_Q_NAMES = ("ZZ1", "ZZ2", "ZZ3", "MY3", "MX1", "MX2", "MX3", "B1", "B2", "B3",
                 "D3n1", "D3n2", "D3n3", "beta_e", "D4n1", "D4n2", "D4n3")

_V3 = lambda doc, **kw: Field("vec", doc, size=3, **kw)  # noqa: E731

_TOP = {
    "control_period_s": Field("float", "controller sample time t_s [s]", gt=0.0, le=0.1),
    "differentiator": Field("map"),
    "intent": Field("map"),
    "c1": Field("map"),
    "arc": Field("map"),
}
_DIFF = {"pole_rad_per_s": Field("float", "ω_d of the quadruple pole of (13) [rad/s]", gt=0.0, le=1e4)}
_INTENT = {"with_c1": Field("map"), "with_c2": Field("map"), "robust": Field("map"), "bounds": Field("map"),
           "desired_force_scale": Field("float", "F_d = scale·F_hm (0: zero force)", ge=0.0, lt=1.0)}
_INTENT_SET = {
    "k1_per_s": _V3("force-loop rate k1 [1/s]", gt=0.0, le=1e3),
    "adaptation_delta_1n_per_s2": _V3("Γ1 for Δ1n, in units of K_f,0 [1/s^2]", ge=0.0, le=1e4),
    "adaptation_k_theta_per_s": _V3("Γ1 for K_θ, in units of K_f,0", ge=0.0, le=1e4),
}
_INTENT_ROBUST = {
    "bound_h1_m": _V3("h1: bound on |Δ1 + Y θ̃_F| [m]", ge=0.0),
    "eps1_m_N_s": Field("float", "ε1 of (10) [m N s]", gt=0.0),
}
_INTENT_BOUNDS = {
    "k_theta_scale_min": Field("float", "lower bound of K_θ / K_f,0", gt=0.0),
    "k_theta_scale_max": Field("float", "upper bound of K_θ / K_f,0", gt=0.0),
    "delta_1n_min": _V3("lower bound of Δ1n [m, m, rad]"),
    "delta_1n_max": _V3("upper bound of Δ1n [m, m, rad]"),
}
_C1 = {
    "kp_V_per_rad": _V3("K_p [V/rad]", ge=0.0),
    "ki_V_per_rad_s": _V3("K_I [V/(rad s)]", ge=0.0),
    "kd_V_s_per_rad": _V3("K_d [V s/rad]", ge=0.0),
    "vf_V_s_per_rad": _V3("VF [V s/rad]", ge=0.0),
}
_ARC = {
    "k2_per_s": _V3("K2 [1/s]", gt=0.0),
    "k3_N_m_s_per_rad": _V3("K3 [N m s/rad]", gt=0.0),
    "k4_per_s": _V3("K4 [1/s]", gt=0.0),
    "ko1_per_s": _V3("K_o1 [1/s]", gt=0.0),
    "ko2_N_m_s_per_rad": _V3("K_o2 [N m s/rad]", gt=0.0),
    "ko2s_N_m_s_per_rad": _V3("K_o2s [N m s/rad]", ge=0.0),
    "robust": Field("map"),
    "g3": Field("float", "g3 of (16)", ge=0.0),
    "g4": Field("float", "g4 of (31)", ge=0.0),
    "d4": Field("float", "d4 of (31)", ge=0.0),
    "min_valve_gain_fraction": Field("float", "guard of (35)", gt=0.0, le=1.0),
    "adaptation": Field("map"),
    "bounds": Field("map"),
}
_ARC_ROBUST = {
    "bound_h3_N_m": Field("float", "h3 [N m]", ge=0.0), "eps3_N_m_rad_per_s": Field("float", "ε3", gt=0.0),
    "bound_h4_N_per_s": Field("float", "h4 [N/s]", ge=0.0), "eps4_N2_per_s": Field("float", "ε4", gt=0.0),
    "bound_ho_N_m": Field("float", "h_o [N m]", ge=0.0), "epso_N_m_rad_per_s": Field("float", "ε_o", gt=0.0),
}
_ARC_ADAPT = {
    "controller_rates": Field("vec", "Γ2 diagonal (17)", size=N_THETA_Q, ge=0.0),
    "observer_rates": Field("vec", "Γo diagonal (17)", size=N_THETA_Q, ge=0.0),
}
_ARC_BOUNDS = {
    "beta_scale_min": Field("float", "β lower bound / nominal β", gt=0.0, le=1.0),
    "beta_scale_max": Field("float", "β upper bound / nominal β", ge=1.0),
    "damping_min_N_m_s_per_rad": _V3("B lower bound", ge=0.0),
    "damping_max_N_m_s_per_rad": _V3("B upper bound", gt=0.0),
    "delta_3n_max_N_m": _V3("|Δ3n| bound [N m]", ge=0.0),
    "bulk_modulus_min_Pa": Field("float", "β_e,min [Pa]", gt=0.0),
    "bulk_modulus_max_Pa": Field("float", "β_e,max [Pa]", gt=0.0),
    "delta_4n_max_N_per_s": _V3("|Δ4n| bound [N/s]", ge=0.0),
}


def deep_merge(base: dict, override: dict) -> dict:
    """A copy of ``base`` with ``override``'s leaves replacing its own (unknown keys are kept, and
    rejected later by validation)."""
    out = copy.deepcopy(base)
    for k, v in (override or {}).items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


_a = readonly_array


@dataclass(frozen=True)
class IntentGains:
    """FARC/FDRC gains of (9) for one low-level pairing, with Table 1 read as MODEL.md §6."""

    k1: np.ndarray                 # [1/s]
    gamma_delta: np.ndarray        # [1/s^2] (× K_f,0 gives Γ1 for Δ1n)
    gamma_k_theta: np.ndarray
    robust_gain: np.ndarray        # h1²/(4 ε1) [m/(N s)]
    k_theta_scale: tuple           # (min, max) of K_θ / K_f,0
    delta_min: np.ndarray
    delta_max: np.ndarray
    desired_force_scale: float

    def without_adaptation(self) -> IntentGains:
        """FDRC: the same law with Γ1 = 0."""
        from dataclasses import replace

        return replace(self, gamma_delta=_a(np.zeros(3)), gamma_k_theta=_a(np.zeros(3)))


@dataclass(frozen=True)
class PidGains:
    """C1 gains of (47) [V/rad, V/(rad s), V s/rad, V s/rad]."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    vf: np.ndarray


@dataclass(frozen=True)
class ArcGains:
    """C2/C3 gains of (14)–(35); ``gamma`` = Γ2, ``gamma_o`` = Γo (diagonals, 17 each)."""

    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    ko1: np.ndarray
    ko2: np.ndarray
    ko2s: np.ndarray
    ks3: float                     # robust gains h²/(4ε)
    ks4: float
    kos: float
    g3: float
    g4: float
    d4: float
    min_valve_gain_fraction: float
    gamma: np.ndarray
    gamma_o: np.ndarray
    beta_scale: tuple
    damping_bounds: tuple
    delta3_max: np.ndarray
    beta_e_bounds: tuple
    delta4_max: np.ndarray

    @property
    def adaptive(self) -> bool:
        return bool(np.any(self.gamma > 0) or np.any(self.gamma_o > 0))

    def without_adaptation(self) -> ArcGains:
        """C2: the C3 law with Γ2 = Γo = 0."""
        from dataclasses import replace

        return replace(self, gamma=_a(np.zeros(N_THETA_Q)), gamma_o=_a(np.zeros(N_THETA_Q)))

    def theta_bounds(self, theta_nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(θ_min, θ_max) (17 each) around the nominal θ_q."""
        beta = theta_nominal[:7]
        b_lo, b_hi = np.minimum(beta * self.beta_scale[0], beta * self.beta_scale[1]), \
            np.maximum(beta * self.beta_scale[0], beta * self.beta_scale[1])
        lo = np.concatenate([b_lo, self.damping_bounds[0], -self.delta3_max, [self.beta_e_bounds[0]], -self.delta4_max])
        hi = np.concatenate([b_hi, self.damping_bounds[1], self.delta3_max, [self.beta_e_bounds[1]], self.delta4_max])
        return lo, hi


@dataclass(frozen=True)
class ControllerGains:
    """Everything in ``config/controllers.yaml``."""

    dt: float
    differentiator_pole: float
    intent_with_c1: IntentGains
    intent_with_c2: IntentGains
    c1: PidGains
    arc: ArcGains

    @classmethod
    def default(cls) -> ControllerGains:
        return cls.from_yaml(config_path("controllers.yaml"))

    @classmethod
    def from_yaml(cls, path: str | Path, overrides: dict | None = None,
                  override_source: str | None = None) -> ControllerGains:
        """Load, apply ``overrides`` (same nested keys), validate. Errors name the file and the key."""
        data = load_yaml(path)
        source = path if not overrides else f"{path} + overrides from {override_source or '<dict>'}"
        return cls.from_dict(deep_merge(data, overrides or {}), source)

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> ControllerGains:
        top = read_section(data, _TOP, source)
        diff = read_section(top["differentiator"], _DIFF, source, "differentiator.")
        it = read_section(top["intent"], _INTENT, source, "intent.")
        rob = read_section(it["robust"], _INTENT_ROBUST, source, "intent.robust.")
        bnd = read_section(it["bounds"], _INTENT_BOUNDS, source, "intent.bounds.")
        check(bnd["k_theta_scale_min"] <= 1.0 <= bnd["k_theta_scale_max"], source, "intent.bounds.k_theta_scale_min",
              "the nominal K_f,0 must lie inside [k_theta_scale_min, k_theta_scale_max]")
        for i in range(3):
            check(bnd["delta_1n_min"][i] < bnd["delta_1n_max"][i], source, f"intent.bounds.delta_1n_min[{i}]",
                  f"must be below delta_1n_max[{i}] = {bnd['delta_1n_max'][i]:g}")

        def intent(name: str) -> IntentGains:
            s = read_section(it[name], _INTENT_SET, source, f"intent.{name}.")
            return IntentGains(_a(s["k1_per_s"]), _a(s["adaptation_delta_1n_per_s2"]), _a(s["adaptation_k_theta_per_s"]),
                               _a(np.square(rob["bound_h1_m"]) / (4 * rob["eps1_m_N_s"])),
                               (bnd["k_theta_scale_min"], bnd["k_theta_scale_max"]),
                               _a(bnd["delta_1n_min"]), _a(bnd["delta_1n_max"]), it["desired_force_scale"])

        c1 = read_section(top["c1"], _C1, source, "c1.")
        arc = read_section(top["arc"], _ARC, source, "arc.")
        ar = read_section(arc["robust"], _ARC_ROBUST, source, "arc.robust.")
        ad = read_section(arc["adaptation"], _ARC_ADAPT, source, "arc.adaptation.")
        ab = read_section(arc["bounds"], _ARC_BOUNDS, source, "arc.bounds.")
        check(ab["bulk_modulus_min_Pa"] < ab["bulk_modulus_max_Pa"], source, "arc.bounds.bulk_modulus_min_Pa",
              f"must be below bulk_modulus_max_Pa = {ab['bulk_modulus_max_Pa']:g}")
        for i in range(3):
            check(ab["damping_min_N_m_s_per_rad"][i] < ab["damping_max_N_m_s_per_rad"][i], source,
                  f"arc.bounds.damping_min_N_m_s_per_rad[{i}]", "must be below damping_max_N_m_s_per_rad")
        return cls(
            dt=top["control_period_s"],
            differentiator_pole=diff["pole_rad_per_s"],
            intent_with_c1=intent("with_c1"),
            intent_with_c2=intent("with_c2"),
            c1=PidGains(_a(c1["kp_V_per_rad"]), _a(c1["ki_V_per_rad_s"]), _a(c1["kd_V_s_per_rad"]), _a(c1["vf_V_s_per_rad"])),
            arc=ArcGains(
                _a(arc["k2_per_s"]), _a(arc["k3_N_m_s_per_rad"]), _a(arc["k4_per_s"]), _a(arc["ko1_per_s"]),
                _a(arc["ko2_N_m_s_per_rad"]), _a(arc["ko2s_N_m_s_per_rad"]),
                ar["bound_h3_N_m"] ** 2 / (4 * ar["eps3_N_m_rad_per_s"]),
                ar["bound_h4_N_per_s"] ** 2 / (4 * ar["eps4_N2_per_s"]),
                ar["bound_ho_N_m"] ** 2 / (4 * ar["epso_N_m_rad_per_s"]),
                arc["g3"], arc["g4"], arc["d4"], arc["min_valve_gain_fraction"],
                _a(ad["controller_rates"]), _a(ad["observer_rates"]),
                (ab["beta_scale_min"], ab["beta_scale_max"]),
                (_a(ab["damping_min_N_m_s_per_rad"]), _a(ab["damping_max_N_m_s_per_rad"])),
                _a(ab["delta_3n_max_N_m"]), (ab["bulk_modulus_min_Pa"], ab["bulk_modulus_max_Pa"]),
                _a(ab["delta_4n_max_N_per_s"])),
        )

    def intent_for(self, low_level: str) -> IntentGains:
        """Table 1: the FARC gains paired with C1, or with C2/C3."""
        if low_level == "c1":
            return self.intent_with_c1
        if low_level in ("c2", "c3"):
            return self.intent_with_c2
        raise ConfigError(None, "low_level", f"must be c1, c2 or c3, got {low_level!r}")
