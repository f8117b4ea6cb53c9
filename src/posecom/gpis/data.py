"""Observations of wraps and the training set T (paper section 3.2).

The estimator side knows nothing of the simulator: a wrap reaches it as a
:class:`WrapObservation` (its plane, contact points with outward normals, arm points), whether
from the simulated robot or a real one (``wraps.json``, see docs/wraps-json.md).

T holds, as in the paper: contact points with y = 0; arm points (backbone samples of a complete
wrap's final configuration) with y = +1; and for each contact one generated point at +d n
(y = +1) and one at -d n (y = -1). Every point keeps its kind and the wrap it came from.

Beyond the paper's T, and on by default in a session: region points, y = +1 on the faces of the
query region but its floor (the table), every 2 cm. The paper's region is "known to contain the
object", so its walls are outside. Without them the zero-mean GPIS fitted to a 1 cm step
(-1, 0, +1 across the surface) goes wrong away from the data on dense wraps: it falls back to 0
between the wrap lines (sheets) or, with a long length scale, rings negative beyond the object (a
false shell); docs/estimation.md, "Region points".
"""

import dataclasses

import numpy as np

from ..errors import DataError
from ..region import check_region
from .checks import check_fields
from .empty import contradicted, empty_sweeps

KINDS = ("contact", "arm", "above", "below", "region", "free")
KIND_VALUE = {"contact": 0.0, "arm": 1.0, "above": 1.0, "below": -1.0, "region": 1.0,
              "free": 1.0}


#: Free-space points (kind ``free``, y = +1) on the plane of a sweeping wrap that touched
#: nothing: a lattice of this spacing (m), the length-scale floor of a session, so the GP sees
#: them as a surface of +1 rather than as single points...
FREE_POINT_SPACING = 0.01
#: ...kept where they lie within this distance (m) of a contact of some wrap (farther away
#: they cost rows and say nothing the prior does not) and at least d from every contact.
FREE_POINT_REACH = 0.02

#: Spacing (m) of the region points: about the length scale the sessions fit (0.9-2.6 cm), so
#: the walls are covered without adding much to m (116 points on the paper's region).
REGION_POINT_SPACING = 0.02

#: Offset d (m) of the generated points along the contact normal: two arm radii, so the point
#: above lies beyond the backbone that touched there. The choice matters (docs/estimation.md,
#: ``benchmarks/bench_session.py --offset``): with d = 2.5 mm the likelihood picks l = 5-7 mm,
#: the estimate breaks into sheets (median error 8-12 mm on four objects) and no session stops
#: on the paper's 0.15 threshold; with 5 mm the sphere stops after 5-6 wraps (seeds 0-3). The
#: cost: through walls thinner than d (the vase's is 3 mm) the point below lands beyond the wall.
DEFAULT_OFFSET = 0.005


@dataclasses.dataclass
class WrapObservation:
    """What one wrap told the estimator.

    Attributes
    ----------
    plane_index : int
    direction : str
        ``ccw`` or ``cw``.
    plane_point, plane_normal : ndarray, shape (3,)
        A point of the wrapping plane and its unit normal (world frame).
    contact_points, contact_normals : ndarray, shape (k, 3)
        Contacts and their outward unit normals.
    arm_points : ndarray, shape (a, 3)
        Backbone samples of the final configuration.
    complete : bool
        Whether the wrap closed (arm points enter T only from complete wraps, paper 3.2).
    tilt : float
        Tilt of the plane from the table (rad), for reports.
    swept_points : ndarray, shape (p, 3)
        Free space (m) the arm passed through during the wrap (backbone points of its
        configurations; none if not recorded): candidates of the free-space points
        (:func:`free_points`).
    """

    plane_index: int
    direction: str
    plane_point: np.ndarray
    plane_normal: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    arm_points: np.ndarray
    complete: bool
    tilt: float = float("nan")
    swept_points: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def key(self):
        return f"{self.plane_index}{self.direction}"


