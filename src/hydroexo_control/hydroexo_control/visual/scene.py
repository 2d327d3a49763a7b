"""The exoskeleton at one posture, for pictures: the value of every URDF joint (the passive
cylinder joints included) and the frame transforms a 3-D viewer needs, from q and the model.

Pure numpy over :meth:`hydroexo_sim.model.ExoModel.skeleton`; the ROS messages are built in
:mod:`hydroexo_control.ros.markers`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hydroexo_sim.model import ExoModel
from hydroexo_sim.model.equations import link_angles

from .urdf import BACK_PLATE_FRAME, JOINTS, WORLD_FRAME, TreeJoint, kinematic_tree

__all__ = ["Transform", "joint_values", "frame_transforms", "compose"]


@dataclass(frozen=True)
class Transform:
    """``child`` in ``parent``: translation (x, y) [m] and rotation ``yaw`` [rad] about z."""

    parent: str
    child: str
    x: float
    y: float
    yaw: float


def joint_values(model: ExoModel, q: npt.ArrayLike) -> dict[str, float]:
    """Every moving URDF joint at posture ``q`` [rad]: the three joints (= q), each cylinder's pivot
    angle on its proximal link [rad] and its length ℓ_i [m]."""
    q = np.asarray(q, dtype=float)
    _, a, b, length = model.skeleton(q)
    phi = (math.pi, *link_angles(q))  # φ_0 (the foot) .. φ_3, MODEL.md §1
    out = {j: float(q[i]) for i, j in enumerate(JOINTS)}
    for i, j in enumerate(JOINTS):
        d = a[:, i] - b[:, i]
        out[f"{j}_cylinder_pivot"] = float(math.atan2(d[1], d[0]) - phi[i])
        out[f"{j}_cylinder_length"] = float(length[i])
    return out


def _moved(tj: TreeJoint, value: float) -> Transform:
    if tj.kind == "prismatic":
        c, s = math.cos(tj.yaw), math.sin(tj.yaw)
        return Transform(tj.parent, tj.child, tj.x + c * value, tj.y + s * value, tj.yaw)
    return Transform(tj.parent, tj.child, tj.x, tj.y, tj.yaw + value)


def frame_transforms(model: ExoModel, q: npt.ArrayLike) -> list[Transform]:
    """Every parent → child transform of the URDF at posture ``q`` (fixed joints included), parents
    first, then ``back_plate``: the wrench's frame, at the contact x_e with the world's axes."""
    values = joint_values(model, q)
    x_e = model.contact_pose(q)
    return [_moved(tj, values.get(tj.name, 0.0)) for tj in kinematic_tree(model.params)] + [
        Transform(WORLD_FRAME, BACK_PLATE_FRAME, float(x_e[0]), float(x_e[1]), 0.0)]


def compose(transforms: list[Transform], root: str = "world") -> dict[str, tuple[float, float, float]]:
    """World (x, y, yaw) of every frame, from parent → child transforms listed parents first."""
    pose = {root: (0.0, 0.0, 0.0)}
    for t in transforms:
        px, py, pyaw = pose[t.parent]
        c, s = math.cos(pyaw), math.sin(pyaw)
        pose[t.child] = (px + c * t.x - s * t.y, py + s * t.x + c * t.y, pyaw + t.yaw)
    return pose
