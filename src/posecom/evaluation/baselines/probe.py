"""Point-probe baseline: a conventional end-effector touching one point per motion.

The methods the paper compares with in words (introduction, refs [5, 14, 17]): GP/GPIS-guided
touch, each guarded move of a fingertip giving one contact, the next touch going to the most
uncertain point of the estimate. It knows nothing of the continuum arm or the wrap planner and
shares the session's estimator. Choices (metres, world frame, table z = 0):

- **Point fingertip.** A move stops at the first hit of its ray on the true mesh
  (:meth:`SurfaceDistance.ray_first_hit`): the contact is exact. A real probe's rounded tip
  (a few mm) is compensated by its controller; a point tip is that probe with perfect
  compensation, optimistic only in concavities narrower than the tip. The measured normal is the
  face normal of the triangle hit, oriented against the ray.
- **Active approach**: from ``standoff`` outside the target along the estimate's outward vertex
  normal, inward for at most ``standoff + overtravel``.
- **Outcomes**, one motion each: ``hit``; ``miss`` (no surface within the stroke: the estimate
  is wrong there); ``table`` (the tip reaches the table first); ``blocked`` (the start is inside
  the object or below the table: nothing measured).
- **Training set**: the session's rule per contact (:func:`posecom.gpis.data.training_set`:
  y = 0, and +-1 at +-d n), no path points of a hit, as in refs [5, 14, 17]. The stroke of a
  ``miss`` or ``table`` motion swept free space: points along it (at most ``free_spacing``
  apart, from one spacing past the start to the stop) enter T with y = +1, kind ``free`` (the
  role arm points play for a wrap); a table stroke's last d is left out, as the table point is
  often at the object's foot, where +1 would contradict the contacts.
- **Initial probes**: seeded moves from random points of the upper half of the sphere around
  the region, aimed at its centre. When no vertex is usable (no contact yet, or an estimate with
  no surface, as a few contacts on a thin object give) probes are random too: from the same
  sphere, aimed at a random earlier contact (the object is there), or at a uniform random point
  of the region before the first contact.
- **Next target**: GPIS with :data:`posecom.session.explore.SESSION_BOUNDS`, supported
  isosurface; its vertex of largest posterior std whose start is above the table and farther
  than ``exclusion_radius`` from targets tried since the last extraction and from blocked
  targets.
- **Refit cadence**: hyperparameters re-optimised (warm start) and isosurface re-extracted after
  the initial probes, every ``refit_every`` probes and after the last; in between, the GP is
  conditioned on the new data with fixed hyperparameters and the std at the last isosurface's
  vertices recomputed, so every choice sees all the data.
"""

import dataclasses
import time
from typing import NamedTuple

import numpy as np

from ...errors import ConfigError
from ...gpis.data import DEFAULT_OFFSET, TrainingSet, WrapObservation, region_points, training_set
from ...gpis.model import GPIS
from ...gpis.surface import DEFAULT_GRID_STEP, extract_isosurface
from ...region import DEFAULT_REGION, check_region
from ...session.explore import SESSION_BOUNDS, hyperparameters

OUTCOMES = ("hit", "miss", "table", "blocked")
_NAN3 = np.full(3, np.nan)


@dataclasses.dataclass(frozen=True)
class ProbeSettings:
    """Settings of a point-probe session (SI units; see the module notes).

    Parameters
    ----------
    n_initial, max_probes : int
        Random initial probes; motions in all (every outcome counts).
    standoff, overtravel : float
        Start of an active probe outside its target, stroke beyond it (m).
    refit_every : int
        Probes between hyperparameter refits and isosurface extractions.
    grid_step, offset : float
        Isosurface grid step and generated-point offset d (m), as in the session.
    free_spacing : float or None
        Largest spacing of free points along a missing stroke (m); None adds none.
    exclusion_radius : float
        Vertices this close to a recently tried or a blocked target are skipped (m).
    table_z : float or None
        Height of the table plane; None for no table.
    bounds : tuple, optional
        GPIS hyperparameter bounds; :data:`posecom.session.explore.SESSION_BOUNDS` if omitted.
    region_points : bool
        Region points in T, as in the session (:func:`posecom.gpis.data.region_points`).
    """

    n_initial: int = 4
    max_probes: int = 120
    standoff: float = 0.05
    overtravel: float = 0.05
    refit_every: int = 4
    grid_step: float = DEFAULT_GRID_STEP
    offset: float = DEFAULT_OFFSET
    free_spacing: float | None = 0.02
    exclusion_radius: float = 0.01
    table_z: float | None = 0.0
    bounds: tuple = None
    region_points: bool = True

    def __post_init__(self):
        if self.bounds is None:
            object.__setattr__(self, "bounds", SESSION_BOUNDS)
        for name in ("n_initial", "max_probes", "refit_every"):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and v >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
        spacing = 1.0 if self.free_spacing is None else self.free_spacing
        for name, v in (("standoff", self.standoff), ("grid_step", self.grid_step),
                        ("offset", self.offset), ("free_spacing", spacing)):
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive length (m), got {v}")
        for name, v in (("overtravel", self.overtravel), ("exclusion_radius",
                                                          self.exclusion_radius)):
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a length >= 0 (m), got {v}")