@dataclasses.dataclass
class TrainingSet:
    """The training set T.

    Attributes
    ----------
    X : ndarray, shape (m, 3)
    y : ndarray, shape (m,)
    kind : ndarray of str, shape (m,)
        One of :data:`KINDS` per point.
    wrap : ndarray of int, shape (m,)
        Index (order of conduct, from 0) of the wrap each point came from; -1 for region
        points.
    """

    X: np.ndarray
    y: np.ndarray
    kind: np.ndarray
    wrap: np.ndarray

    def __len__(self):
        return len(self.y)

    def counts(self):
        """Points per kind, as a dict in :data:`KINDS` order."""
        return {k: int(np.count_nonzero(self.kind == k)) for k in KINDS}


def region_points(region, spacing=REGION_POINT_SPACING):
    """Points on the faces of a query region except its floor, about ``spacing`` apart.

    Parameters
    ----------
    region : array-like, shape (3, 2)
        Rows (min, max) per axis; the floor z = min is the table the object stands on, so it
        gets no points.
    spacing : float
        Largest distance (m) between neighbouring points along an edge of the region.

    Returns
    -------
    ndarray, shape (k, 3)
        Grid points on the four walls and the ceiling, each once, in a fixed order.
    """
    region = check_region(region)
    if not (np.isfinite(spacing) and spacing > 0):
        raise DataError(f"the region-point spacing must be a positive length (m), got {spacing}")
    axes = [np.linspace(lo, hi, int(np.ceil((hi - lo) / spacing - 1e-9)) + 1)
            for lo, hi in region]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    low, high = region[:, 0] == P, region[:, 1] == P
    on_wall = np.any(low[:, :2], axis=1) | np.any(high, axis=1)  # not the floor, low[:, 2]
    return P[on_wall]


#: A generated point is kept only where its own contact is, within this factor, its nearest
#: contact: where another contact is closer than 0.9 d, the offset crossed to the other side of
#: a part thinner than 2 d or a tip sharper than d, and its label +-1 contradicts that
#: contact's surface (the cone's apex: F5 0.94 -> 0.97 on the same wraps; docs/estimation.md,
#: "Generated points").
OFFSET_CONSISTENCY = 0.9


def consistent_offsets(X, kind, offset, table=None):
    """Mask of the rows of T to keep: every row but the generated points that contradict it.

    A generated point (``above``, ``below``) is dropped where another contact is closer to it
    than :data:`OFFSET_CONSISTENCY` d, and, with ``table`` (m), where it lies below the table
    the object rests on (the point below a contact at the object's foot is in the table, not
    in the object). The rule depends on the set of contacts, not on their order.
    """
    from scipy.spatial import cKDTree

    generated = np.isin(kind, ("above", "below"))
    keep = np.ones(len(X), dtype=bool)
    contacts = X[kind == "contact"]
    if len(contacts) and np.any(generated):
        nearest, _ = cKDTree(contacts).query(X[generated])
        keep[generated] = nearest >= OFFSET_CONSISTENCY * offset * (1.0 - 1e-9)
    if table is not None:
        keep &= ~(generated & (X[:, 2] < table))
    return keep


#: Spacing (m) at which a session thins T (``SessionSettings.thin``): rows of one kind within
#: one voxel of this side become one row at their centroid. High-rate or dense skins (0.2 mm
#: taxels) otherwise count tens of neighbouring taxels as independent observations, whose
#: errors are not independent (the GP's misfit of the -1/0/+1 step is smooth along a wrap): the
#: likelihood then picks sigma_n 5x smaller and sigma_f at its cap, and the estimate bulges
#: between the wraps (the bottle with 0.2 mm taxels: F-score@5 mm 0.33; thinned, 1.00; see
#: docs/scale.md). 1 mm is half the default skin's taxel spacing, which it leaves almost whole.
THIN_SPACING = 0.001


def voxel_groups(X, labels, voxel):
    """Rows of equal label in one voxel of side ``voxel`` (m): their centroids.

    Parameters
    ----------
    X : ndarray (m, 3)
    labels : ndarray of int (m,)
        Rows of different labels are never grouped.
    voxel : float
        Voxel side (m) on a lattice anchored at the origin; <= 0 leaves every row alone.

    Returns
    -------
    centroids : ndarray (k, 3)
    first : ndarray of int (k,)
        The first row of each group; the groups are in the order of their first rows, so rows
        appended to ``X`` leave the earlier groups' order unchanged.
    count : ndarray of int (k,)
        Rows in each group.
    """
    if voxel <= 0 or len(X) == 0:
        return X, np.arange(len(X)), np.ones(len(X), dtype=np.int64)
    keys = np.column_stack([np.floor(X / voxel).astype(np.int64), labels.astype(np.int64)])
    _, first, inverse, count = np.unique(keys, axis=0, return_index=True, return_inverse=True,
                                         return_counts=True)
    order = np.argsort(first, kind="stable")  # groups in order of their first row
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    group = rank[inverse.reshape(-1)]
    sums = np.zeros((len(order), 3))
    np.add.at(sums, group, X)
    count = count[order]
    return sums / count[:, None], first[order], count


