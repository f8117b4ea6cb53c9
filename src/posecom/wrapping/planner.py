"""Touch-based wrap planner (paper section 3.1): enclosing and advancing steps on one plane.

The planner sees the object only through the tactile skin: the distance of each taxel's
backbone point to the surface, which a real arm feels as touch, no touch or blocked. It never
admits a configuration that penetrates the object (a backbone point closer than
radius - tolerance) or dips below the table.

The wrap grows section by section from the base (a progressive wrap). Sections before the
*front* hold the wrap made so far; the front and the sections after it form the free arc, one
constant-curvature arc from the front's start.

- Enclosing step: the free arc curves toward the wrap side until it touches. The curvature is
  swept in samples no farther apart than 1.5 (radius - tolerance) of taxel travel, so no wall
  can slip between two samples (crossing one takes 2 (radius - tolerance)); only taxels whose
  Lipschitz lower bound on distance comes near the surface are queried; the first sample that
  touches or penetrates is bisected until the touch lies within tolerance. When the arc finds
  nothing, or touches with its tip (it could hug farther), it grows.
- Advancing step: a constant-curvature section cannot wrap past its own last contact, so the
  front takes the free arc up to that contact, its end point moves a small distance along n + t
  of the closest contact, the constrained IK solves the section for it, and the next section
  becomes the front, starting tangent to the surface.

The wrap is complete when the in-plane inward contact normals positively span the plane.
"""

import dataclasses
import math
import time

import numpy as np

from ..robot.ik import planar_section_ik
from ..robot.kinematics import arc_displacement
from ..sensing import Contacts, arm_points, contacts_from_taxels, positively_spans
from ..tolerances import TABLE_SLACK
from .planar import planar_backbone, section_starts
from .planes import WrapPlane

#: Taxels whose distance bound is within radius + tolerance + this of the surface are queried.
SENSE_MARGIN = 0.002


@dataclasses.dataclass(frozen=True)
class PlannerSettings:
    """Tuning of the wrap planner.

    Parameters
    ----------
    grow_step : float
        Length added to the free arc when it finds nothing to touch or touches with its tip (m).
    advance_step : float
        Distance the front's end point moves along n + t in the advancing step (m).
    tip_zone : float
        A contact this close to the free arc's tip (arc length, m) counts as a tip contact.
    max_free_turn : float
        Largest turning angle of the free arc (rad); below 2 pi so it never loops on itself.
    max_iterations : int
        Enclosing/advancing iterations before the wrap is given up as ``partial``.
    """

    grow_step: float = 0.01
    advance_step: float = 0.001
    tip_zone: float = 0.01
    max_free_turn: float = 1.8 * math.pi
    max_iterations: int = 120


@dataclasses.dataclass
class WrapResult:
    """What one wrap produced; everything in the world frame, SI units.

    Attributes
    ----------
    plane : WrapPlane
    status : str
        ``complete`` or ``partial``.
    reason : str
        Why the wrap ended.
    initial_config, final_config : ndarray, shape (n, 3)
    trajectory : ndarray, shape (k, n, 3)
        Every configuration the arm passed through, initial first, final last.
    contacts : Contacts
        Contacts of the final configuration.
    arm_points : ndarray, shape (a, 3)
        Backbone samples of the final configuration.
    enclosing_steps, advancing_steps : int
    queries : int
        Taxel distance queries made (collision detection work).
    time_ms : float
        Wall time of planning and collision detection.
    """

    plane: WrapPlane
    status: str
    reason: str
    initial_config: np.ndarray
    final_config: np.ndarray
    trajectory: np.ndarray
    contacts: Contacts
    arm_points: np.ndarray
    enclosing_steps: int
    advancing_steps: int
    queries: int
    time_ms: float

    @property
    def complete(self):
        return self.status == "complete"

    def to_dict(self):
        return {
            "plane": {"index": self.plane.index, "tilt": self.plane.tilt,
                      "normal": self.plane.normal.tolist()},
            "direction": self.plane.direction,
            "status": self.status,
            "reason": self.reason,
            "initial_config": self.initial_config.tolist(),
            "final_config": self.final_config.tolist(),
            "trajectory": self.trajectory.tolist(),
            "contacts": self.contacts.to_list(),
            "arm_points": self.arm_points.tolist(),
            "enclosing_steps": self.enclosing_steps,
            "advancing_steps": self.advancing_steps,
            "queries": self.queries,
            "time_ms": self.time_ms,
        }


