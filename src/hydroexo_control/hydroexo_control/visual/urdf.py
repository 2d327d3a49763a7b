"""A URDF of the exoskeleton, generated from its model parameters (``config/exoskeleton.yaml``).

Frames follow MODEL.md §1: ``world`` (x forward, y up, z out of the sagittal plane), ``foot``
fixed to it with its x axis along φ_0 = π, and one frame per link whose x axis runs along the link
(φ1, φ2, φ3) from its proximal joint; joints turn about z, counter-clockwise positive, so the
URDF's joint positions are the model's q. ``back_plate_link`` (the plate) sits L_c up the trunk;
``back_plate``, the frame of /hydroexo/wrench, is at the same point with the world's axes (the
wrench is given in world axes, MODEL.md §3), so it is a transform from ``world`` (:mod:`.scene`),
not a link. Each cylinder is a passive pivot on its proximal mount B_i
and a prismatic rod whose value is the cylinder length ℓ_i, reaching the distal mount A_i
(:func:`hydroexo_sim.model.equations.cylinder_mounts`); their values come with the transforms of
:mod:`.scene` (a robot_state_publisher given only q would leave them at zero).

Only the z inertia of each link is the model's (a planar model); x and y are set equal to it so
that the tensor is valid for tools that check it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from hydroexo_sim.model import ExoModel, ExoParams

__all__ = ["TreeJoint", "kinematic_tree", "JOINTS", "LINKS", "CYLINDER_LINK", "WORLD_FRAME", "BACK_PLATE_FRAME",
           "PLATE_LINK", "TRUNK_VISUAL_LENGTH_M", "cylinder_visual_lengths", "urdf_xml"]

WORLD_FRAME = "world"  # = hydroexo_control.ros.topics.WORLD_FRAME (this package has no ROS import)
#: = topics.WRENCH_FRAME: the F/T sensor's frame, at the contact with the WORLD's axes (the wrench's
#: components are world axes, MODEL.md §3); not a URDF link, a transform of its own (scene.py)
BACK_PLATE_FRAME = "back_plate"
PLATE_LINK = "back_plate_link"  # the plate itself, turned with the trunk
JOINTS = ("ankle", "knee", "hip")
LINKS = ("foot", "shank", "thigh", "upper_body")  # LINKS[i] is joint i's proximal link, LINKS[i + 1] its distal
#: cylinder i sits on link CYLINDER_LINK[i] (proximal, its mount B_i) and acts on LINKS[i + 1]
CYLINDER_LINK = LINKS[:3]
TRUNK_VISUAL_LENGTH_M = 0.55  # drawing only: hip to shoulders (the model has no trunk length)
_LINK_RADIUS_M = 0.025
_BARREL_RADIUS_M, _ROD_RADIUS_M = 0.018, 0.008
_COLOURS = {"frame": (0.55, 0.57, 0.62, 1.0), "barrel": (0.15, 0.35, 0.75, 1.0), "rod": (0.85, 0.85, 0.88, 1.0),
            "plate": (0.9, 0.45, 0.1, 1.0)}


@dataclass(frozen=True)
class TreeJoint:
    """One URDF joint: ``child``'s frame sits at (x, y) [m], turned by ``yaw`` [rad], in ``parent``'s
    frame, then moved by the joint's value (revolute/continuous: about z; prismatic: along x)."""

    name: str
    kind: str  # fixed | revolute | continuous | prismatic
    parent: str
    child: str
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


def kinematic_tree(p: ExoParams) -> list[TreeJoint]:
    """Every joint of the URDF, parents before children (the one place its geometry is set)."""
    offsets = {"ankle": 0.0, "knee": p.L_s, "hip": p.L_t}
    tree = [TreeJoint("foot_fixed", "fixed", WORLD_FRAME, "foot", yaw=math.pi)]
    tree += [TreeJoint(j, "revolute" if j == "knee" else "continuous", LINKS[i], LINKS[i + 1], offsets[j])
             for i, j in enumerate(JOINTS)]  # the model limits only the knee, to (0, π)
    tree.append(TreeJoint("back_plate_fixed", "fixed", "upper_body", PLATE_LINK, p.L_c))
    for i, j in enumerate(JOINTS):
        tree.append(TreeJoint(f"{j}_cylinder_pivot", "continuous", CYLINDER_LINK[i], f"{j}_cylinder_barrel",
                              offsets[j] - float(p.mount_b[i])))
        tree.append(TreeJoint(f"{j}_cylinder_length", "prismatic", f"{j}_cylinder_barrel", f"{j}_cylinder_rod"))
    return tree


def cylinder_visual_lengths(p: ExoParams) -> tuple[np.ndarray, np.ndarray]:
    """(barrel, rod) drawing lengths (3,) [m]: each 0.6 of the cylinder's length at q*, so the rod
    stays inside the barrel over the stroke the model allows."""
    length = np.asarray(ExoModel(p).skeleton(p.q_star)[3])
    return 0.6 * length, 0.6 * length


