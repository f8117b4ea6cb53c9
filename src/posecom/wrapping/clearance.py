"""Refuse an object that blocks the arm before any wrap starts.

Every wrap starts from a fixed initial configuration near the base axis
(:meth:`posecom.wrapping.planes.WrapPlane.initial_config`); an object placed over it leaves the
planner nothing to do but report "the initial configuration already touches or penetrates the
object" on every wrap. :func:`check_initial_clearance` says so once, up front, with the fix.
"""

import numpy as np

from ..errors import MeshError
from ..robot.kinematics import sample_backbone
from .planes import AXIS_CLEARANCE

#: Gap (m) the arm's surface must keep from the object in every initial configuration: twice
#: the contact tolerance (0.5 mm), so the first enclosing step starts clear of a touch.
CLEARANCE_MARGIN = 0.001
#: Backbone sample spacing (m) of the check: the distance between samples misses the true
#: closest approach by at most half of it (distance is 1-Lipschitz), 0.25 mm here.
CLEARANCE_SAMPLE_SPACING = 0.0005


def check_initial_clearance(obj, spec, planes):
    """Raise if any plane's initial configuration comes near or into the object.

    The backbone of every plane's initial configuration (the part that cannot give way,
    :meth:`~posecom.wrapping.planes.WrapPlane.rigid_start`) is sampled every
    :data:`CLEARANCE_SAMPLE_SPACING` from the base point; the object blocks the arm when a
    sample lies closer than ``spec.radius +`` :data:`CLEARANCE_MARGIN` to the surface, or inside
    it. Inside is tested at the base point only: a backbone that starts outside and ends up
    inside crosses the surface, and the sample nearest the crossing is then at most half a
    spacing (well under the threshold) from it.

    Parameters
    ----------
    obj : SceneObject
        The placed object (its ``distance`` engine is used).
    spec : RobotSpec
    planes : sequence of WrapPlane

    Returns
    -------
    float
        Smallest distance (m) from the arm's surface (backbone distance less the radius) to the
        object over all planes; ``inf`` for no planes.

    Raises
    ------
    MeshError
        One line naming the closest blocked plane, its distance from the arm and the fix.
    """
    if len(planes) and obj.distance.contains(spec.base[None, :3, 3])[0]:
        raise MeshError(_blocked_message(planes[0], 0.0))
    worst, worst_plane = np.inf, None
    for plane in planes:
        points = sample_backbone(plane.rigid_start(spec), CLEARANCE_SAMPLE_SPACING,
                                 spec.base)[0]
        gap = obj.distance.min_distance(points) - spec.radius
        if gap < worst:
            worst, worst_plane = gap, plane
    if worst < CLEARANCE_MARGIN:
        raise MeshError(_blocked_message(worst_plane, worst))
    return float(worst)


def _blocked_message(plane, gap):
    """One-line MeshError message for a plane whose arm surface is ``gap`` (m) from the object."""
    where = "it intersects the arm" if gap <= 0.0 else f"{1e3 * gap:.1f} mm from the arm"
    keeps = f"{1e2 * AXIS_CLEARANCE:g} cm"
    return (f"the object blocks the arm's initial configuration on {plane.name} ({where}): "
            f"move it away from the base axis (default placement keeps {keeps}), scale it "
            f"down, or use a robot whose initial configuration clears it (its kappa_max and "
            f"sections set where the arm starts)")