@dataclasses.dataclass
class _Pose:
    """A planar configuration with its taxels sensed.

    ``distance`` is exact (and ``closest`` set) for taxels near the surface, a lower bound
    elsewhere (``closest`` NaN); see :meth:`_Wrap.sense`.
    """

    s: np.ndarray
    k: np.ndarray
    sigma: np.ndarray
    uw: np.ndarray
    heading: np.ndarray
    section: np.ndarray
    world: np.ndarray
    distance: np.ndarray
    closest: np.ndarray

    @property
    def bounds(self):
        return np.concatenate([[0.0], np.cumsum(self.s)])


class _Wrap:
    """State of one wrap in progress."""

    def __init__(self, surface, spec, plane: WrapPlane, settings: PlannerSettings):
        self.surface, self.spec, self.plane, self.settings = surface, spec, plane, settings
        self.r, self.tol = spec.radius, spec.contact_tolerance
        # Curving the free arc barely moves the taxels next to its start, so a contact there
        # (where the front was handed over) neither blocks a bend nor counts as new.
        self.base_zone = 2.0 * spec.taxel_spacing
        self.queries = 0
        self.ref_distance, self.ref_point = np.zeros(0), np.zeros((0, 3))
        self.trajectory = []
        self.enclosing = self.advancing = 0
        s, k = plane.initial_planar(spec)
        # A cw wrap keeps its curled first section; the free arc starts after it.
        self.front = 0 if plane.direction == "ccw" else 1
        self.pose = self.sense(s, k)
        self.record()

    # -- sensing -------------------------------------------------------------------------
    def sense(self, s, k):
        """Taxels of configuration (s, k) and their distances to the surface.

        Distance is 1-Lipschitz, so a taxel's last exact distance minus how far it has moved
        since bounds its distance now. Only taxels whose bound comes within
        ``radius + tolerance + SENSE_MARGIN`` of the surface are queried; the others keep the
        bound, which is all that admissibility, touch and the sweep culling need.
        """
        length = float(np.sum(s))
        spacing = self.spec.taxel_spacing
        sigma = np.append(np.arange(0.0, length - 0.25 * spacing, spacing), length)
        uw, heading, section = planar_backbone(s, k, sigma)
        world = self.plane.to_world(uw)
        m = len(world)
        if m > len(self.ref_distance):  # more taxels than ever: extend the reference
            grow = m - len(self.ref_distance)
            self.ref_distance = np.concatenate([self.ref_distance, np.zeros(grow)])
            self.ref_point = np.vstack([self.ref_point, np.zeros((grow, 3))])
        distance = self.ref_distance[:m] - np.linalg.norm(world - self.ref_point[:m], axis=1)
        closest = np.full((m, 3), np.nan)
        need = np.flatnonzero(distance <= self.r + self.tol + SENSE_MARGIN)
        if len(need):
            d, c, _ = self.surface.query(world[need])
            distance[need], closest[need] = d, c
            self.ref_distance[need], self.ref_point[need] = d, world[need]
            self.queries += len(need)
        return _Pose(s.copy(), k.copy(), sigma, uw, heading, section, world, distance, closest)

    def admissible(self, pose):
        return bool(np.min(pose.distance) >= self.r - self.tol
                    and np.min(pose.world[:, 2]) >= -TABLE_SLACK)

    def touching(self, pose):
        return pose.distance <= self.r + self.tol

    def free_contacts(self, pose):
        """Touching taxels of the free arc past its base zone, as a boolean mask."""
        start = pose.bounds[self.front]
        return self.touching(pose) & (pose.section >= self.front) \
            & (pose.sigma > start + self.base_zone)

    def record(self):
        self.trajectory.append(self.plane.to_config(self.pose.s, self.pose.k))

    def accept(self, pose):
        self.pose = pose
        self.record()

    def contacts(self, pose=None):
        pose = self.pose if pose is None else pose
        starts, headings = section_starts(pose.s, pose.k)
        u, w = self.plane.u_axis, self.plane.w_axis
        ends = self.plane.to_world(starts[1:])
        end_tangents = np.cos(headings[1:, None]) * u + np.sin(headings[1:, None]) * w
        tangents = np.cos(pose.heading[:, None]) * u + np.sin(pose.heading[:, None]) * w
        return contacts_from_taxels(pose.world, tangents, pose.section,
                                    np.arange(len(pose.sigma)), pose.distance, pose.closest,
                                    self.spec, self.plane.normal, ends, end_tangents)

    def complete(self):
        normal = self.contacts().normal
        inward = -np.stack([normal @ self.plane.u_axis, normal @ self.plane.w_axis], axis=1)
        norm = np.linalg.norm(inward, axis=1)
        keep = norm > 1e-6
        return positively_spans(inward[keep] / norm[keep, None])

    # -- the free arc ----------------------------------------------------------------------
    def with_free_curvature(self, pose, k):
        kk = pose.k.copy()
        kk[self.front:] = k
        return self.sense(pose.s, kk)

    def free_points(self, pose, ks):
        """World points of every taxel for free-arc curvatures ``ks`` (m,): shape (m, t, 3)."""
        starts, headings = section_starts(pose.s, pose.k)
        f = self.front
        out = np.broadcast_to(pose.uw, (len(ks),) + pose.uw.shape).copy()
        free = pose.section >= f
        a, b = arc_displacement((pose.sigma[free] - pose.bounds[f])[None, :], ks[:, None])
        c, si = math.cos(headings[f]), math.sin(headings[f])
        out[:, free, 0] = starts[f, 0] + c * a - si * b
        out[:, free, 1] = starts[f, 1] + si * a + c * b
        return self.plane.to_world(out)

    def enclose(self):
        """Curve the free arc toward the wrap side until it touches. Returns the outcome."""
        self.enclosing += 1
        sign, f = self.plane.wrap_sign, self.front
        pose = self.pose
        if np.any(self.free_contacts(pose)):
            return "contact"
        free = np.flatnonzero(pose.section >= f)
        ell = pose.sigma[free] - pose.bounds[f]
        length = pose.bounds[-1] - pose.bounds[f]
        limit = min(self.spec.kappa_max, self.settings.max_free_turn / length)
        k0 = pose.k[f]
        total = limit - sign * k0
        if total <= 1e-9:
            return "bound"
        # Changing the arc's curvature by d turns its tangent at x by d x: a taxel at arc
        # length l moves at most d l^2 / 2.
        rate = 0.5 * ell * ell
        travel = 1.5 * (self.r - self.tol)
        count = int(min(max(np.ceil(rate.max() * total / travel), 1), 256))
        dks = total * np.arange(1, count + 1) / count
        world = self.free_points(pose, k0 + sign * dks)[:, free]
        near = pose.distance[free][None, :] - rate[None, :] * dks[:, None] <= self.r + self.tol
        distance = np.full(near.shape, np.inf)
        if np.any(near):
            distance[near] = self.surface.query(world[near])[0]
            self.queries += int(np.count_nonzero(near))
        zone = ell > self.base_zone
        ok = (((distance > self.r + self.tol) | ~zone) & (distance >= self.r - self.tol)
              & (world[..., 2] >= -TABLE_SLACK))
        bad = np.flatnonzero(~np.all(ok, axis=1))
        if len(bad) == 0:
            return "bound"
        i = bad[0]
        lo, hi = (dks[i - 1] if i > 0 else 0.0), dks[i]
        mid = hi
        for _ in range(12):
            candidate = self.with_free_curvature(pose, k0 + sign * mid)
            if not self.admissible(candidate):
                hi = mid
            elif np.any(self.free_contacts(candidate)):
                self.accept(candidate)
                return "contact"
            else:
                lo = mid
            mid = 0.5 * (lo + hi)
        if lo > 0:
            self.accept(self.with_free_curvature(pose, k0 + sign * lo))
        return "blocked"

    def relax(self, pose):
        """Uncurl the free arc (away from the wrap side) until the pose is admissible.

        The arm's compliance: a free arc pushed into the object gives way. Returns the least
        uncurled admissible pose, or None.
        """
        if self.admissible(pose):
            return pose
        sign, k_bad = self.plane.wrap_sign, pose.k[self.front]
        good = None
        for k in (0.0, -0.25, -0.5, -1.0):
            k_try = sign * k * self.spec.kappa_max
            if sign * k_try < sign * k_bad:
                trial = self.with_free_curvature(pose, k_try)
                if self.admissible(trial):
                    good = (k_try, trial)
                    break
        if good is None:
            return None
        k_good, best = good
        for _ in range(8):
            mid = 0.5 * (k_good + k_bad)
            trial = self.with_free_curvature(pose, mid)
            if self.admissible(trial):
                k_good, best = mid, trial
            else:
                k_bad = mid
        return best

    def grow(self):
        """Lengthen the free arc by ``grow_step`` (front first); False if it cannot.

        The longer arc keeps its curvature, uncurled as far as it must to stay admissible.
        """
        s = self.pose.s.copy()
        add = self.settings.grow_step
        for i in range(self.front, self.spec.n_sections):
            inc = min(add, self.spec.s_max - s[i])
            s[i] += inc
            add -= inc
            if add <= 1e-12:
                break
        if add >= self.settings.grow_step - 1e-12:
            return False
        candidate = self.relax(self.sense(s, self.pose.k))
        if candidate is None:
            return False
        self.accept(candidate)
        return True

    def last_contact(self):
        """Arc length from the front's start to the free arc's most distal contact."""
        mask = self.free_contacts(self.pose)
        return float(self.pose.sigma[mask].max() - self.pose.bounds[self.front])

    def free_length(self):
        return float(self.pose.bounds[-1] - self.pose.bounds[self.front])

    # -- advancing step ------------------------------------------------------------------
    def advance(self):
        """The front takes the free arc up to its last contact, steps along n + t, hands over."""
        self.advancing += 1
        f, pose = self.front, self.pose
        s = pose.s.copy()
        s[f] = float(np.clip(self.last_contact() + 0.5 * self.spec.taxel_spacing,
                             self.spec.s_min, self.spec.s_max))
        cut = self.sense(s, pose.k)
        # Paper Fig. 7: the end point moves along n + t of its closest contact; IK solves it.
        starts, headings = section_starts(cut.s, cut.k)
        end = starts[f + 1]
        contacts = self.contacts(cut)
        near = self.plane.to_plane(contacts.point) if len(contacts) else np.zeros((0, 2))
        moved = None
        if len(near):
            i = int(np.argmin(np.linalg.norm(near - end, axis=1)))
            n, t = contacts.normal[i], contacts.tangent[i]
            u, w = self.plane.u_axis, self.plane.w_axis
            direction = np.array([(n + t) @ u, (n + t) @ w])
            target = end + self.settings.advance_step * direction / max(
                np.linalg.norm(direction), 1e-12)
            c, si = math.cos(headings[f]), math.sin(headings[f])
            d = target - starts[f]
            s2, k2 = cut.s.copy(), cut.k.copy()
            s2[f], k2[f], _ = planar_section_ik(c * d[0] + si * d[1], -si * d[0] + c * d[1],
                                                self.spec.s_min, self.spec.s_max,
                                                self.spec.kappa_max)
            moved = self.sense(s2, k2)
        self.front += 1
        for candidate in (moved, cut):
            if candidate is not None:
                candidate = self.relax(candidate)
                if candidate is not None:
                    self.accept(candidate)
                    return True
        self.front -= 1
        return False


