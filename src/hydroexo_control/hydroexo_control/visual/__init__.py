"""Pictures of the machine: its URDF (:mod:`.urdf`) and its pose for a 3-D view (:mod:`.scene`),
both from the model parameters (``config/exoskeleton.yaml``). No ROS import."""
from .scene import Transform, compose, frame_transforms, joint_values
from .urdf import BACK_PLATE_FRAME, JOINTS, PLATE_LINK, WORLD_FRAME, kinematic_tree, urdf_xml

__all__ = ["Transform", "compose", "frame_transforms", "joint_values", "kinematic_tree", "urdf_xml", "JOINTS",
           "WORLD_FRAME", "BACK_PLATE_FRAME", "PLATE_LINK"]