def thin(T, voxel):
    """T with the rows of one kind in one voxel of side ``voxel`` (m) merged at their centroid
    (:data:`THIN_SPACING`); each merged row keeps the wrap of its first row."""
    codes = np.searchsorted(np.array(sorted(KINDS)), T.kind)
    X, first, _ = voxel_groups(T.X, codes, voxel)
    return TrainingSet(X, T.y[first], T.kind[first], T.wrap[first])


def _off_surface(points, normals, offset):
    """The generated points of contacts (paper section 3.2): (p + d n, p - d n), shapes (k, 3)
    each, outside (y = +1) and inside (y = -1) the object; ``offset`` d in m."""
    p = np.asarray(points, float).reshape(-1, 3)
    n = np.asarray(normals, float).reshape(-1, 3)
    return p + offset * n, p - offset * n


def free_points(observations, contacts, offset, region=None, spacing=FREE_POINT_SPACING,
                reach=FREE_POINT_REACH):
    """Free space near the object: the planes of the wraps that touched nothing, and the space
    every wrap's arm swept.

    A wrap of a :data:`SWEEPING_DIRECTIONS` direction that touched nothing swept its plane to
    the arm's bounds, so the object does not cut that plane near the contacts of the other
    wraps: its points are the nodes of a lattice of ``spacing`` (m) anchored at the origin that
    lie within ``spacing / 2`` of the plane, projected on it. Every wrap's arm passed through
    its ``swept_points`` (outside the object): they are merged one per voxel of ``spacing``
    on the same lattice, and dropped within d of a point above a contact (which says the same
    there). Both are kept within ``reach`` (m) of some contact, at least ``offset`` d from
    every contact and inside ``region`` if given.

    Parameters
    ----------
    observations : sequence of WrapObservation
    contacts : ndarray (k, 3)
        The contact points of all wraps (m).
    offset : float
        d (m): no free point closer to a contact.
    region : array-like (3, 2), optional

    Returns
    -------
    ndarray (f, 3)
        The empty planes' points first (wrap by wrap), then the swept ones.
    """
    from scipy.spatial import cKDTree

    contacts = np.asarray(contacts, float).reshape(-1, 3)
    if not len(contacts):
        return np.zeros((0, 3))
    tree, region = cKDTree(contacts), None if region is None else np.asarray(region, float)

    def kept(P):
        dist, _ = tree.query(P)
        keep = (dist <= reach) & (dist >= offset)
        if region is not None:
            keep &= np.all((region[:, 0] <= P) & (region[:, 1] >= P), axis=1)
        return P[keep]

    out = [kept(P) for P in _empty_plane_points(observations, contacts, region, spacing,
                                                reach)]
    swept = np.concatenate([np.asarray(o.swept_points, float).reshape(-1, 3)
                            for o in observations] + [np.zeros((0, 3))])
    if len(swept):
        P = kept(voxel_groups(swept, np.zeros(len(swept), np.int64), spacing)[0])
        above = np.concatenate([_off_surface(o.contact_points, o.contact_normals, offset)[0]
                                for o in observations])
        dist, _ = cKDTree(above).query(P)
        out.append(P[dist >= offset])
    return np.concatenate(out + [np.zeros((0, 3))])


