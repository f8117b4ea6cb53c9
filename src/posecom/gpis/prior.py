"""Prior means of the GPIS: what the estimate falls back to away from the data.

The paper's GPIS has a zero prior mean (section 3.3). Its posterior mean decays to 0 a few
length scales from every training point, which is the level of the surface itself: in a region
much larger than the object, marching cubes then finds sheets far from the data, and a few
length scales inside a large object the mean comes back to 0 and the estimate has a tunnel
(docs/estimation.md, "Prior mean"). A geometric prior mean (Martens, Poffet, Ricci and
Kanoulas, "Geometric priors for Gaussian process implicit surfaces", RA-L 2017) fixes both: the
GP models the residual y - m(x), and away from the data the estimate falls back to a simple
shape fitted to the contacts, outside (+1) far from it and inside (-1) deep within it.

The targets of T are a step across the surface: 0 on it, +1 at +d and -1 at -d along the
normal (:mod:`posecom.gpis.data`). A prior of the same form is the signed distance to the
fitted shape over d, clipped to [-1, 1]:

    m(x) = clip(s(x) / w, -1, 1),    w = d by default.

A prior is an object with ``fit(X, y)`` (returns self; fitted attributes end in ``_``) and
``__call__(X) -> (k,)``. :class:`GPIS` takes one as its ``prior`` parameter, by name or as an
instance; the fit is on the contact points (y = 0) of T only, so it needs no mesh.
"""

import numpy as np

from posecom.validation import check_points

#: Default width w (m) of the prior's step: the offset d of the generated points
#: (:data:`posecom.gpis.data.DEFAULT_OFFSET`), so the prior takes the targets' values at +-d.
DEFAULT_WIDTH = 0.005

#: Fewest contact points that determine a sphere (4 in general position); with fewer, or
#: coplanar ones, the prior falls back to the contacts' centroid and RMS radius.
MIN_SPHERE_POINTS = 4


class ZeroMean:
    """The paper's prior mean, m(x) = 0."""

    name = "zero"

    def fit(self, X, y):
        return self

    def __call__(self, X):
        return np.zeros(len(np.asarray(X)))

    def to_dict(self):
        return {"name": self.name}


def fit_sphere(points):
    """Least-squares sphere through points (the algebraic fit, Pratt 1987 / Kasa 1976).

    |x|^2 = 2 c.x + (r^2 - |c|^2) is linear in (c, r^2 - |c|^2); it is solved by least
    squares, exact for points on a sphere.

    Parameters
    ----------
    points : ndarray, shape (k, 3)

    Returns
    -------
    centre : ndarray, shape (3,)
    radius : float
        Radius (m). With fewer than :data:`MIN_SPHERE_POINTS` points, or when they are
        (nearly) coplanar, the centroid and the RMS distance to it.
    """
    P = check_points(points, "points")
    if len(P) == 0:
        raise ValueError("Expected at least one point to fit a sphere, got none")
    centroid = P.mean(axis=0)
    fallback = centroid, float(np.sqrt(np.mean(np.sum((P - centroid) ** 2, axis=1))))
    if len(P) < MIN_SPHERE_POINTS:
        return fallback
    Q = P - centroid  # centred for conditioning
    A = np.column_stack([2.0 * Q, np.ones(len(Q))])
    b = np.sum(Q * Q, axis=1)
    sol, _, rank, sv = np.linalg.lstsq(A, b, rcond=None)
    if rank < 4 or sv[-1] < 1e-9 * sv[0]:
        return fallback
    c = sol[:3]
    r2 = sol[3] + c @ c
    if not r2 > 0:
        return fallback
    return centroid + c, float(np.sqrt(r2))


