"""The continuum arm: its specification and presets, constant-curvature kinematics, section IK.

SI units: lengths in m, curvature in 1/m, angles in rad. A configuration is an array (n, 3) of
rows (s, kappa, phi), one per section from the base (docs/conventions.md, "Kinematics").

>>> from posecom.robot import forward_kinematics, get_preset
>>> spec = get_preset("default")
"""

from .ik import arc_through, planar_section_ik, section_ik
from .kinematics import (
    arc_displacement,
    arc_lengths_of_sections,
    backbone,
    check_config,
    forward_kinematics,
    sample_backbone,
    section_samples,
    section_transform,
)
from .spec import PRESETS, RobotSpec, base_pose, get_preset, load_spec, spec_from_dict

__all__ = ["PRESETS", "RobotSpec", "arc_displacement", "arc_lengths_of_sections", "arc_through",
           "backbone", "base_pose", "check_config", "forward_kinematics", "get_preset",
           "load_spec", "planar_section_ik", "sample_backbone", "section_ik",
           "section_samples", "section_transform", "spec_from_dict"]
