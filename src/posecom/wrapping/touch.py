"""The wrap planner's sense of touch: taxels placed on a planar configuration and queried.

The planner (:mod:`posecom.wrapping.planner`) sees the object only through the distance of each
taxel's backbone point to the surface, which a real arm feels as touch (within
radius + tolerance), no touch, or blocked (closer than radius - tolerance).

Sensing cost: distance is 1-Lipschitz, so each taxel's latest exact distance minus how far it
has moved since is a lower bound on its distance now. A taxel is queried only when its bound
comes within the threshold of the decision at hand (radius - tolerance for admissibility,
radius + tolerance for touch). Culling never changes a decision, only the number of queries
(``test_culling_does_not_change_the_wrap``).
"""

import dataclasses
import functools
import math

import numpy as np

from ..sensing.skin import row_norms
from ..tolerances import TABLE_SLACK
from . import planar


@dataclasses.dataclass(eq=False)
class SensedPose:
    """A planar configuration with its taxels placed and sensed.

    ``s``, ``k`` (n,) are the section lengths (m) and signed curvatures (1/m); ``sigma`` (t,)
    the taxels' arc lengths (m), ``section`` (t,) their section, ``world`` (t, 3) their
    backbone points (m). ``distance`` (t,) is exact (and ``closest`` (t, 3) set) for every
    taxel whose bound came within ``limit`` of the surface, a lower bound elsewhere
    (``closest`` NaN); see :meth:`TouchSensor.refine`.
    """

    s: np.ndarray
    k: np.ndarray
    sigma: np.ndarray
    section: np.ndarray
    world: np.ndarray
    distance: np.ndarray
    closest: np.ndarray
    limit: float = -math.inf

    @functools.cached_property
    def bounds(self):
        return planar.section_bounds(self.s)

    @functools.cached_property
    def starts(self):
        """Start points and headings of the sections (:func:`.planar.section_starts`)."""
        return planar.section_starts(self.s, self.k)

    def first_taxel(self, section):
        """Index of the first taxel on ``section`` (taxels are ordered along the arm)."""
        return int(np.searchsorted(self.sigma, self.bounds[section]))


class TouchSensor:
    """The tactile skin of an arm on one wrapping plane, with each taxel's distance bound.

    Parameters
    ----------
    surface : object
        Distance engine with ``query(points (k, 3)) -> (distance, closest, face)``.
    spec : RobotSpec
    plane : WrapPlane

    Attributes
    ----------
    clear, touch : float
        radius - tolerance (closer is blocked) and radius + tolerance (closer touches), m.
    queries : int
        Taxel distance queries made so far.
    ref_distance, ref_point : ndarray, shapes (t,), (t, 3)
        Each taxel's latest exact distance (m) and where it was measured: the bounds' origin.
    """

    def __init__(self, surface, spec, plane):
        self.surface, self.spec, self.plane = surface, spec, plane
        self.r, self.tol = spec.radius, spec.contact_tolerance
        self.clear, self.touch = self.r - self.tol, self.r + self.tol
        self.origin, self.u, self.w = plane.origin, plane.u_axis, plane.w_axis
        self.queries = 0
        most = math.ceil(spec.n_sections * spec.s_max / spec.taxel_spacing) + 2
        self.ref_distance, self.ref_point = np.zeros(most), np.zeros((most, 3))

    def to_world(self, uw):
        return self.origin + uw[..., :1] * self.u + uw[..., 1:2] * self.w

    def bound(self, first, world):
        """Lower bounds on the distances of taxels ``first``.. placed at ``world`` (t, 3)."""
        last = first + len(world)
        return self.ref_distance[first:last] - row_norms(world - self.ref_point[first:last],
                                                          keepdims=False)

    def measure(self, first, world, distance, closest, limit):
        """Query, in place, the taxels ``first``.. whose bound is within ``limit``."""
        self.query_taxels(first, np.flatnonzero((distance <= limit) & np.isnan(closest[:, 0])),
                          world, distance, closest)

    def query_taxels(self, first, need, world, distance, closest):
        """Query, in place, the taxels ``first + need``: ``need`` (k,) indexes ``world`` (t, 3)."""
        if len(need):
            at = world[need]
            d, c, _ = self.surface.query(at)
            distance[need], closest[need] = d, c
            self.ref_distance[first + need], self.ref_point[first + need] = d, at
            self.queries += len(need)

    def sense(self, s, k):
        """Configuration (s, k) with its taxels placed and bounded (nothing queried yet)."""
        sigma = planar.taxel_arcs(float(np.sum(s)), self.spec.taxel_spacing)
        uw, _, section = planar.planar_backbone(s, k, sigma)
        world = self.to_world(uw)
        return SensedPose(s.copy(), k.copy(), sigma, section, world, self.bound(0, world),
                          np.full(world.shape, np.nan))

    def refine(self, pose, limit):
        """Make ``pose``'s distances exact wherever their bound is within ``limit``; returns it."""
        if limit > pose.limit:
            self.measure(0, pose.world, pose.distance, pose.closest, limit)
            pose.limit = limit
        return pose

    def admissible(self, pose):
        """No taxel blocked and no backbone point below the table."""
        self.refine(pose, self.clear)
        return bool(pose.distance.min() >= self.clear and pose.world[:, 2].min() >= -TABLE_SLACK)

    def touching(self, pose):
        """Boolean mask (t,) of the taxels within radius + tolerance of the surface."""
        return self.refine(pose, self.touch).distance <= self.touch
