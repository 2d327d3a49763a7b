"""The 3-D view of a run as ROS messages: a ``visualization_msgs/MarkerArray`` of the leg, the
back plate, the human's and the desired pose and the interaction wrench, and the URDF's frame
transforms as ``tf2_msgs/TFMessage`` bytes (CDR), all in the world frame of MODEL.md §1.

The transforms are serialized through the rosbags type store: the tf2_msgs Python package is not
among the PyPI wheels, so they go into the bag and the Foxglove stream, not onto a ROS topic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from hydroexo_sim.model import ExoModel
from hydroexo_sim.model.equations import link_angles

from ..visual import WORLD_FRAME, Transform, frame_transforms
from ..visual.urdf import TRUNK_VISUAL_LENGTH_M, cylinder_visual_lengths

__all__ = ["ViewScales", "SceneInput", "LegMarkers", "tf_message_cdr", "frame_transforms_cdr", "TF_TOPIC", "TF_TYPE"]

TF_TOPIC, TF_TYPE = "/tf", "tf2_msgs/msg/TFMessage"
_RGBA = {"leg": (0.55, 0.57, 0.62, 1.0), "joint": (0.2, 0.2, 0.22, 1.0), "barrel": (0.15, 0.35, 0.75, 1.0),
         "rod": (0.85, 0.85, 0.88, 1.0), "plate": (0.9, 0.45, 0.1, 1.0), "human": (0.1, 0.7, 0.3, 0.8),
         "desired": (0.95, 0.75, 0.1, 0.9), "force": (0.85, 0.1, 0.1, 1.0), "torque": (0.6, 0.1, 0.7, 1.0),
         "text": (1.0, 1.0, 1.0, 1.0)}


@dataclass(frozen=True)
class ViewScales:
    """How long the wrench arrows are: ``force_m_per_N`` [m/N] and ``torque_m_per_N_m`` [m/(N m)]."""

    force_m_per_N: float = 0.01
    torque_m_per_N_m: float = 0.02


@dataclass(frozen=True)
class SceneInput:
    """One sample of the run, as the view needs it: t [s] (the sample's), q [rad], and when known
    F_hm = [F_x (N), F_y (N), τ_z (N m)], the human's pose x_h and the desired pose x_m (m, m, rad)."""

    t: float
    q: np.ndarray
    wrench: np.ndarray | None = None
    x_h: np.ndarray | None = None
    x_m: np.ndarray | None = None


def _point(x: float, y: float, z: float = 0.0) -> Point:
    return Point(x=float(x), y=float(y), z=float(z))


def _colour(name: str) -> ColorRGBA:
    r, g, b, a = _RGBA[name]
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _yaw(yaw: float) -> Quaternion:
    return Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))