class Touch(NamedTuple):
    """A guarded move's outcome, contact and normal (NaN unless a hit), travel (m)."""

    outcome: str
    contact: np.ndarray
    normal: np.ndarray
    travel: float


@dataclasses.dataclass
class ProbeRecord:
    """One motion of the probe.

    ``why`` is ``initial``, ``random`` or ``active``; ``target_std`` the estimate's std at an
    active target (NaN otherwise); ``free_points`` the y = +1 points the motion added;
    ``n_points`` and ``n_contacts`` the size of T and the contacts so far; ``surface`` the index
    in :attr:`ProbeResult.surfaces` of the extraction made after this motion, or None.
    """

    index: int
    why: str
    target: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    outcome: str
    contact: np.ndarray
    normal: np.ndarray
    travel: float
    free_points: np.ndarray
    target_std: float
    n_points: int
    n_contacts: int
    surface: int | None
    time_s: float


class SurfaceSnapshot(NamedTuple):
    """The estimate after ``probes`` motions: isosurface and GPIS hyperparameters (dict)."""

    probes: int
    isosurface: object
    hyperparameters: dict


@dataclasses.dataclass
class ProbeResult:
    """A finished point-probe session: records, final T and GPIS, isosurface snapshots."""

    settings: ProbeSettings
    region: np.ndarray
    records: list
    training_set: TrainingSet | None
    model: GPIS | None
    surfaces: list

    @property
    def isosurface(self):
        """The last extracted isosurface (None if no contact was ever made)."""
        return self.surfaces[-1].isosurface if self.surfaces else None

    @property
    def contacts(self):
        """(points (k, 3), normals (k, 3)) of all hits, in order."""
        hits = [r for r in self.records if r.outcome == "hit"]
        return tuple(np.array([getattr(r, k) for r in hits]).reshape(-1, 3)
                     for k in ("contact", "normal"))


def guarded_move(surface_distance, origin, direction, max_travel, table_z=0.0):
    """Move a point fingertip from ``origin`` along ``direction`` until it touches.

    Parameters
    ----------
    surface_distance : posecom.scene.geometry.SurfaceDistance
        The true object (hidden from the estimator).
    origin, direction : array-like, shape (3,)
        Start and direction (normalised here).
    max_travel, table_z : float
        Stroke (m); table plane height, or None for no table.

    Returns
    -------
    Touch
    """
    o = np.asarray(origin, float)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    if (table_z is not None and o[2] < table_z) or surface_distance.contains(o[None])[0]:
        return Touch("blocked", _NAN3.copy(), _NAN3.copy(), 0.0)
    hit, t, face = surface_distance.ray_first_hit(o[None], d[None])
    t_obj = float(t[0]) if hit[0] else np.inf
    t_tab = (o[2] - table_z) / -d[2] if table_z is not None and d[2] < 0 else np.inf
    if t_obj <= min(max_travel, t_tab):
        n = np.array(surface_distance.face_normals[face[0]])
        if n @ d > 0:
            n = -n
        if n @ d < 0:  # exact double-precision hit on the triangle's plane
            v0 = surface_distance.vertices[surface_distance.faces[face[0], 0]]
            t_obj = float((v0 - o) @ n / (d @ n))
        else:  # degenerate triangle: no normal, report the approach's reverse
            n = -d
        return Touch("hit", o + t_obj * d, n, t_obj)
    if t_tab <= max_travel:
        return Touch("table", _NAN3.copy(), _NAN3.copy(), float(t_tab))
    return Touch("miss", _NAN3.copy(), _NAN3.copy(), float(max_travel))