class SphereMean:
    """m(x) = clip((|x - c| - r) / w, -1, 1) for the sphere (c, r) fitted to the contacts.

    Parameters
    ----------
    width : float
        w (m): the distance from the sphere at which the prior reaches +-1.

    Attributes
    ----------
    centre_ : ndarray, shape (3,)
    radius_ : float
    """

    name = "sphere"

    def __init__(self, width=DEFAULT_WIDTH):
        self.width = width

    def fit(self, X, y):
        """Fit the sphere to the rows of ``X`` with ``y == 0`` (the contacts); returns self."""
        X = check_points(X, "X")
        y = np.asarray(y)
        if y.shape != (len(X),):
            raise ValueError(f"Expected y of shape ({len(X)},) (one value per row of X), got "
                             f"{y.shape}")
        surface = X[y == 0]
        if len(surface) == 0:
            raise ValueError("Expected contact points (y = 0) to fit the prior mean, got none")
        if not (np.isfinite(self.width) and self.width > 0):
            raise ValueError(f"Expected a positive prior width (m), got {self.width}")
        self.centre_, self.radius_ = fit_sphere(surface)
        return self

    def signed_distance(self, X):
        """|x - c| - r (m), shape (k,): negative inside the sphere."""
        return np.linalg.norm(np.asarray(X, float) - self.centre_, axis=1) - self.radius_

    def __call__(self, X):
        return np.clip(self.signed_distance(check_points(X, "X")) / self.width, -1.0, 1.0)

    def to_dict(self):
        return {"name": self.name, "width": self.width, "centre": self.centre_.tolist(),
                "radius": self.radius_}


def fit_ellipsoid(points):
    """Least-squares axis-aligned ellipsoid through points (algebraic fit).

    a x^2 + b y^2 + c z^2 + d x + e y + f z = 1 (in coordinates centred on the centroid) is
    linear in its 6 coefficients; it is an ellipsoid when a, b, c > 0 and the right-hand side
    after completing the squares is positive. Exact for points on an axis-aligned ellipsoid.

    Parameters
    ----------
    points : ndarray, shape (k, 3)

    Returns
    -------
    centre : ndarray, shape (3,)
    radii : ndarray, shape (3,)
        Semi-axes (m) along x, y, z. Falls back to the sphere fit (three equal radii) when the
        points do not determine an ellipsoid (fewer than 6, degenerate, or a hyperboloid).
    """
    P = check_points(points, "points")
    centre, radius = fit_sphere(P)
    sphere = centre, np.full(3, radius)
    if len(P) < 6:
        return sphere
    mu = P.mean(axis=0)
    Q = P - mu
    A = np.column_stack([Q * Q, Q])
    sol, _, rank, sv = np.linalg.lstsq(A, np.ones(len(Q)), rcond=None)
    if rank < 6 or sv[-1] < 1e-9 * sv[0] or np.any(sol[:3] <= 0):
        return sphere
    quad, lin = sol[:3], sol[3:]
    c = -lin / (2.0 * quad)
    rhs = 1.0 + np.sum(quad * c * c)
    if not rhs > 0:
        return sphere
    return mu + c, np.sqrt(rhs / quad)