class LegMarkers:
    """Draws samples as a ``MarkerArray``: the leg (ankle→knee→hip→shoulders), joints, cylinders
    (barrel and rod), back plate, and when known the interaction force (an arrow from the contact,
    scaled by ``scales``), the torque τ_z (an arrow along +z, out of the sagittal plane), the
    human's pose x_h, the desired pose x_m, and a text with t and the wrench.

    The markers are built once and updated in place (building a Marker costs ~0.15 ms in rclpy);
    each call returns the same message object, refilled."""

    def __init__(self, model: ExoModel, scales: ViewScales = ViewScales()):
        self.model, self.scales = model, scales
        self.barrel = np.asarray(cylinder_visual_lengths(model.params)[0])
        self._m: dict[str, Marker] = {}
        self.array = MarkerArray()

    def _get(self, ns: str, kind: int, colour: str, scale: tuple[float, float, float]) -> Marker:
        m = self._m.get(ns)
        if m is None:
            m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, color=_colour(colour), lifetime=Duration(),
                       scale=Vector3(x=scale[0], y=scale[1], z=scale[2]), pose=Pose(orientation=Quaternion(w=1.0)))
            m.header.frame_id = WORLD_FRAME
            self._m[ns] = m
        return m

    def _line(self, ns: str, kind: int, colour: str, scale: tuple[float, float, float], pts: list) -> Marker:
        m = self._get(ns, kind, colour, scale)
        m.points = [_point(*x) for x in pts]
        return m

    def _pose_arrow(self, ns: str, colour: str, x: npt.ArrayLike, length: float = 0.15) -> Marker:
        """A pose (x, y, θ) as an arrow from (x, y) along the trunk direction θ."""
        x = np.asarray(x, dtype=float)
        tip = x[:2] + length * np.array([math.cos(x[2]), math.sin(x[2])])
        return self._line(ns, Marker.ARROW, colour, (0.012, 0.03, 0.04), [x[:2], tip])

    def __call__(self, s: SceneInput, stamp: Any) -> MarkerArray:
        """The scene at sample ``s``; ``stamp``: builtin_interfaces/Time of the markers' headers."""
        joints, a, b, _ = self.model.skeleton(s.q)
        phi3 = float(link_angles(s.q)[2])  # the trunk's angle, MODEL.md §1
        hip, contact = joints[:, 2], joints[:, 3]
        shoulders = hip + TRUNK_VISUAL_LENGTH_M * np.array([math.cos(phi3), math.sin(phi3)])
        out = [self._line("leg", Marker.LINE_STRIP, "leg", (0.05, 0.0, 0.0), [*joints[:, :3].T, shoulders]),
               self._line("joints", Marker.SPHERE_LIST, "joint", (0.07, 0.07, 0.07), list(joints[:, :3].T))]
        d = a - b
        mid = b + d / np.linalg.norm(d, axis=0) * self.barrel  # where each barrel ends and its rod shows
        # one marker per part for the three cylinders (segment i is the ankle's, knee's, hip's)
        out.append(self._line("cylinders/barrel", Marker.LINE_LIST, "barrel", (0.036, 0.0, 0.0),
                              [x for i in range(3) for x in (b[:, i], mid[:, i])]))
        out.append(self._line("cylinders/rod", Marker.LINE_LIST, "rod", (0.016, 0.0, 0.0),
                              [x for i in range(3) for x in (mid[:, i], a[:, i])]))
        plate = self._get("back_plate", Marker.CUBE, "plate", (0.2, 0.02, 0.16))
        plate.pose = Pose(position=_point(*contact), orientation=_yaw(phi3))
        out.append(plate)
        text = f"t = {s.t:.3f} s"
        if s.wrench is not None:
            f = np.asarray(s.wrench, dtype=float)
            out.append(self._line("wrench/force", Marker.ARROW, "force", (0.015, 0.035, 0.04),
                                  [contact, contact + self.scales.force_m_per_N * f[:2]]))
            torque = self._get("wrench/torque", Marker.ARROW, "torque", (0.015, 0.035, 0.04))
            torque.points = [_point(*contact), _point(contact[0], contact[1], self.scales.torque_m_per_N_m * f[2])]
            out.append(torque)
            text += f"\nF = ({f[0]:+.1f}, {f[1]:+.1f}) N  tau = {f[2]:+.2f} N m"
        if s.x_h is not None:
            out.append(self._pose_arrow("human", "human", s.x_h))
        if s.x_m is not None:
            out.append(self._pose_arrow("desired", "desired", s.x_m))
        label = self._get("text", Marker.TEXT_VIEW_FACING, "text", (0.0, 0.0, 0.05))
        label.pose = Pose(position=_point(*(contact + np.array([0.15, 0.25]))), orientation=Quaternion(w=1.0))
        label.text = text
        out.append(label)
        for m in out:
            m.header.stamp = stamp
        self.array.markers = out
        return self.array


def tf_message_cdr(typestore: Any, transforms: list[Transform], stamp_ns: int) -> bytes:
    """``tf2_msgs/msg/TFMessage`` (CDR bytes) of ``transforms`` at ``stamp_ns`` [ns]."""
    t = typestore.types
    stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    msgs = []
    for tr in transforms:
        h = t["std_msgs/msg/Header"](stamp=stamp, frame_id=tr.parent)
        q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(tr.yaw / 2), w=math.cos(tr.yaw / 2))
        v = t["geometry_msgs/msg/Vector3"](x=float(tr.x), y=float(tr.y), z=0.0)
        msgs.append(t["geometry_msgs/msg/TransformStamped"](
            header=h, child_frame_id=tr.child, transform=t["geometry_msgs/msg/Transform"](translation=v, rotation=q)))
    return bytes(typestore.serialize_cdr(t[TF_TYPE](transforms=msgs), TF_TYPE))


def frame_transforms_cdr(typestore: Any, model: ExoModel, q: npt.ArrayLike, stamp_ns: int) -> bytes:
    """The URDF's transforms at posture ``q``, as :func:`tf_message_cdr`."""
    return tf_message_cdr(typestore, frame_transforms(model, q), stamp_ns)