def vertex_normals(vertices, faces):
    """Face-area-weighted unit vertex normals (zero for a vertex of no usable face)."""
    v, f = np.asarray(vertices, float), np.asarray(faces, np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2 area x normal
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], cross)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def probe_training_set(points, normals, contact_probe, free, free_probe, offset=DEFAULT_OFFSET,
                       region=None):
    """T of a probe session: the session's contact rule plus free points (y = +1, ``free``).

    ``wrap`` of every row holds the index of the probe (motion) it came from; the region
    points of ``region`` (if given) come last, with -1.
    """
    obs = WrapObservation(-1, "probe", np.zeros(3), np.array([0.0, 0.0, 1.0]),
                          np.asarray(points, float).reshape(-1, 3),
                          np.asarray(normals, float).reshape(-1, 3), np.zeros((0, 3)), False)
    T = training_set([obs], offset, use_arm_points=False)
    free = np.asarray(free, float).reshape(-1, 3)
    walls = np.zeros((0, 3)) if region is None else region_points(region)
    return TrainingSet(np.concatenate([T.X, free, walls]),
                       np.concatenate([T.y, np.ones(len(free) + len(walls))]),
                       np.concatenate([T.kind, np.full(len(free), "free", dtype="<U7"),
                                       np.full(len(walls), "region", dtype="<U7")]),
                       np.concatenate([np.tile(np.asarray(contact_probe, int), 3),
                                       np.asarray(free_probe, int),
                                       np.full(len(walls), -1)]))


def _free_points(origin, direction, travel, spacing):
    if spacing is None or travel <= 0:
        return np.zeros((0, 3))
    n = max(1, int(np.ceil(travel / spacing - 1e-9)))
    return origin + np.outer(travel * np.arange(1, n + 1) / n, direction)


class _Estimate:
    """The GPIS, its last isosurface and the std at that surface's vertices."""

    def __init__(self, settings, region, random_state):
        self.s, self.region, self.random_state = settings, region, random_state
        self.model = self.iso = self.normals = self.std = None

    def refit(self, T):
        """Optimise the hyperparameters (warm start), extract the isosurface."""
        self.model = GPIS(bounds=self.s.bounds, random_state=self.random_state).fit(
            T.X, T.y, warm_start=self.model)
        self.iso = extract_isosurface(self.model, self.region, self.s.grid_step,
                                      support=T.X[T.kind == "contact"])
        self.normals = vertex_normals(self.iso.vertices, self.iso.faces)
        self.std = self.iso.std.copy()

    def condition(self, T):
        """All data, the last hyperparameters kept: update the std at the vertices."""
        self.model = GPIS(optimize=False).fit(T.X, T.y, warm_start=self.model)
        if len(self.iso.vertices):
            self.std = self.model.predict(self.iso.vertices, return_std=True)[1]

    def hyperparameters(self):
        return hyperparameters(self.model)


def _choose(est, s, avoid):
    """Index of the most uncertain usable vertex, or None."""
    if est.iso is None or est.iso.empty:
        return None
    v, n = est.iso.vertices, est.normals
    ok = np.linalg.norm(n, axis=1) > 0
    if s.table_z is not None:
        ok &= v[:, 2] + s.standoff * n[:, 2] >= s.table_z
    for a in avoid:
        ok &= np.linalg.norm(v - a, axis=1) > s.exclusion_radius
    if not ok.any():
        return None
    return int(np.argmax(np.where(ok, est.std, -np.inf)))


def _random_motion(rng, region, initial, contacts=()):
    """A random probe from the upper half of the region's circumscribed sphere.

    Aimed at the region's centre (``initial``), else at a random one of ``contacts``, else at a
    uniform random point of the region.
    """
    centre = region.mean(axis=1)
    radius = 0.5 * float(np.linalg.norm(region[:, 1] - region[:, 0]))
    u = rng.standard_normal(3)
    u /= np.linalg.norm(u)
    u[2] = abs(u[2])
    origin = centre + radius * u
    if initial:
        target = centre
    elif len(contacts):
        target = np.asarray(contacts[int(rng.integers(len(contacts)))], float)
    else:
        target = rng.uniform(region[:, 0], region[:, 1])
    length = float(np.linalg.norm(target - origin))
    return target, origin, (target - origin) / length, length + radius