class EllipsoidMean(SphereMean):
    """m(x) = clip(s(x) / w, -1, 1) for the axis-aligned ellipsoid fitted to the contacts.

    s(x) is the distance from x to the ellipsoid along the ray from its centre,
    |x - c| (1 - 1 / |(x - c) / radii|): exact on the axes and for a sphere, and of the right
    sign everywhere.

    Attributes
    ----------
    centre_ : ndarray, shape (3,)
    radii_ : ndarray, shape (3,)
    """

    name = "ellipsoid"

    def fit(self, X, y):
        """Fit the ellipsoid to the rows of ``X`` with ``y == 0``; returns self."""
        super().fit(X, y)
        X = check_points(X, "X")
        self.centre_, self.radii_ = fit_ellipsoid(X[np.asarray(y) == 0])
        self.radius_ = float(self.radii_.min())
        return self

    def signed_distance(self, X):
        d = np.asarray(X, float) - self.centre_
        r = np.linalg.norm(d, axis=1)
        q = np.linalg.norm(d / self.radii_, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = r * (1.0 - 1.0 / q)
        return np.where(q > 0, s, -self.radii_.min())

    def to_dict(self):
        return {"name": self.name, "width": self.width, "centre": self.centre_.tolist(),
                "radii": self.radii_.tolist()}


#: Rows per block when a prior is evaluated against the hull's facets: the (rows x facets)
#: product (4 MB at 1000 facets) stays in cache, 3x faster than blocks of 8192 rows.
_HULL_CHUNK = 512


class HullMean(SphereMean):
    """m(x) = clip(s(x) / w, -1, 1) for the convex hull of the contacts.

    s(x) = max over the hull's facets of n . x + b (outward unit normals): the exact signed
    distance inside the hull, and a lower bound of it outside (exact where the closest point
    is inside a facet), so its sign is exact everywhere. The hull claims "inside" only where
    contacts enclose it: a wrap's contacts surround the cross-section it wrapped, so away from
    the wraps the prior is +1 (outside), unlike a sphere fitted to an elongated object, which
    extends far beyond the data. While the contacts are coplanar (one wrap) or too few for a
    3-D hull, the sphere fit stands in.

    Parameters
    ----------
    width : float
        w (m), as :class:`SphereMean`'s.
    table : float, optional
        Height (m) of the table the object rests on: the hull is that of the contacts and of
        the projections on the table of its foot, the contacts within :data:`FOOT_BAND` w of
        the lowest, so the prior says "inside" from the lowest wrap down to the table, where
        no wrap reaches. None: the contacts' hull alone.

    Attributes
    ----------
    equations_ : ndarray, shape (f, 4)
        Facet planes (n, b) of the hull; None when the sphere stands in.
    """

    name = "hull"

    def __init__(self, width=DEFAULT_WIDTH, table=None):
        super().__init__(width)
        self.table = table

    def fit(self, X, y):
        """Fit the hull of the rows of ``X`` with ``y == 0``; returns self."""
        from scipy.spatial import ConvexHull, QhullError

        super().fit(X, y)
        surface = check_points(X, "X")[np.asarray(y) == 0]
        if self.table is not None and len(surface):  # the foot continues down to the table
            foot = surface[surface[:, 2] <= surface[:, 2].min() + FOOT_BAND * self.width].copy()
            foot[:, 2] = float(self.table)
            surface = np.vstack([surface, foot])
        self.equations_ = None
        if len(surface) >= 4:
            try:
                hull = ConvexHull(surface)
            except QhullError:  # coplanar or degenerate: the sphere stands in
                return self
            if hull.volume > MIN_HULL_VOLUME:
                self.equations_ = hull.equations
        return self

    def signed_distance(self, X):
        if self.equations_ is None:
            return super().signed_distance(X)
        X = np.asarray(X, float)
        n, b = self.equations_[:, :3], self.equations_[:, 3]
        out = np.empty(len(X))
        work = np.empty((min(_HULL_CHUNK, len(X)), len(b)))  # one buffer, kept in cache
        for i in range(0, len(X), _HULL_CHUNK):
            rows = X[i:i + _HULL_CHUNK]
            s = np.matmul(rows, n.T, out=work[:len(rows)])
            s += b
            s.max(axis=1, out=out[i:i + _HULL_CHUNK])
        return out

    def __call__(self, X):
        """clip(s / w, -1, 1), with s evaluated only where the clip does not decide it.

        The points are binned in cubes (sides :data:`HULL_CELLS`, coarse to fine); on each
        cube's bounding box a facet's n . x + b ranges over n . c + b -+ |n| . h (centre c,
        half-widths h). Where some facet's minimum is >= w the whole box has s >= w (m = +1);
        where every facet's maximum is <= -w, s <= -w (m = -1). The undecided boxes go to the
        next, finer cubes, and what is left, within about w of the hull's surface, is evaluated
        point by point: the same values, a fraction of the work on a grid over a region much
        larger than the object.
        """
        if self.equations_ is None:
            return super().__call__(X)
        X = check_points(X, "X")
        out = np.empty(len(X))
        rows = np.arange(len(X))
        for side in HULL_CELLS:
            if len(rows) == 0:
                return out
            value = self._decided(X[rows], side)
            out[rows] = value
            rows = rows[value == 0.0]
        if len(rows):
            out[rows] = np.clip(self.signed_distance(X[rows]) / self.width, -1.0, 1.0)
        return out

    def _decided(self, X, side):
        """Per row of ``X``: +1 or -1 where its cube of ``side`` (m) decides m, else 0."""
        cells = np.floor((X - X.min(axis=0)) / side).astype(np.int64)
        dims = cells.max(axis=0) + 1
        ids = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
        order = np.argsort(ids, kind="stable")
        new_cell = np.r_[True, ids[order][1:] != ids[order][:-1]]
        starts = np.flatnonzero(new_cell)
        if len(starts) * MIN_POINTS_PER_CUBE > len(X):  # cubes cost more than the points
            return np.zeros(len(X))
        cell = np.empty(len(X), dtype=np.int64)
        cell[order] = np.cumsum(new_cell) - 1
        lo = np.minimum.reduceat(X[order], starts, axis=0)
        hi = np.maximum.reduceat(X[order], starts, axis=0)
        return self._box_values(lo, hi)[cell]

    def _box_values(self, lo, hi):
        """+1 / -1 where the box (``lo``, ``hi``) lies wholly outside / inside the band of
        width w about the hull, else 0; (boxes x facets) blocks of :data:`_HULL_CHUNK` rows,
        which stay in cache."""
        n, b = self.equations_[:, :3], self.equations_[:, 3]
        abs_n = np.abs(n).T
        value = np.zeros(len(lo))
        for i in range(0, len(lo), _HULL_CHUNK):
            low, high, v = lo[i:i + _HULL_CHUNK], hi[i:i + _HULL_CHUNK], value[i:i + _HULL_CHUNK]
            mid = 0.5 * (low + high) @ n.T + b
            spread = 0.5 * (high - low) @ abs_n
            v[(mid - spread).max(axis=1) >= self.width] = 1.0
            v[(mid + spread).max(axis=1) <= -self.width] = -1.0
        return value

    def to_dict(self):
        d = {"name": self.name, "width": self.width}
        if self.equations_ is None:
            d.update(fallback="sphere", centre=self.centre_.tolist(), radius=self.radius_)
        else:
            d["facets"] = int(len(self.equations_))
        if self.table is not None:
            d["table"] = float(self.table)
        return d


class SectionHullMean(HullMean):
    """m(x) = min over windows of the hull means of ``window`` adjacent wrapped tilts.

    The contacts are grouped by the wrap plane they lie on (within :data:`ON_PLANE`), the
    groups ordered by tilt from the table up, and every ``window`` consecutive groups give one
    convex hull (its contacts within :data:`FOOT_BAND` w of the lowest contact of all projected
    on the table, as :class:`HullMean`'s foot). m is the clipped signed distance to the union
    of these hulls, min over them of each one's (clip is monotone): a concavity that lies
    between sections — under a bar, between legs — is left outside, where the hull of every
    contact fills it. Where no window gives a 3-D hull, the hull of every contact stands in.

    Parameters
    ----------
    width, table
        As :class:`HullMean`'s.
    sections : sequence of (tilt, point, normal)
        The wrap plane of each wrap: tilt (rad), a point (3,) and the unit normal (3,) (m).
    window : int
        Adjacent tilts per hull (docs/estimation.md, "Prior mean": 3 by measurement).

    Attributes
    ----------
    parts_ : list of HullMean
        One fitted hull per window (empty when the hull of every contact stands in).
    """

    name = "sections"

    def __init__(self, width=DEFAULT_WIDTH, table=None, sections=(), window=3):
        super().__init__(width, table)
        self.sections, self.window = sections, window

    def fit(self, X, y):
        """Fit the hull of every contact (the fallback), then one hull per window; returns self."""
        from scipy.spatial import ConvexHull, QhullError

        super().fit(X, y)
        self.parts_ = []
        if self.equations_ is None or not len(self.sections):
            return self
        P = check_points(X, "X")[np.asarray(y) == 0]
        tilt = np.array([float(t) for t, _, _ in self.sections])
        point = np.array([p for _, p, _ in self.sections], dtype=float).reshape(-1, 3)
        normal = np.array([n for _, _, n in self.sections], dtype=float).reshape(-1, 3)
        off = np.abs(P @ normal.T - np.sum(normal * point, axis=1))
        nearest = off.argmin(axis=1)
        on = off[np.arange(len(P)), nearest] < ON_PLANE
        groups = [P[on & np.isin(nearest, np.flatnonzero(np.isclose(tilt, t)))]
                  for t in np.unique(np.round(tilt, 9))]
        groups = [g for g in groups if len(g)]
        if not groups:  # no contact on its wrap's plane (recorded planes off): the hull stands in
            return self
        low = P[:, 2].min()
        for i in range(max(1, len(groups) - self.window + 1)):
            Q = np.vstack(groups[i:i + self.window])
            if self.table is not None:
                foot = Q[Q[:, 2] <= low + FOOT_BAND * self.width].copy()
                foot[:, 2] = float(self.table)
                Q = np.vstack([Q, foot])
            if len(Q) < 4:
                continue
            try:
                hull = ConvexHull(Q)
            except QhullError:  # coplanar: one wrap's contacts
                continue
            if hull.volume > MIN_HULL_VOLUME:
                part = HullMean(self.width)
                part.equations_ = hull.equations
                self.parts_.append(part)
        return self

    # HullMean.__call__ bins the points in cubes once; a union is decided on a cube as +1 where
    # every hull's is, -1 where some hull's is, and the rest evaluated point by point.
    def signed_distance(self, X):
        if not getattr(self, "parts_", None):
            return super().signed_distance(X)
        return np.min([p.signed_distance(X) for p in self.parts_], axis=0)

    def _box_values(self, lo, hi):
        if not getattr(self, "parts_", None):
            return super()._box_values(lo, hi)
        values = np.array([p._box_values(lo, hi) for p in self.parts_])
        return np.where((values == -1.0).any(axis=0), -1.0, (values == 1.0).all(axis=0) * 1.0)

    def to_dict(self):
        d = super().to_dict()
        d.update(name=self.name, window=int(self.window), hulls=len(self.parts_))
        return d


#: Largest distance (m) of a contact from its wrap's plane for :class:`SectionHullMean` to
#: group it with that plane (contacts lie on it; thinning moves a merged row under 1 mm).
ON_PLANE = 0.002

#: Sides (m) of the cubes, coarse to fine, in which :meth:`HullMean.__call__` bounds the facet
#: planes: most cubes of a region far larger than the object are decided whole at the first,
#: most of the rest within a few millimetres of the hull at the second.
HULL_CELLS = (0.032, 0.008)

#: A level of cubes is used where they hold at least this many points each on average: a cube
#: costs twice a point (its facet planes' range, not their value), and a grid as coarse as the
#: cubes (the steering grid at 8 mm) has one point per cube.
MIN_POINTS_PER_CUBE = 4

#: The foot of an object on the table: the contacts within this many prior widths w (2 w =
#: 2 d = 1 cm, the targets' step) of the lowest one, projected on the table by
#: :class:`HullMean`. Projecting every contact instead claims the space under any overhang
#: (a table-like mesh with legs: F5 0.75 -> 0.55); docs/estimation.md, "The table".
FOOT_BAND = 2.0

#: Smallest hull volume (m^3) taken as 3-D: contacts of one wrap lie in its plane.
MIN_HULL_VOLUME = 1e-9

#: The prior means by name (``GPIS(prior=...)``, ``posecom run --prior``).
PRIORS = {"zero": ZeroMean, "sphere": SphereMean, "ellipsoid": EllipsoidMean, "hull": HullMean,
          "sections": SectionHullMean}


def make_prior(prior, table=None, sections=()):
    """A new, unfitted prior from a name in :data:`PRIORS` or a prior instance (copied).

    ``table`` (m), the height of the table the object rests on, goes to the priors that use it
    (:class:`HullMean`, :class:`SectionHullMean`); a name without it gives the prior of the
    contacts alone. ``sections``, (tilt, point, normal) of each wrap's plane, goes to
    :class:`SectionHullMean`.
    """
    if prior is None:
        return ZeroMean()
    if isinstance(prior, str):
        if prior not in PRIORS:
            raise ValueError(f"Expected a prior among {sorted(PRIORS)}, got {prior!r}")
        if PRIORS[prior] is SectionHullMean:
            return SectionHullMean(table=table, sections=tuple(sections))
        if table is not None and PRIORS[prior] is HullMean:
            return HullMean(table=table)
        return PRIORS[prior]()
    if not (hasattr(prior, "fit") and callable(prior)):
        raise ValueError(f"Expected a prior name or an object with fit(X, y) and __call__(X), "
                         f"got {prior!r}")
    import copy

    return copy.deepcopy(prior)