def plan_wrap(surface, spec, plane: WrapPlane, settings: PlannerSettings | None = None):
    """Wrap the arm around the object on one plane by touch.

    Parameters
    ----------
    surface : object
        Distance engine with ``query(points (k, 3)) -> (distance, closest, face)``, e.g.
        :class:`posecom.scene.geometry.SurfaceDistance`.
    spec : RobotSpec
    plane : WrapPlane
    settings : PlannerSettings, optional

    Returns
    -------
    WrapResult
    """
    settings = PlannerSettings() if settings is None else settings
    start = time.perf_counter()
    wrap = _Wrap(surface, spec, plane, settings)
    status, reason = "partial", f"no complete wrap within {settings.max_iterations} iterations"
    last = spec.n_sections - 1
    if not wrap.admissible(wrap.pose):
        reason = "the initial configuration already touches or penetrates the object"
    else:
        for _ in range(settings.max_iterations):
            outcome = wrap.enclose()
            if wrap.complete():
                status, reason = "complete", "inward contact normals positively span the plane"
                break
            if outcome == "contact":
                at_tip = wrap.free_length() - wrap.last_contact() < settings.tip_zone
                if at_tip and wrap.grow():
                    continue
                if wrap.front == last:
                    reason = "every section is used and the contacts do not enclose the section"
                    break
                if not wrap.advance():
                    reason = "stalled: the advancing step would penetrate the object"
                    break
            elif not wrap.grow():
                reason = ("the free arc reached its length and curvature bounds without "
                          "touching the object")
                break
    final = wrap.plane.to_config(wrap.pose.s, wrap.pose.k)
    elapsed = (time.perf_counter() - start) * 1e3
    return WrapResult(plane, status, reason, wrap.trajectory[0], final,
                      np.array(wrap.trajectory), wrap.contacts(),
                      arm_points(final, spec, spec.base), wrap.enclosing, wrap.advancing,
                      wrap.queries, elapsed)
