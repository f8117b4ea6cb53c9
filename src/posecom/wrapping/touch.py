"""The wrap planner's sense of touch: taxels placed on a planar configuration and queried.

The planner (:mod:`posecom.wrapping.planner`) sees the object only through the distance of each
taxel's backbone point to the surface, which a real arm feels as touch (within
radius + tolerance), no touch, or blocked (closer than radius - tolerance).

Sensing cost: distance is 1-Lipschitz, so each taxel's latest exact distance minus how far it
has moved since is a lower bound on its distance now. A taxel is queried only when its bound
comes within the threshold of the decision at hand (radius - tolerance for admissibility,
radius + tolerance for touch). Culling never changes a decision, only the number of queries
(``test_culling_does_not_change_the_wrap``).

A plane that passes farther than radius + tolerance from every vertex of the mesh, all on one
side, never touches it: every taxel's distance is at least that gap (:class:`PlaneGap`), and
no decision asks for more than whether a distance is below radius + tolerance. Such a wrap
(the arm curls through its whole range in free space, 0.6-0.9 s of queries on the workspace's
steepest planes above a small object) is made without a query, and is the same wrap
(``test_a_plane_clear_of_the_object_gives_the_same_wraps``).
"""

import dataclasses
import functools
import math

import numpy as np

from ..errors import ConfigError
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


class PlaneGap:
    """A distance engine for taxels on a plane clear of the mesh: the gap as their distance.

    Parameters
    ----------
    surface : object
        The mesh's engine (``query``, ``vertices``).
    plane : WrapPlane
    gap : float
        The smallest distance (m) of a mesh vertex to the plane, all on one side of it.

    Notes
    -----
    A point at distance ``o`` from the plane is at least ``gap - o`` from the mesh (every
    mesh point is a convex combination of vertices at least ``gap`` beyond the plane). That
    bound is returned as the distance, and the point as its closest point, where it exceeds
    ``touch``; a query with any point nearer is answered by ``surface`` itself, exactly.
    """

    def __init__(self, surface, plane, gap, touch):
        self.surface, self.gap, self.touch = surface, gap, touch
        self.origin, self.normal = plane.origin, plane.normal

    @classmethod
    def around(cls, surface, plane, touch):
        """``surface`` as seen from ``plane``: a PlaneGap if the plane is clear of the mesh
        by more than ``touch`` (m), else ``surface`` itself."""
        vertices = getattr(surface, "vertices", None)
        if vertices is None or not len(vertices):
            return surface
        side = (np.asarray(vertices, float) - plane.origin) @ plane.normal
        low, high = float(side.min()), float(side.max())
        gap = low if low > 0 else -high if high < 0 else 0.0  # 0: the plane cuts the mesh
        return cls(surface, plane, gap, touch) if gap > touch else surface

    def query(self, points):
        """(distance, closest, face) of ``points`` (k, 3): the gap's bound, or the exact."""
        p = np.asarray(points, dtype=np.float64)
        bound = self.gap - np.abs((p - self.origin) @ self.normal)
        if np.all(bound > self.touch):
            return bound, p.copy(), np.full(len(p), -1)
        return self.surface.query(p)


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
        if not np.allclose(plane.base, spec.base, atol=1e-9):  # contacts in one frame, the arm
            raise ConfigError(f"{plane.name} is of a robot with another base pose than "
                              f"this one's (base_tangent {tuple(spec.base_tangent)}); make the "
                              f"planes from this spec (posecom.wrapping.wrapping_planes(spec))")
        self.spec, self.plane = spec, plane
        self.r, self.tol = spec.radius, spec.contact_tolerance
        self.clear, self.touch = self.r - self.tol, self.r + self.tol
        self.surface = PlaneGap.around(surface, plane, self.touch)
        #: No taxel on this plane can touch the mesh (:class:`PlaneGap`): a sweep needs no query.
        self.untouchable = isinstance(self.surface, PlaneGap)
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