def _empty_plane_points(observations, contacts, region, spacing, reach):
    """Per sweeping wrap that touched nothing, the lattice nodes near its plane projected on
    it, in the box of the contacts grown by ``reach`` (and cut to ``region``)."""
    skipped = set(contradicted(observations))  # an empty plane between touched ones: a dropout
    empty = [observations[i] for i in empty_sweeps(observations) if i not in skipped]
    if not empty:
        return []
    lo, hi = contacts.min(axis=0) - reach, contacts.max(axis=0) + reach
    if region is not None:
        lo, hi = np.maximum(lo, region[:, 0]), np.minimum(hi, region[:, 1])
    axes = [spacing * np.arange(np.ceil(a / spacing), np.floor(b / spacing) + 1) for a, b in
            zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    out = []
    for o in empty:
        n = np.asarray(o.plane_normal, float)
        d = (grid - np.asarray(o.plane_point, float)) @ n
        near = np.abs(d) < spacing / 2
        out.append(grid[near] - np.outer(d[near], n))
    return out


def training_set(observations, offset=DEFAULT_OFFSET, use_arm_points=True, region=None,
                 consistent=False, table=None, thin_spacing=None, below=True, free=None):
    """Build T from wraps in the order they were conducted.

    Parameters
    ----------
    observations : sequence of WrapObservation
    offset : float
        d (m) for the generated points.
    use_arm_points : bool
        False gives the contacts-only ablation (paper section 4.2).
    region : array-like, shape (3, 2), optional
        Query region whose walls and ceiling get region points (y = +1, kind ``region``,
        wrap -1) after the wraps' points; none if omitted (the paper's T).
    consistent : bool
        Drop the generated points that contradict a contact (:func:`consistent_offsets`);
        False keeps them all (the paper's T).
    table : float, optional
        Height (m) of the table the object rests on: generated points below it are dropped.
    thin_spacing : float, optional
        Merge the rows of one kind within one voxel of this side (m) (:func:`thin`); None
        keeps every row (the paper's T).
    below : bool
        Generate the point at -d n (y = -1) of each contact (the paper's T); False leaves
        it out (an alternative measured in docs/estimation.md, "Normals and the points
        below").
    free : array-like, shape (3, 2), optional
        Add free-space points (y = +1, kind ``free``, wrap -1) on the planes of the wraps that
        touched nothing and where the wraps' arms swept, inside this region
        (:func:`free_points`); None adds none (the paper's T).

    Returns
    -------
    TrainingSet
    """
    if not offset > 0:
        raise DataError(f"the generated-point offset must be positive (m), got {offset}")
    X, kind, wrap = [], [], []
    for i, obs in enumerate(observations):
        check_fields(obs, f"wrap {i} (plane {obs.key})")  # a (3, k) array is no (k, 3) one
        p = np.asarray(obs.contact_points, float).reshape(-1, 3)
        n = np.asarray(obs.contact_normals, float).reshape(-1, 3)
        n = n / np.linalg.norm(n, axis=1)[:, None]  # unit within 1e-3 (check_fields): exactly
        up, down = _off_surface(p, n, offset)
        parts = [("contact", p), ("above", up)]
        if below:
            parts.append(("below", down))
        if use_arm_points and obs.complete:
            parts.insert(1, ("arm", np.asarray(obs.arm_points, float).reshape(-1, 3)))
        for name, pts in parts:
            X.append(pts)
            kind.extend([name] * len(pts))
            wrap.extend([i] * len(pts))
    if region is not None and X:
        pts = region_points(region)
        X.append(pts)
        kind.extend(["region"] * len(pts))
        wrap.extend([-1] * len(pts))
    if free is not None and X:
        contacts = [np.asarray(o.contact_points, float).reshape(-1, 3) for o in observations]
        pts = free_points(observations, np.concatenate(contacts), offset, free)
        X.append(pts)
        kind.extend(["free"] * len(pts))
        wrap.extend([-1] * len(pts))
    X = np.concatenate(X) if X else np.zeros((0, 3))
    if not np.all(np.isfinite(X)):
        raise DataError("the wraps hold NaN or infinite coordinates; check the recorded data")
    kind, wrap = np.array(kind, dtype="<U7"), np.array(wrap, dtype=int)
    if consistent or table is not None:
        keep = consistent_offsets(X, kind, offset if consistent else 0.0, table)
        X, kind, wrap = X[keep], kind[keep], wrap[keep]
    y = np.array([KIND_VALUE[k] for k in kind], dtype=float)
    T = TrainingSet(X, y, kind, wrap)
    return T if thin_spacing is None else thin(T, thin_spacing)
