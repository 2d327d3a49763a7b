"""Physical parameters of the exoskeleton: immutable, SI units, validated on load.

The values are those of ``config/exoskeleton.yaml`` (paper Section IV-A and MODEL.md §1–§5).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Field, check, config_path, load_yaml, read_section, readonly_array

__all__ = ["ExoParams", "BETA_NAMES", "FLOW_LAWS", "INERTIAL_FIELDS"]

#: Base inertial parameters of Property 3, MODEL.md §5 order.
BETA_NAMES = ("ZZ1", "ZZ2", "ZZ3", "MY3", "MX1", "MX2", "MX3")

#: The plant's valve flow laws (MODEL.md §4): ``orifice`` (flow follows the pressure drop, with a
#: relief and a check valve per chamber) or ``paper_eq1`` (eq. (1) as written, nothing else).
FLOW_LAWS = ("orifice", "paper_eq1")
#: the link masses, COM offsets and inertias: they enter the equations only through β
#: (:attr:`ExoParams.beta`, a function input), so compiled functions do not depend on them
#: (tests/test_model.py checks the expressions)
INERTIAL_FIELDS = ("m_s", "L_Gs", "h_Gs", "I_s", "m_t", "L_Gt", "h_Gt", "I_t", "m_ub", "L_Gub", "h_Gub", "I_ub")

_LINK = {
    "mass_kg": Field("float", "link mass [kg]", gt=0.0, lt=1e3),
    "length_m": Field("float", "joint-to-joint length [m]", gt=0.0, lt=5.0),
    "com_along_m": Field("float", "COM along the link from its proximal joint [m]", ge=-5.0, le=5.0),
    "com_normal_m": Field("float", "COM offset along n_i [m]", ge=-5.0, le=5.0),
    "inertia_kg_m2": Field("float", "inertia about the COM [kg m^2]", gt=0.0, lt=1e3),
}
_TRUNK = {k: v for k, v in _LINK.items() if k != "length_m"}
_VEC3_POS = lambda doc, **kw: Field("vec", doc, size=3, **({"gt": 0.0} | kw))  # noqa: E731

_SCHEMA = {
    "gravity_m_per_s2": Field("float", "gravity [m/s^2]", ge=0.0, lt=100.0),
    "links": Field("map"),
    "joint_damping_N_m_s_per_rad": Field("vec", "viscous joint damping B [N m s/rad]", size=3, ge=0.0),
    "contact": Field("map"),
    "cylinders": Field("map"),
    "valves": Field("map"),
    "hydraulics": Field("map"),
    "shank_load": Field("map", default={"mass_kg": 0.0, "at_m": 0.0}),
}
_LINKS = {"shank": Field("map"), "thigh": Field("map"), "upper_body": Field("map")}
_CONTACT = {
    "distance_from_hip_m": Field("float", "L_c [m]", ge=0.0, lt=5.0),
    "stiffness_x_N_per_m": Field("float", "K_x [N/m]", gt=0.0),
    "stiffness_y_N_per_m": Field("float", "K_y [N/m]", gt=0.0),
    "stiffness_z_N_m_per_rad": Field("float", "K_z [N m/rad]", gt=0.0),
}
_CYL = {
    "piston_area_m2": _VEC3_POS("A1 [m^2]"),
    "annulus_area_m2": _VEC3_POS("A2 [m^2]"),
    "chamber1_volume_at_zero_m3": _VEC3_POS("V_h1 [m^3]"),
    "chamber2_volume_at_zero_m3": _VEC3_POS("V_h2 [m^3]"),
    "mount_a_m": _VEC3_POS("mount distance a_i [m]"),
    "mount_b_m": _VEC3_POS("mount distance b_i [m]"),
    "mount_square_angle_rad": Field("vec", "q* [rad]", size=3, ge=-7.0, le=7.0),
}
_VALVES = {
    "flow_gain_1_m3_per_s_sqrtPa_V": _VEC3_POS("k_q1 [m^3/(s sqrt(Pa) V)]"),
    "flow_gain_2_m3_per_s_sqrtPa_V": _VEC3_POS("k_q2 [m^3/(s sqrt(Pa) V)]"),
    "input_limit_V": Field("float", "|u| limit [V]", gt=0.0),
    "flow_law": Field("str", "the plant's valve law: orifice (flow follows the pressure drop, MODEL.md §4) | "
                      "paper_eq1 (eq. (1) as written: sqrt|dP| with the sign of u, no relief or check valves)",
                      choices=FLOW_LAWS),
}
_HYD = {
    "supply_pressure_Pa": Field("float", "P_s [Pa]", gt=0.0),
    "tank_pressure_Pa": Field("float", "P_r [Pa]", ge=0.0),
    "bulk_modulus_Pa": Field("float", "beta_e [Pa]", gt=0.0),
    "pressure_sensor_max_Pa": Field("float", "full scale of the chamber pressure sensors: a reading above it "
                                    "is a sensor fault [Pa]", gt=0.0),
    "relief_valve": Field("map"),
    "check_valve": Field("map"),
}
_RELIEF = {
    "crack_pressure_Pa": Field("float", "P_crack: the chamber pressure where the relief valve to tank opens [Pa]",
                               gt=0.0),
    "flow_coefficient_m3_per_s_Pa": Field("float", "k_rv: Q = k_rv max(0, P - P_crack) [m^3/(s Pa)]", gt=0.0),
}
_CHECK = {
    "flow_coefficient_m3_per_s_Pa": Field("float", "k_cv: Q = k_cv max(0, P_r - P) from tank [m^3/(s Pa)]",
                                          gt=0.0),
}
_LOAD = {
    "mass_kg": Field("float", "point load on the shank [kg]", ge=0.0, lt=1e3),
    "at_m": Field("float", "its distance from the ankle along the shank [m]", ge=0.0, lt=5.0),
}


_arr = readonly_array


@dataclass(frozen=True)
class ExoParams:
    """All physical constants of the 3-DOF leg exoskeleton (SI units).

    Arrays are read-only (3,) arrays ordered ankle, knee, hip. Build with :meth:`from_yaml`,
    :meth:`from_dict` or :meth:`default`; change with :func:`dataclasses.replace`.
    """

    g: float
    m_s: float
    L_s: float
    L_Gs: float
    h_Gs: float
    I_s: float
    m_t: float
    L_t: float
    L_Gt: float
    h_Gt: float
    I_t: float
    m_ub: float
    L_Gub: float
    h_Gub: float
    I_ub: float
    B: np.ndarray          # joint damping [N m s/rad]
    L_c: float             # contact point from the hip [m]
    K: np.ndarray          # interface stiffness [N/m, N/m, N m/rad]
    A1: np.ndarray         # [m^2]
    A2: np.ndarray         # [m^2]
    Vh1: np.ndarray        # [m^3]
    Vh2: np.ndarray        # [m^3]
    mount_a: np.ndarray    # [m]
    mount_b: np.ndarray    # [m]
    q_star: np.ndarray     # [rad]
    kq1: np.ndarray        # [m^3/(s sqrt(Pa) V)]
    kq2: np.ndarray
    u_max: float           # [V]
    Ps: float              # [Pa]
    Pr: float              # [Pa]
    beta_e: float          # [Pa]
    p_sensor_max: float    # pressure sensor full scale [Pa]
    flow_law: str          # the plant's valve law, one of FLOW_LAWS (the controllers always assume (1))
    P_crack: float         # relief valve crack pressure [Pa]
    k_relief: float        # relief valve flow coefficient [m^3/(s Pa)]
    k_check: float         # anti-cavitation check valve flow coefficient [m^3/(s Pa)]
    load_mass: float = 0.0  # point load on the shank [kg]
    load_at: float = 0.0    # its distance from the ankle [m]

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> ExoParams:
        """The project's model, ``config/exoskeleton.yaml``."""
        return cls.from_yaml(config_path("exoskeleton.yaml"))

    @classmethod
    def from_yaml(cls, path: str | Path) -> ExoParams:
        """Load and validate a model file (see ``config/exoskeleton.yaml`` for the keys)."""
        return cls.from_dict(load_yaml(path), source=path)

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> ExoParams:
        """Validate a nested mapping of the ``exoskeleton.yaml`` form; errors name ``source`` and the key."""
        top = read_section(data, _SCHEMA, source)
        links = read_section(top["links"], _LINKS, source, "links.")
        sh = read_section(links["shank"], _LINK, source, "links.shank.")
        th = read_section(links["thigh"], _LINK, source, "links.thigh.")
        ub = read_section(links["upper_body"], _TRUNK, source, "links.upper_body.")
        ct = read_section(top["contact"], _CONTACT, source, "contact.")
        cy = read_section(top["cylinders"], _CYL, source, "cylinders.")
        va = read_section(top["valves"], _VALVES, source, "valves.")
        hy = read_section(top["hydraulics"], _HYD, source, "hydraulics.")
        rv = read_section(hy["relief_valve"], _RELIEF, source, "hydraulics.relief_valve.")
        cv = read_section(hy["check_valve"], _CHECK, source, "hydraulics.check_valve.")
        ld = read_section(top["shank_load"], _LOAD, source, "shank_load.")
        params = cls(
            g=top["gravity_m_per_s2"],
            m_s=sh["mass_kg"], L_s=sh["length_m"], L_Gs=sh["com_along_m"], h_Gs=sh["com_normal_m"],
            I_s=sh["inertia_kg_m2"],
            m_t=th["mass_kg"], L_t=th["length_m"], L_Gt=th["com_along_m"], h_Gt=th["com_normal_m"],
            I_t=th["inertia_kg_m2"],
            m_ub=ub["mass_kg"], L_Gub=ub["com_along_m"], h_Gub=ub["com_normal_m"], I_ub=ub["inertia_kg_m2"],
            B=_arr(top["joint_damping_N_m_s_per_rad"]),
            L_c=ct["distance_from_hip_m"],
            K=_arr([ct["stiffness_x_N_per_m"], ct["stiffness_y_N_per_m"], ct["stiffness_z_N_m_per_rad"]]),
            A1=_arr(cy["piston_area_m2"]), A2=_arr(cy["annulus_area_m2"]),
            Vh1=_arr(cy["chamber1_volume_at_zero_m3"]), Vh2=_arr(cy["chamber2_volume_at_zero_m3"]),
            mount_a=_arr(cy["mount_a_m"]), mount_b=_arr(cy["mount_b_m"]),
            q_star=_arr(cy["mount_square_angle_rad"]),
            kq1=_arr(va["flow_gain_1_m3_per_s_sqrtPa_V"]), kq2=_arr(va["flow_gain_2_m3_per_s_sqrtPa_V"]),
            u_max=va["input_limit_V"],
            Ps=hy["supply_pressure_Pa"], Pr=hy["tank_pressure_Pa"], beta_e=hy["bulk_modulus_Pa"],
            p_sensor_max=hy["pressure_sensor_max_Pa"], flow_law=va["flow_law"],
            P_crack=rv["crack_pressure_Pa"], k_relief=rv["flow_coefficient_m3_per_s_Pa"],
            k_check=cv["flow_coefficient_m3_per_s_Pa"],
            load_mass=ld["mass_kg"], load_at=ld["at_m"],
        )
        params.validate(source)
        return params

    def validate(self, source: str | Path | None = None) -> None:
        """Cross-field physical checks (each raises :class:`ConfigError` naming the key)."""
        for i, joint in enumerate(("ankle", "knee", "hip")):
            check(self.A2[i] < self.A1[i], source, f"cylinders.annulus_area_m2[{i}]",
                  f"{joint}: annulus area A2 = {self.A2[i]:g} m^2 must be < piston area A1 = {self.A1[i]:g} m^2"
                  " (single-rod cylinder)")
            check(self.mount_a[i] != self.mount_b[i], source, f"cylinders.mount_b_m[{i}]",
                  f"{joint}: a = b = {self.mount_a[i]:g} m lets the cylinder length reach zero")
        for key, value in (("links.shank.com_normal_m", self.h_Gs), ("links.thigh.com_normal_m", self.h_Gt)):
            check(value == 0.0, source, key,
                  f"must be 0 (the 7-parameter base set of MODEL.md §5 has no MY1, MY2), got {value:g}")
        check(self.Ps > self.Pr, source, "hydraulics.supply_pressure_Pa",
              f"supply pressure P_s = {self.Ps:g} Pa must exceed tank pressure P_r = {self.Pr:g} Pa")
        check(self.P_crack >= self.Ps, source, "hydraulics.relief_valve.crack_pressure_Pa",
              f"P_crack = {self.P_crack:g} Pa must be >= P_s = {self.Ps:g} Pa (a chamber relief valve set below "
              "supply would bleed the supply to tank)")
        check(self.p_sensor_max > self.P_crack, source, "hydraulics.pressure_sensor_max_Pa",
              f"sensor full scale {self.p_sensor_max:g} Pa must exceed P_crack = {self.P_crack:g} Pa (a chamber "
              "held by its relief valve would read as a sensor fault)")
        check(self.L_Gs <= self.L_s * 1.5, source, "links.shank.com_along_m",
              f"COM {self.L_Gs:g} m lies far beyond the shank length {self.L_s:g} m")
        check(self.load_at <= self.L_s, source, "shank_load.at_m",
              f"load at {self.load_at:g} m is beyond the shank length {self.L_s:g} m")

    def with_shank_load(self, mass_kg: float, at_m: float) -> ExoParams:
        """Same machine with a point load of ``mass_kg`` at ``at_m`` from the ankle on the shank."""
        if not (mass_kg >= 0.0 and np.isfinite(mass_kg)):
            raise ValueError(f"shank load mass must be finite and >= 0 kg, got {mass_kg!r}")
        if not (0.0 <= at_m <= self.L_s):
            raise ValueError(f"shank load position must be in [0, L_s = {self.L_s}] m, got {at_m!r}")
        return dataclasses.replace(self, load_mass=float(mass_kg), load_at=float(at_m))

    # ------------------------------------------------------------------ derived constants
    @property
    def beta(self) -> np.ndarray:
        """Base inertial parameters β (7,) of Property 3 in MODEL.md §5 order.

        Units: ZZ1..ZZ3 [kg m^2], MY3, MX1..MX3 [kg m]. The shank load adds to ZZ1 and MX1 only.
        """
        m_s, m_t, m_ub = self.m_s, self.m_t, self.m_ub
        mL, aL = self.load_mass, self.load_at
        zz1 = self.I_s + m_s * (self.L_Gs**2 + self.h_Gs**2) + (m_t + m_ub) * self.L_s**2 + mL * aL**2
        zz2 = self.I_t + m_t * (self.L_Gt**2 + self.h_Gt**2) + m_ub * self.L_t**2
        zz3 = self.I_ub + m_ub * (self.L_Gub**2 + self.h_Gub**2)
        my3 = m_ub * self.h_Gub
        mx1 = m_s * self.L_Gs + (m_t + m_ub) * self.L_s + mL * aL
        mx2 = m_t * self.L_Gt + m_ub * self.L_t
        mx3 = m_ub * self.L_Gub
        return np.array([zz1, zz2, zz3, my3, mx1, mx2, mx3])

    @property
    def Kf(self) -> np.ndarray:
        """Interface compliance K_f = K^-1 (diagonal) [m/N, m/N, rad/(N m)] (paper III-C)."""
        return 1.0 / self.K