def _origin(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, pitch: float = 0.0) -> str:
    return f'<origin xyz="{x:.12g} {y:.12g} 0" rpy="0 {pitch:.12g} {yaw:.12g}"/>'  # exact enough to compose


def _rgba(name: str) -> str:
    return f'<material name="{name}"><color rgba="{" ".join(f"{c:g}" for c in _COLOURS[name])}"/></material>'


def _rod_visual(length: float, radius: float, colour: str, start: float = 0.0) -> str:
    """A cylinder along the frame's x axis from x = start to start + length (URDF cylinders lie along z)."""
    return (f'<visual>{_origin(start + length / 2, pitch=math.pi / 2)}<geometry><cylinder length="{length:.6g}" '
            f'radius="{radius:.6g}"/></geometry>{_rgba(colour)}</visual>')


def _inertial(mass: float, com_along: float, com_normal: float, izz: float) -> str:
    return (f'<inertial>{_origin(com_along, com_normal)}<mass value="{mass:.6g}"/>'
            f'<inertia ixx="{izz:.6g}" ixy="0" ixz="0" iyy="{izz:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>')


def _joint_limits(p: ExoParams) -> tuple[np.ndarray, np.ndarray]:
    """(effort [N m], velocity [rad/s]) per joint at the square posture q*: full supply pressure on
    the piston side, and the no-load speed of a fully open valve (k_q1 u_max sqrt(P_s − P_r))."""
    m = ExoModel(p)
    h = m.moment_arm(p.q_star)
    effort = (p.Ps - p.Pr) * p.A1 * h
    velocity = p.kq1 * p.u_max * math.sqrt(p.Ps - p.Pr) / (p.A1 * h)
    return effort, velocity


def urdf_xml(p: ExoParams, name: str = "hydroexo") -> str:
    """The URDF (a string) of the machine of ``p``."""
    effort, velocity = _joint_limits(p)
    barrel, rod = cylinder_visual_lengths(p)
    foot_len = float(p.mount_b[0]) + 0.05
    inertia = {"shank": (p.m_s, p.L_Gs, p.h_Gs, p.I_s), "thigh": (p.m_t, p.L_Gt, p.h_Gt, p.I_t),
               "upper_body": (p.m_ub, p.L_Gub, p.h_Gub, p.I_ub)}
    # the foot frame is turned by π: +0.04 in it is 0.04 below the ankle in the world
    body = {"foot": f'<visual>{_origin(-foot_len / 2 + 0.05, 0.04)}<geometry><box size="{foot_len:.6g} 0.03 '
                    f'0.09"/></geometry>{_rgba("frame")}</visual>',
            PLATE_LINK: f'<visual>{_origin(0.0, -0.03)}<geometry><box size="0.16 0.02 0.2"/></geometry>'
                              f'{_rgba("plate")}</visual>'}
    for link, length in (("shank", p.L_s), ("thigh", p.L_t), ("upper_body", TRUNK_VISUAL_LENGTH_M)):
        body[link] = _rod_visual(length, _LINK_RADIUS_M, "frame") + _inertial(*inertia[link])
    for i, j in enumerate(JOINTS):
        body[f"{j}_cylinder_barrel"] = _rod_visual(float(barrel[i]), _BARREL_RADIUS_M, "barrel")
        body[f"{j}_cylinder_rod"] = _rod_visual(float(rod[i]), _ROD_RADIUS_M, "rod", -float(rod[i]))
    out = ['<?xml version="1.0"?>', "<!-- generated by python -m hydroexo_control.urdf from the model parameters "
           "(config/exoskeleton.yaml); do not edit -->", f"<robot name={quoteattr(name)}>",
           f'<link name="{WORLD_FRAME}"/>']
    for tj in kinematic_tree(p):
        out.append(f'<link name="{tj.child}">{body[tj.child]}</link>')
        joint = (f'<joint name="{tj.name}" type="{tj.kind}"><parent link="{tj.parent}"/><child link="{tj.child}"/>'
                 f"{_origin(tj.x, tj.y, tj.yaw)}")
        if tj.kind != "fixed":
            joint += f'<axis xyz="{"1 0 0" if tj.kind == "prismatic" else "0 0 1"}"/>'
        if tj.name in JOINTS:
            i = JOINTS.index(tj.name)
            bounds = f'lower="0" upper="{math.pi:.6g}" ' if tj.kind == "revolute" else ""
            joint += (f'<limit {bounds}effort="{effort[i]:.6g}" velocity="{velocity[i]:.6g}"/>'
                      f'<dynamics damping="{p.B[i]:.6g}"/>')
        elif tj.kind == "prismatic":  # passive: its value is the cylinder length
            joint += '<limit lower="0" upper="2" effort="0" velocity="0"/>'
        out.append(joint + "</joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"
