"""Wrapping the arm around the object by touch (paper section 3.1).

:func:`wrapping_planes` and :func:`planes_for_region` give the wrap set (the pencil of planes
about the base axis, each wrapped ``ccw`` and ``cw``, and ``cw-low`` beyond the paper);
:func:`plan_wrap` wraps the arm on one
plane with the enclosing and advancing steps and returns a :class:`WrapResult`;
:func:`check_initial_clearance` refuses an object that blocks the arm's initial poses.
"""

from .clearance import check_initial_clearance
from .planes import (
    ALL_DIRECTIONS,
    DEFAULT_PLANE_COUNT,
    DEFAULT_TILT_RANGE,
    DIRECTIONS,
    PLANE_SPACING,
    WrapPlane,
    planes_for_region,
    wrapping_planes,
)
from .planner import PlannerSettings, plan_wrap
from .result import WrapResult

__all__ = ["ALL_DIRECTIONS", "DEFAULT_PLANE_COUNT", "DEFAULT_TILT_RANGE", "DIRECTIONS",
           "PLANE_SPACING", "PlannerSettings", "WrapPlane", "WrapResult", "check_initial_clearance",
           "plan_wrap", "planes_for_region", "wrapping_planes"]
