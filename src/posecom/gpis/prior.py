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
        surface = X[np.asarray(y) == 0]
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
        return np.clip(self.signed_distance(X) / self.width, -1.0, 1.0)

    def to_dict(self):
        return {"name": self.name, "width": self.width, "centre": self.centre_.tolist(),
                "radius": self.radius_}


#: The prior means by name (``GPIS(prior=...)``, ``posecom run --prior``).
PRIORS = {"zero": ZeroMean, "sphere": SphereMean}


def make_prior(prior):
    """A new, unfitted prior from a name in :data:`PRIORS` or a prior instance (copied)."""
    if prior is None:
        return ZeroMean()
    if isinstance(prior, str):
        if prior not in PRIORS:
            raise ValueError(f"Expected a prior among {sorted(PRIORS)}, got {prior!r}")
        return PRIORS[prior]()
    if not (hasattr(prior, "fit") and callable(prior)):
        raise ValueError(f"Expected a prior name or an object with fit(X, y) and __call__(X), "
                         f"got {prior!r}")
    import copy

    return copy.deepcopy(prior)
