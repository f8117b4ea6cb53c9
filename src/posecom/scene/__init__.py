"""The objects the robot touches: built-in shapes, user meshes, the generality test set.

Every :class:`SceneObject` is a mesh in the world frame (robot base at the origin, z up, table
z = 0, metres) with its closest-point engine :class:`SurfaceDistance` (``obj.distance``).
:func:`builtin_object` makes the paper's six shapes (:data:`BUILTIN_OBJECTS`); :func:`load_mesh`
reads a file and stands it on the table beside the arm (docs/conventions.md, "Placement");
:func:`generality_set` and :func:`testset_object` give the objects nobody tuned on;
:func:`check_placement` refuses an object the arm cannot work on where it stands.
"""

from .geometry import SurfaceDistance, profile_arc, profile_line, revolve
from .objects import (
    BUILTIN_OBJECTS,
    DEFAULT_OBJECT,
    ObjectInfo,
    SceneObject,
    builtin_object,
    export_object,
    fit_limits,
    list_objects,
    load_mesh,
    place_on_table,
)
from .placement import FILE_UNITS, applied_scale, check_placement, scale_hint
from .testset import check_members, generality_set, held_out_set, testset_object

__all__ = ["BUILTIN_OBJECTS", "DEFAULT_OBJECT", "FILE_UNITS", "ObjectInfo", "SceneObject",
           "SurfaceDistance", "applied_scale", "builtin_object", "check_members",
           "check_placement", "export_object",
           "fit_limits", "generality_set", "held_out_set", "list_objects", "load_mesh",
           "place_on_table", "profile_arc", "profile_line", "revolve", "scale_hint",
           "testset_object"]
