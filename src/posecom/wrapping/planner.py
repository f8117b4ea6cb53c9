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
  can slip between two samples (crossing one takes 2 (radius - tolerance)); the first sample
  that touches or penetrates is bisected until the touch lies within tolerance. When the arc
  finds nothing, or touches with its tip (it could hug farther), it grows.
- Advancing step: a constant-curvature section cannot wrap past its own last contact, so the
  front takes the free arc up to that contact, its end point moves a small distance along n + t
  of the closest contact, the constrained IK solves the section for it, and the next section
  becomes the front, starting tangent to the surface.

The wrap is complete when the in-plane inward contact normals positively span the plane.

Sensing cost: the taxels are queried through :class:`posecom.wrapping.touch.TouchSensor`, only
where a Lipschitz bound cannot decide; sweeps stop at the first sample that decides, and
bisection probes place only the free arc.
"""

import dataclasses
import math
import time

import numpy as np

from ..robot.ik import planar_section_ik
from ..sensing.skin import (
    Contacts,
    arm_points,
    contacts_from_taxels,
    distinct_contacts,
    positively_spans,
    row_norms,
    swept_points,
)
from ..tolerances import TABLE_SLACK
from . import planar
from .planes import WrapPlane
from .result import WrapResult
from .touch import SensedPose, TouchSensor

#: Sweep samples checked together before the culling bounds are refreshed.
SWEEP_CHUNK = 4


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
class _Sweep:
    """References of a sweep's free taxels: latest exact distance (t,) and point (3, t), m.

    ``inside`` (t,) marks the taxels of the zone where a touch blocks; ``seen`` (t,) those
    queried so far.
    """

    distance: np.ndarray
    point: np.ndarray
    inside: np.ndarray
    seen: np.ndarray


class _Wrap(TouchSensor):
    """State of one wrap in progress."""

    def __init__(self, surface, spec, plane: WrapPlane, settings: PlannerSettings):
        super().__init__(surface, spec, plane)
        self.settings = settings
        # Curving the free arc barely moves the taxels next to its start, so a contact there
        # (where the front was handed over) neither blocks a bend nor counts as new.
        self.base_zone = 2.0 * spec.taxel_spacing
        self.trajectory = []
        self.made = []  # contacts of every accepted configuration (Contacts, with step)
        self.enclosing = self.advancing = 0
        self._frame_of, self.normal = None, plane.normal
        s, k = plane.initial_planar(spec)
        # A cw wrap keeps its curled first section; the free arc starts after it.
        self.front = 0 if plane.direction == "ccw" else 1
        self.pose = self.refine(self.sense(s, k), self.touch)
        self.record()

    def start(self):
        """Make the initial pose admissible; False if it cannot be.

        An initial free arc that would run into the object gives way as in :meth:`relax` (a
        ``cw-low`` arc aimed at the object ends grazing it); the wrap then starts there.
        """
        pose = self.relax(self.pose)
        if pose is None:
            return False
        if pose is not self.pose:
            self.trajectory.clear()
            self.accept(pose)
        return True

    def free_contacts(self, pose):
        """Touching taxels of the free arc past its base zone, as a boolean mask."""
        start = pose.bounds[self.front]
        return self.touching(pose) & (pose.sigma > start + self.base_zone)

    def record(self):
        self.trajectory.append(self.plane.to_config(self.pose.s, self.pose.k))

    def accept(self, pose):
        self.pose = self.refine(pose, self.touch)
        self.record()
        made = self.contacts(self.pose)
        if len(made):
            made.step[:] = len(self.trajectory) - 1
            self.made.append(made)

    def contacts(self, pose=None):
        pose = self.pose if pose is None else pose
        touching = np.flatnonzero(self.touching(pose))
        starts, headings = pose.starts
        ends = self.to_world(starts[1:])
        end_tangents = np.cos(headings[1:, None]) * self.u + np.sin(headings[1:, None]) * self.w
        sec = pose.section[touching]
        h = (headings[sec] + pose.k[sec] * (pose.sigma[touching] - pose.bounds[sec]))[:, None]
        return contacts_from_taxels(pose.world[touching], np.cos(h) * self.u + np.sin(h) * self.w,
                                    sec, touching, pose.distance[touching],
                                    pose.closest[touching], self.spec, self.normal, ends,
                                    end_tangents)

    def complete(self):
        """Whether the in-plane inward contact normals of the pose positively span the plane.

        Called every iteration, so it forms the normals n = (taxel - closest) / |.| as
        :func:`contacts_from_taxels` does, without the rest of the contacts.
        """
        touching = self.touching(self.pose)
        offset = self.pose.world[touching] - self.pose.closest[touching]
        normal = offset / row_norms(offset)
        inward = -np.stack([normal @ self.u, normal @ self.w], axis=1)
        norm = row_norms(inward, keepdims=False)
        keep = norm > 1e-6
        return positively_spans(inward[keep] / norm[keep, None])

    # -- the free arc ----------------------------------------------------------------------
    def free_frame(self, pose):
        """Start point and forward and lateral unit axes (3,) of the free arc of ``pose``.

        Kept for the latest pose and front: a sweep and its bisection place one arc many times.
        """
        if self._frame_of != (pose, self.front):
            starts, headings = pose.starts
            c, si = math.cos(headings[self.front]), math.sin(headings[self.front])
            self._frame = (self.to_world(starts[self.front]), c * self.u + si * self.w,
                           c * self.w - si * self.u)
            self._frame_of = (pose, self.front)
        return self._frame

    def free_world(self, pose, ell, k):
        """World points at arc lengths ``ell`` (t,) along the free arc of ``pose`` bent to ``k``.

        ``k`` is a curvature, or a column (m, 1) of them for points of shape (m, t, 3).
        """
        origin, forward, lateral = self.free_frame(pose)
        a, b = planar.arc_displacement(ell, k)
        return origin + a[..., None] * forward + b[..., None] * lateral

    def free_world_by_axis(self, pose, ell, ks):
        """:meth:`free_world` for curvatures ``ks`` (m,), shape (3, m, t): x, y, z apart.

        The same sums term by term, so the same bits, in the layout whose per-axis sums of
        squares (the sweep's travel) are contiguous.
        """
        origin, forward, lateral = self.free_frame(pose)
        a, b = planar.arc_displacement(ell, ks[:, None])
        axis = (slice(None), None, None)
        return origin[axis] + a * forward[axis] + b * lateral[axis]

    def probe(self, pose, first, ell, k, limit):
        """The free taxels (``first``.. of ``pose``, at ``ell``) bent to ``k``, sensed.

        Returns (world, distance, closest), exact within ``limit``, and whether the free arc
        is admissible (none blocked, none below the table). Nothing is queried below the
        table, where the bend is inadmissible whatever the distances.
        """
        world = self.free_world(pose, ell, k)
        free = world, self.bound(first, world), np.full(world.shape, np.nan)
        if not world[:, 2].min() >= -TABLE_SLACK:
            return free, False
        self.query_taxels(first, np.flatnonzero(free[1] <= limit), *free)
        return free, bool(free[1].min() >= self.clear)

    def with_free_arc(self, pose, k, s=None, free=None):
        """``pose`` with free-arc curvature ``k`` (and section lengths ``s``).

        Only the free arc moves (``s`` may differ from ``pose.s`` from the front on), so the
        taxels before it keep their distances; the free ones are placed on one arc from the
        front's start and bounded, or taken sensed from :meth:`probe` (``free``).
        """
        f, first = self.front, pose.first_taxel(self.front)
        kk = pose.k.copy()
        kk[f:] = k
        if s is None:
            s, sigma, section = pose.s, pose.sigma, pose.section
        else:
            s, sigma = s.copy(), planar.taxel_arcs(float(np.sum(s)), self.spec.taxel_spacing)
            section = planar.section_index(planar.section_bounds(s), sigma)
        if free is None:
            world = self.free_world(pose, sigma[first:] - pose.bounds[f], k)
            free = world, self.bound(first, world), np.full(world.shape, np.nan)
        world, distance, closest = free
        return SensedPose(s, kk, sigma, section, np.concatenate([pose.world[:first], world]),
                          np.concatenate([pose.distance[:first], distance]),
                          np.concatenate([pose.closest[:first], closest]))

    def first_blocked(self, pose, first, ell, zone, ks):
        """Index of the first curvature in ``ks`` that touches in ``zone`` or penetrates.

        None if the free arc is clear at every one. Its taxels (``first``.. of ``pose``, at
        arc lengths ``ell``) are checked for :data:`SWEEP_CHUNK` curvatures at a time and
        queried only where their bound (the latest exact distance minus the exact travel
        since) is within radius + tolerance. A culled taxel neither touches nor penetrates,
        so culling does not change the answer; nothing past the answer is sensed.
        """
        sweep = _Sweep(pose.distance[first:].copy(), pose.world[first:].T.copy(), zone,
                       np.zeros(len(ell), bool))
        found, j, size = None, 0, SWEEP_CHUNK
        while found is None and j < len(ks):
            # Placing 64 curvatures costs little more than placing 4 (numpy's cost is per
            # call): blocks double up to 64 and are checked chunk by chunk, and an early
            # answer wastes little.
            block = self.free_world_by_axis(pose, ell, ks[j:j + size])
            low = np.flatnonzero(~np.all(block[2] >= -TABLE_SLACK, axis=1))
            low = int(low[0]) if len(low) else block.shape[1]
            for c in range(0, block.shape[1], SWEEP_CHUNK):
                bad = self.check_chunk(block[:, c:c + SWEEP_CHUNK], sweep, low - c)
                if bad is not None:
                    found = j + c + bad
                    break
            j, size = j + size, min(2 * size, 16 * SWEEP_CHUNK)
        # The bisection that follows starts from the sweep's references, not the pose's.
        seen = np.flatnonzero(sweep.seen)
        self.ref_distance[first + seen] = sweep.distance[seen]
        self.ref_point[first + seen] = sweep.point[:, seen].T
        return found

    def check_chunk(self, chunk, sweep, low):
        """First row of ``chunk`` (3, m, t) that touches in the zone or penetrates, or None.

        Queries the taxels whose bound is within radius + tolerance and moves their
        references (``sweep``) to their latest queried row. ``low`` is the first row below
        the table (m or more if none).
        """
        travel = chunk - sweep.point[:, None, :]
        travel *= travel
        # (x^2 + y^2) + z^2 in that order: the bits of np.linalg.norm(axis=-1).
        near = sweep.distance - np.sqrt((travel[0] + travel[1]) + travel[2]) <= self.touch
        if self.untouchable or not near.any():  # a plane clear of the mesh: nothing to query
            return low if low < chunk.shape[1] else None
        # Column by column (rows ascending), so each column's last entry is its latest row.
        cols, rows = np.nonzero(near.T)
        at = chunk[:, rows, cols]
        d = self.surface.query(at.T)[0]  # (k, 3) column-major, as libigl takes it
        self.queries += len(d)
        latest = np.ones(len(cols), bool)
        np.not_equal(cols[1:], cols[:-1], out=latest[:-1])
        hit = cols[latest]
        sweep.distance[hit] = d[latest]
        sweep.point[:, hit] = at[:, latest]
        sweep.seen[hit] = True
        close = d <= self.touch  # no touch, no penetration (radius - tol < radius + tol)
        if close.any():
            bad = rows[close & ((d < self.clear) | sweep.inside[cols])]
            if len(bad):
                low = min(low, int(bad.min()))
        return low if low < len(near) else None

    def enclose(self):
        """Curve the free arc toward the wrap side until it touches. Returns the outcome."""
        self.enclosing += 1
        sign, f, pose = self.plane.wrap_sign, self.front, self.pose
        if self.free_contacts(pose).any():
            return "contact"
        first = pose.first_taxel(f)
        ell = pose.sigma[first:] - pose.bounds[f]
        zone = pose.sigma[first:] > pose.bounds[f] + self.base_zone
        length = pose.bounds[-1] - pose.bounds[f]
        k0 = pose.k[f]
        total = min(self.spec.kappa_max, self.settings.max_free_turn / length) - sign * k0
        if total <= 1e-9:
            return "bound"
        # Changing the arc's curvature by d turns its tangent at x by d x: a taxel at arc
        # length l moves at most d l^2 / 2, so samples move none more than 1.5 (r - tol).
        count = int(min(max(np.ceil(0.5 * ell[-1] ** 2 * total / (1.5 * self.clear)), 1), 256))
        dks = total * np.arange(1, count + 1) / count
        i = self.first_blocked(pose, first, ell, zone, k0 + sign * dks)
        if i is None:
            return "bound"
        # Bisect for a bend that touches within tolerance, probing only the free arc.
        lo, hi = (dks[i - 1] if i > 0 else 0.0), dks[i]
        mid = hi
        for _ in range(12):
            free, admissible = self.probe(pose, first, ell, k0 + sign * mid, self.touch)
            if not admissible:
                hi = mid
            elif ((free[1] <= self.touch) & zone).any():
                self.accept(self.with_free_arc(pose, k0 + sign * mid, free=free))
                return "contact"
            else:
                lo = mid
            mid = 0.5 * (lo + hi)
        if lo > 0:
            self.accept(self.with_free_arc(pose, k0 + sign * lo))
        return "blocked"

    def relax(self, pose):
        """Uncurl the free arc (away from the wrap side) until the pose is admissible.

        The arm's compliance: a free arc pushed into the object gives way. Returns the least
        uncurled admissible pose, or None.
        """
        if self.admissible(pose):
            return pose
        f = self.front
        first = pose.first_taxel(f)
        # The arm before the free arc does not move: if it penetrates, no uncurling helps.
        if first and (np.min(pose.distance[:first]) < self.clear
                      or np.min(pose.world[:first, 2]) < -TABLE_SLACK):
            return None
        ell = pose.sigma[first:] - pose.bounds[f]
        sign, k_bad = self.plane.wrap_sign, pose.k[f]
        good = None
        for k in (0.0, -0.25, -0.5, -1.0):
            k_try = sign * k * self.spec.kappa_max
            if sign * k_try < sign * k_bad:
                free, admissible = self.probe(pose, first, ell, k_try, self.clear)
                if admissible:
                    good = (k_try, free)
                    break
        if good is None:
            return None
        k_good, best = good
        for _ in range(8):
            mid = 0.5 * (k_good + k_bad)
            free, admissible = self.probe(pose, first, ell, mid, self.clear)
            if admissible:
                k_good, best = mid, free
            else:
                k_bad = mid
        return self.with_free_arc(pose, k_good, free=best)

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
        candidate = self.relax(self.with_free_arc(self.pose, self.pose.k[self.front], s))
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
        cut = self.with_free_arc(pose, pose.k[f], s)
        # Paper Fig. 7: the end point moves along n + t of its closest contact; IK solves it.
        starts, headings = cut.starts
        end = starts[f + 1]
        contacts = self.contacts(cut)
        near = self.plane.to_plane(contacts.point) if len(contacts) else np.zeros((0, 2))
        moved = None
        if len(near):
            i = int(np.argmin(np.linalg.norm(near - end, axis=1)))
            n, t = contacts.normal[i], contacts.tangent[i]
            direction = np.array([(n + t) @ self.u, (n + t) @ self.w])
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
    started = wrap.start()
    if not started:
        reason = "the initial configuration penetrates the object or the table"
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
    # Contacts: the final configuration's, and earlier ones a taxel spacing from those kept
    # (closer, they touch the same spot again); a start that penetrates has none, nor swept space.
    final_contacts = wrap.contacts() if started else Contacts.empty()
    final_contacts.step[:] = len(wrap.trajectory) - 1
    contacts = distinct_contacts(final_contacts, Contacts.concatenate(
        [c for c in wrap.made if c.step[0] < len(wrap.trajectory) - 1]), spec.taxel_spacing)
    return WrapResult(plane, status, reason, wrap.trajectory[0], final, np.array(wrap.trajectory),
                      contacts, arm_points(final, spec, spec.base), wrap.enclosing, wrap.advancing,
                      wrap.queries, elapsed,
                      swept_points(wrap.trajectory if started else [], spec, spec.base))
