"""Which wraps that touched nothing say that their plane is empty.

A wrap of a sweeping direction (:data:`SWEEPING_DIRECTIONS`) that touched nothing swept its
plane to the arm's bounds: the object does not cut that plane within reach, and T gets
free-space points on it (:func:`posecom.gpis.data.free_points`). The wrapping planes are a
pencil about the base axis (paper Fig. 4), and the tilts whose planes cut a connected object
are an interval: an empty plane between two planes whose wraps touched the object, or on one
of them (wrapped in another direction), contradicts them. It is a skin that did not sense (a
dropout, a cable), not an empty plane, and its free-space points would put "outside" labels
through the object's inside (before: the apple's F-score@5 mm 0.98 -> 0.94, still stopped as
known). Such a wrap adds no free space, and a warning names it (:func:`warn_contradicted`).
Of the 400 empty sweeping wraps among the workspace set's 48 on each of 48 objects (the
generality set, held-out draws 1 and 12), none was contradicted.
"""

import warnings

import numpy as np

from ..errors import DataWarning
from .checks import normal_tilt

#: Directions whose wrap, when it touches nothing, has swept its plane to the arm's length and
#: curvature bounds, so that the object does not cut the plane within the arm's reach: of the
#: 94 planes of the 24 generality objects where a ccw or cw wrap touched nothing, no wrap of
#: the other two directions touched (a cw-low wrap, aimed past its riser, can miss an object
#: the others touch: 34 planes). docs/estimation.md, "A third initial configuration".
SWEEPING_DIRECTIONS = ("ccw", "cw")

#: Rounding (m, and unit-vector components) under which two planes' traces on the table are
#: the same line: planes of one pencil, about one base axis (a turntable's angles give others).
_TRACE_DECIMALS = 4
#: Angle (rad) within which two planes of a pencil are one plane.
_SAME_PLANE = 1e-6


def empty_sweeps(observations):
    """Indices of the wraps of a sweeping direction that touched nothing."""
    return [i for i, o in enumerate(observations)
            if o.direction in SWEEPING_DIRECTIONS and not len(o.contact_points)]


def _pencil(normal, point):
    """(key of the plane's pencil: its trace on the table z = 0, the plane's tilt (rad) from
    the table), or None for a plane parallel to the table (in every pencil). A wrapping
    plane's tilt is in [0, pi/2] (:class:`~posecom.wrapping.planes.WrapPlane`), so within a
    pencil the tilt alone orders its planes."""
    n = np.asarray(normal, float)
    a = np.cross(n, (0.0, 0.0, 1.0))
    if np.linalg.norm(a) < 1e-6:
        return None
    a /= np.linalg.norm(a)
    if a[np.argmax(np.abs(a) > 1e-9)] < 0:  # one sign for one line
        a = -a
    b = np.cross(a, (0.0, 0.0, 1.0))
    # the trace's point closest to the origin: on the table, in the plane, orthogonal to a
    foot = b * (n @ np.asarray(point, float)) / (n @ b)
    key = tuple(np.round(np.concatenate([a, foot]), _TRACE_DECIMALS) + 0.0)
    return key, normal_tilt(n)


def contradicted(observations):
    """Indices of the empty sweeping wraps (:func:`empty_sweeps`) whose plane lies between two
    planes of its pencil that wraps touched the object on, or is one of them (a dropout)."""
    touched = {}
    for o in observations:
        pencil = _pencil(o.plane_normal, o.plane_point)
        if len(o.contact_points) and pencil is not None:
            touched.setdefault(pencil[0], []).append(pencil[1])
    out = []
    for i in empty_sweeps(observations):
        pencil = _pencil(observations[i].plane_normal, observations[i].plane_point)
        angles = touched.get(pencil[0], []) if pencil is not None else []
        if angles and min(angles) - _SAME_PLANE <= pencil[1] <= max(angles) + _SAME_PLANE:
            out.append(i)
    return out


def warn_contradicted(observations, source, before=()):
    """A DataWarning naming the empty wraps :func:`contradicted` finds (those not in
    ``before``, indices already said); returns their indices, ``before`` included."""
    now, before = contradicted(observations), set(before)
    new = [i for i in now if i not in before]
    if new:
        keys = ", ".join(observations[i].key for i in new)
        warnings.warn(f"{source}: the wrap of plane {keys} touched nothing, yet wraps on planes "
                      f"either side of it touched the object, which then cuts it too: a skin "
                      f"that did not sense? Its plane is not taken as free space", DataWarning,
                      stacklevel=4)
    return now