def _next_motion(i, s, est, rng, region, avoid, contacts):
    """(why, target, origin, direction, stroke, target std) of motion ``i``.

    Toward the most uncertain usable vertex (:func:`_choose`) once the initial probes are
    made, else a random motion (:func:`_random_motion`); points (3,) in m, stroke in m.
    """
    j = None if i < s.n_initial else _choose(est, s, avoid)
    if j is None:
        why = "initial" if i < s.n_initial else "random"
        target, origin, direction, stroke = _random_motion(rng, region, why == "initial",
                                                           contacts)
        return why, target, origin, direction, stroke, np.nan
    target, normal = est.iso.vertices[j].copy(), est.normals[j]
    return ("active", target, target + s.standoff * normal, -normal, s.standoff + s.overtravel,
            float(est.std[j]))


def run_probe_session(surface_distance, settings=None, region=None, seed=0, on_probe=None):
    """Explore an object with a point probe guided by the GPIS posterior std.

    Parameters
    ----------
    surface_distance : posecom.scene.geometry.SurfaceDistance
        The true object, used only to simulate the touches.
    settings : ProbeSettings, optional
    region : array-like, shape (3, 2), optional
        Query region; the paper's box if omitted.
    seed : int or numpy.random.Generator
        Seeds the random probes and the GPIS restarts: the same seed gives the same session.
    on_probe : callable, optional
        Called with every :class:`ProbeRecord` as soon as it is recorded.

    Returns
    -------
    ProbeResult
        If no probe touched the object, ``model`` is None and ``surfaces`` empty (the records
        say why: miss, table or blocked; ``training_set`` holds the free points, if any).
    """
    s = ProbeSettings() if settings is None else settings
    region = check_region(DEFAULT_REGION if region is None else region)
    rng = np.random.default_rng(seed)
    est = _Estimate(s, region, int(rng.integers(2 ** 31 - 1)))
    P, N, P_id, F, F_id, records, surfaces = [], [], [], [], [], [], []
    tried, blocked, since_fit, T = [], [], 0, None
    for i in range(s.max_probes):
        start = time.perf_counter()
        why, target, origin, direction, stroke, target_std = _next_motion(
            i, s, est, rng, region, tried + blocked, P)
        touch = guarded_move(surface_distance, origin, direction, stroke, s.table_z)
        free = np.zeros((0, 3))
        if touch.outcome == "hit":
            P.append(touch.contact)
            N.append(touch.normal)
            P_id.append(i)
        elif touch.outcome != "blocked":
            free_length = touch.travel - (s.offset if touch.outcome == "table" else 0.0)
            free = _free_points(origin, direction, free_length, s.free_spacing)
            F.extend(free)
            F_id.extend([i] * len(free))
        elif why == "active":
            blocked.append(target)
        tried.append(target)
        since_fit += 1
        changed = touch.outcome == "hit" or len(free) > 0
        if changed:
            T = probe_training_set(P, N, P_id, F, F_id, s.offset,
                                   region if s.region_points else None)
        surface = None
        due = (since_fit >= s.refit_every or est.model is None or est.iso.empty
               or i == s.max_probes - 1)
        if P and i + 1 >= s.n_initial and due:
            est.refit(T)
            surfaces.append(SurfaceSnapshot(i + 1, est.iso, est.hyperparameters()))
            surface, since_fit, tried = len(surfaces) - 1, 0, []
        elif changed and est.model is not None:
            est.condition(T)
        records.append(ProbeRecord(i, why, np.array(target), origin, direction, touch.outcome,
                                   touch.contact, touch.normal, touch.travel, free, target_std,
                                   0 if T is None else len(T), len(P), surface,
                                   time.perf_counter() - start))
        if on_probe is not None:
            on_probe(records[-1])
    return ProbeResult(s, region, records, T, est.model, surfaces)
