"""Whether the arm can work on an object where it stands (the simulator's scene checks).

:func:`check_placement` refuses an object below the table, out of reach, or on the robot base,
each in one line that names the fix; :func:`scale_hint` says which ``--scale`` makes a mesh
written in other units than metres a tabletop object.
"""

import numpy as np

from posecom.errors import MeshError

__all__ = ["DEFAULT_CLEARANCE", "DEFAULT_REACH", "FILE_UNITS", "applied_scale", "check_placement",
           "scale_hint"]

#: Default reach (m) for :func:`check_placement`: 3 sections of at most 0.15 m (paper, section 4).
DEFAULT_REACH = 0.45
#: Default clearance (m) an object keeps from the robot base point.
DEFAULT_CLEARANCE = 0.02
#: Units a mesh file is often written in, as factors to metres (the first that makes an object
#: of tabletop size is suggested).
FILE_UNITS = ((1e-3, "millimetres"), (1e-2, "centimetres"), (0.0254, "inches"))


def scale_hint(size, applied=1.0):
    """The ``--scale`` that makes an object ``size`` (m) across a tabletop one, as a phrase.

    For an object over 60 cm: the factor of each of :data:`FILE_UNITS` that makes it 2-60 cm
    (``"it is 80 m across: a file in millimetres needs --scale 0.001"``; two when both fit,
    e.g. centimetres and inches); else "". ``applied`` is the scale already applied to the
    file (``--scale``): the factors are the file's, and a file of tabletop size as it is
    is told to drop ``--scale``.
    """
    file_size = size / applied
    if size > 0.6 and applied != 1.0 and 0.02 <= file_size <= 0.6:
        return (f"it is {size:.3g} m across with --scale {applied:g}; the file itself is "
                f"{100 * file_size:.3g} cm across: drop --scale")
    fits = [(factor, unit) for factor, unit in FILE_UNITS
            if size > 0.6 and 0.02 <= file_size * factor <= 0.6]
    if not fits:
        return ""
    return f"it is {size:.3g} m across: a file in " + ", in ".join(
        f"{unit} needs --scale {factor:g}" for factor, unit in fits)


def applied_scale(obj):
    """The uniform scale an object's placement applied to its file (its transform's)."""
    return float(abs(np.linalg.det(np.asarray(obj.transform, float)[:3, :3])) ** (1 / 3))


def check_placement(obj, base_point=(0.0, 0.0, 0.0), *, reach=DEFAULT_REACH,
                    clearance=DEFAULT_CLEARANCE):
    """Raise if the robot cannot work on the object where it is.

    Parameters
    ----------
    obj : SceneObject
        The placed object.
    base_point : array-like, shape (3,)
        The robot base point (world frame).
    reach, clearance : float
        Largest and smallest admissible distance (m) from the base point to the surface.

    Returns
    -------
    float
        Distance (m) from the base point to the object's surface.

    Raises
    ------
    MeshError
        If the object is mostly below the table (min z < -1e-4 or max z <= 0), out of reach, or
        encloses the base point or comes within ``clearance`` of it; the message names the fix.
    """
    base = np.asarray(base_point, dtype=np.float64).reshape(1, 3)
    size = float(np.max(np.ptp(obj.bounds, axis=0)))
    hint = scale_hint(size, applied_scale(obj))  # a file in mm, cm, inches
    zmin, zmax = obj.bounds[:, 2]
    if zmin < -1e-4 or zmax <= 0.0:
        raise MeshError(f"object {obj.name!r} lies below the table (z from {zmin:.4g} to "
                        f"{zmax:.4g} m, table at z = 0); "
                        + (hint or "use --recentre to stand it on the table"))
    d = float(obj.distance.distance(base)[0])
    if d > reach:
        fix = (hint if hint else "units must be metres - use --fit-region or --scale"
               if size > reach else f"it is {100 * size:.3g} cm across and stands too far: "
               f"--recentre (the default) places it beside the arm")
        raise MeshError(f"object {obj.name!r} is out of reach: {d:.3g} m from the robot base, "
                        f"reach {reach:.3g} m; {fix}")
    if d < clearance or obj.distance.contains(base)[0]:
        raise MeshError(f"object {obj.name!r} intersects or comes within {clearance:.3g} m of "
                        f"the robot base (distance {d:.3g} m); "
                        + (hint or "move it away with --recentre, or --fit-region/--scale to "
                                   "shrink it"))
    return d
