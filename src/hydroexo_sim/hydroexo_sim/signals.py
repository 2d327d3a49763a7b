"""Signals of time: the test trajectory x_2d(t), the human motion x_h(t), lumped disturbances.

Each is a small immutable object with ``__call__(t) -> (3,)`` (SI units), built from a validated
mapping (scenario YAML). MODEL.md §7.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import Field, check, read_section

__all__ = ["JointSinusoid", "HumanMotion", "Disturbance", "ZERO3"]

ZERO3 = np.zeros(3)
ZERO3.setflags(write=False)


@dataclass(frozen=True)
class JointSinusoid:
    """x_2d(t) = center + amplitude · sin(ω t + phase) + Σ_k a_k · sin(ω_k t + φ_k) per joint [rad];
    Set1: MODEL.md §7. The sum (``components``, empty by default) makes a richer human motion.

    Defaults are the paper's: center [−2, 0.5, 0], amplitude 0.2, ω = π/2 rad/s, phase −π/2.
    """

    center: tuple = (-2.0, 0.5, 0.0)
    amplitude: tuple = (0.2, 0.2, 0.2)
    omega: float = math.pi / 2
    phase: float = -math.pi / 2
    components: tuple = ()  # ((amplitude (3,), ω, phase), ...): further sinusoids added to the first

    SCHEMA = {
        "center_rad": Field("vec", "centre posture [rad]", size=3, ge=-7.0, le=7.0, default=(-2.0, 0.5, 0.0)),
        "amplitude_rad": Field("vec", "amplitude per joint [rad]", size=3, ge=0.0, le=1.5, default=(0.2, 0.2, 0.2)),
        "angular_frequency_rad_per_s": Field("float", "ω [rad/s]", ge=0.0, le=100.0, default=math.pi / 2),
        "phase_rad": Field("float", "phase [rad]", ge=-10.0, le=10.0, default=-math.pi / 2),
        "components": Field("list", "further sinusoids, each {amplitude_rad, angular_frequency_rad_per_s, "
                            "phase_rad}, added to the first (a sum of sinusoids per joint)", default=[]),
    }
    COMPONENT = {
        "amplitude_rad": Field("vec", "amplitude per joint [rad]", size=3, ge=0.0, le=1.5),
        "angular_frequency_rad_per_s": Field("float", "ω_k [rad/s]", gt=0.0, le=100.0),
        "phase_rad": Field("float", "φ_k [rad]", ge=-10.0, le=10.0, default=0.0),
    }

    @classmethod
    def from_dict(cls, data: dict | None, source=None, prefix: str = "") -> JointSinusoid:
        d = read_section(data or {}, cls.SCHEMA, source, prefix)
        comps = []
        for i, c in enumerate(d["components"]):
            k = read_section(c, cls.COMPONENT, source, f"{prefix}components[{i}].")
            comps.append((tuple(k["amplitude_rad"]), k["angular_frequency_rad_per_s"], k["phase_rad"]))
        peak = np.asarray(d["amplitude_rad"]) + sum((np.asarray(a) for a, _, _ in comps), np.zeros(3))
        check(bool(np.all(peak <= 1.5)), source, f"{prefix}components",
              f"the summed amplitudes reach {peak.max():g} rad per joint (at most 1.5)")
        return cls(d["center_rad"], d["amplitude_rad"], d["angular_frequency_rad_per_s"], d["phase_rad"], tuple(comps))

    @property
    def period(self) -> float:
        """Period of the first sinusoid [s] (inf for a constant); with ``components`` the motion
        repeats only if the frequencies are commensurate: "last period" metrics use this one."""
        return 2 * math.pi / self.omega if self.omega > 0 else math.inf

    def __call__(self, t: float) -> np.ndarray:
        x = np.asarray(self.center) + np.asarray(self.amplitude) * math.sin(self.omega * t + self.phase)
        for a, w, ph in self.components:
            x = x + np.asarray(a) * math.sin(w * t + ph)
        return x

    def velocity(self, t: float) -> np.ndarray:
        """ẋ_2d(t) [rad/s]."""
        v = np.asarray(self.amplitude) * self.omega * math.cos(self.omega * t + self.phase)
        for a, w, ph in self.components:
            v = v + np.asarray(a) * w * math.cos(w * t + ph)
        return v

    def sample(self, times) -> np.ndarray:
        """x_2d at many times: (n,) -> (3, n) [rad]."""
        t = np.asarray(times, dtype=float)
        x = np.asarray(self.center)[:, None] + np.asarray(self.amplitude)[:, None] * np.sin(self.omega * t + self.phase)
        for a, w, ph in self.components:
            x = x + np.asarray(a)[:, None] * np.sin(w * t + ph)[None, :]
        return x


@dataclass(frozen=True)
class HumanMotion:
    """x_h(t) = x_e(x_2d(t)): the posture passed through the kinematics (MODEL.md §7) [m, m, rad].

    ``model`` is the :class:`~hydroexo_control.model.ExoModel` whose kinematics are used.
    """

    trajectory: JointSinusoid
    model: object

    def __call__(self, t: float) -> np.ndarray:
        return self.model.contact_pose(self.trajectory(t))

    def sample(self, times) -> np.ndarray:
        """x_h at many times: (n,) -> (3, n) (compiled, see ExoModel.contact_poses)."""
        return self.model.contact_poses(self.trajectory.sample(times))


@dataclass(frozen=True)
class Disturbance:
    """d(t) = offset + amplitude · sin(2π f t) per axis; zero by default. Units are the channel's."""

    offset: tuple = (0.0, 0.0, 0.0)
    amplitude: tuple = (0.0, 0.0, 0.0)
    frequency_hz: float = 0.0

    SCHEMA = {
        "offset": Field("vec", "constant part (channel units)", size=3, default=(0.0, 0.0, 0.0)),
        "amplitude": Field("vec", "sinusoid amplitude (channel units)", size=3, default=(0.0, 0.0, 0.0)),
        "frequency_hz": Field("float", "sinusoid frequency [Hz]", ge=0.0, le=500.0, default=0.0),
    }

    @classmethod
    def from_dict(cls, data: dict | None, source=None, prefix: str = "") -> Disturbance:
        d = read_section(data or {}, cls.SCHEMA, source, prefix)
        return cls(d["offset"], d["amplitude"], d["frequency_hz"])

    @property
    def is_zero(self) -> bool:
        return not any(self.offset) and not any(self.amplitude)

    def __call__(self, t: float) -> np.ndarray:
        if self.is_zero:
            return ZERO3
        return np.asarray(self.offset) + np.asarray(self.amplitude) * math.sin(2 * math.pi * self.frequency_hz * t)
