"""A sparse GPIS on inducing points of a lattice, for large T with a long length scale.

The exact GPIS (:class:`posecom.gpis.model.GPIS`) factorises one m x m matrix; the local experts
(:class:`posecom.gpis.local.LocalGPIS`) factorise one matrix per cell, each of the rows within a
margin of several length scales, which on a large object with a long fitted l (the bench's
3.7-6.5 cm) is most of T. This model replaces the m training functions k(., x_i) by M << m on
a lattice: the deterministic training conditional (DTC, Quinonero-Candela & Rasmussen, JMLR
2005, eqs. 20-21; the same predictions as Titsias' VFE). With Kuu the kernel of the inducing
points u (plus a jitter ``jitter`` sigma_f^2 I), Kuf that between them and T, and
Lambda = sigma_n^2 I,

    Sigma = Kuu + Kuf Lambda^-1 Kfu,     w = Sigma^-1 Kuf Lambda^-1 (y - m(X)),
    mean(x) = m(x) + k_u(x)^T w,
    var(x)  = k(x, x) - k_u(x)^T Kuu^-1 k_u(x) + k_u(x)^T Sigma^-1 k_u(x).

With u = X (and no jitter) these are the exact GPIS's mean and variance (tested to 1e-8).

**The lattice.** The inducing points are the nodes of a cubic lattice of side ``spacing`` l
(anchored at the origin) within ``reach`` l of a row of T. The squared-exponential kernel's
spectrum is exp(-|w|^2 l^2 / 2): a lattice of side l/2 leaves out the part beyond its Nyquist
frequency pi / (l/2), exp(-2 pi^2) ~ 3e-9 of it per axis, so its functions span k(., x) to
that order near the data. If the lattice would hold more than ``max_inducing`` nodes its side
grows (by 2^(1/3) a step, up to :data:`MAX_SPACING` l, then a warning).

**Sigma in O(m + M^2), not O(m M^2).** For lattice nodes a, b the product of two kernels is a
Gaussian at their midpoint: k(x, a) k(x, b) = sigma_f^4 exp(-|a - b|^2 / 4 l^2)
exp(-|x - (a + b)/2|^2 / l^2). So Kuf Lambda^-1 Kfu is sigma_f^4 exp(-|a - b|^2 / 4 l^2) G(c)
with G(c) = sum_i exp(-|x_i - c|^2 / l^2) / sigma_n^2 on the midpoints c, the nodes of the
half-spacing lattice: one separable grid sum over T (:func:`posecom.gpis.gridsum.grid_kernel_sum`),
then M^2 look-ups. Exact, no truncation, no merging of rows.

**Hyperparameters** are those of the exact GPIS on its ``fit_subsample`` rows (as the local
experts). A warm fit from a fitted SparseGPIS keeps them until T has grown by
:data:`posecom.gpis.schedule.REOPTIMISE_GROWTH` since they were optimised, and keeps its lattice
side; everything else is rebuilt (seconds). The errors against the exact GPIS are measured by
``benchmarks/bench_scale.py`` (docs/scale.md) and bounded in ``tests/gpis/test_sparse.py``.
"""

import warnings

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular

from posecom.errors import PosecomWarning, ResourceError
from posecom.gpis.cells import kernel
from posecom.gpis.gridsum import check_axes, grid_kernel_sum, grid_prior
from posecom.gpis.model import NotFittedError, Params, _one_blas_thread, hyperparameter_estimator
from posecom.gpis.prior import make_prior

#: Lattice side (length scales) and reach of the inducing points around T (length scales).
SPACING = 0.5
REACH = 1.0
#: Most inducing points: the factors take 2 x 8 M^2 bytes (0.58 GB at 6000), a std query M^2.
MAX_INDUCING = 6000
#: Largest lattice side (length scales) the cap on M may push it to, and the side above which
#: that is said: at 0.65 l the mean and std differ from the exact GPIS's by 0.002 and 0.003
#: (99th percentiles, 10,985 rows of the bench), at 0.8 l by 0.02 and 0.03.
MAX_SPACING = 1.0
WARN_SPACING = 0.65
#: Jitter added to Kuu, relative to sigma_f^2: the lattice's Kuu is singular to rounding.
JITTER = 1e-8
#: Relative jitters tried in turn on Sigma's scaled diagonal (:func:`scaled_cholesky`).
SIGMA_JITTERS = (1e-12, 1e-10, 1e-8, 1e-6)
#: Rows per block of the queries and of Kuf in the generic (explicit inducing points) path.
_CHUNK = 2048

_PARAM_NAMES = ("sigma_f", "length_scale", "sigma_n", "optimize", "bounds", "n_restarts",
                "random_state", "optimizer", "prior", "restart_subsample", "fit_subsample",
                "spacing", "reach", "max_inducing", "inducing", "jitter")


#: Cells of the bounding lattice :func:`lattice_nodes` may allocate (one byte each): a region
#: of 2 m at 5 mm holds 6.4e7.
MAX_LATTICE_CELLS = 1e8


def lattice_nodes(X, side, reach):
    """Integer indices of the lattice nodes (side ``side``, m) within ``reach`` (m) of X.

    Parameters
    ----------
    X : ndarray of shape (m, 3)
    side, reach : float
        Metres.

    Returns
    -------
    ndarray of int64, shape (M, 3)
        Node i is at ``side * i``; in lexicographic order.
    """
    from scipy.ndimage import binary_dilation
    from scipy.spatial import cKDTree

    k = int(np.ceil(reach / side))
    lo = np.floor(X.min(axis=0) / side).astype(np.int64) - k
    hi = np.floor(X.max(axis=0) / side).astype(np.int64) + k + 1
    cells = float(np.prod((hi - lo + 1).astype(float)))
    if cells > MAX_LATTICE_CELLS:  # before the allocation (millimetres read as metres: 269 GB)
        span = float(np.ptp(X, axis=0).max())
        raise ResourceError(f"the data span {span:.3g} m: a lattice of {cells:.3g} cells of "
                            f"{side:.3g} m, above {MAX_LATTICE_CELLS:.0e}; are the coordinates "
                            f"in millimetres? posecom works in metres")
    occupied = np.zeros(tuple(hi - lo + 1), dtype=bool)
    cells = np.floor(X / side).astype(np.int64) - lo
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    r = np.arange(-k - 1, k + 2)
    ball = (r[:, None, None] ** 2 + r[None, :, None] ** 2 + r[None, None, :] ** 2
            <= (k + 2) ** 2)  # a node within reach of x is within k + 1 cells of x's cell
    candidates = np.argwhere(binary_dilation(occupied, ball)) + lo
    d = cKDTree(X).query(candidates * side, distance_upper_bound=reach * (1 + 1e-12))[0]
    return candidates[np.isfinite(d)]


def lattice_sigma(index, side, X, weights, sf2, ell):
    """(Kuu, Kuf diag(weights) Kfu) of lattice nodes: the second by the midpoint identity of
    the module notes, G on the half-spacing lattice by one separable grid sum over X.

    Parameters
    ----------
    index : ndarray of int, shape (M, 3)
        Lattice nodes (:func:`lattice_nodes`); node i is at ``side * i``.
    side : float
        Lattice side (m).
    X : ndarray of shape (m, 3)
        Training points (m).
    weights : ndarray of shape (m,)
        1 / noise variance of each row (1 / units of y^2).
    sf2 : float
        sigma_f^2 (units of y^2).
    ell : float
        Length scale l (m).

    Returns
    -------
    Kuu, P : ndarray of shape (M, M)
        sf2 exp(-|a - b|^2 / 2 l^2) and sum_i weights_i k(x_i, a) k(x_i, b).
    """
    lo = index.min(axis=0)
    J = index - lo
    n = J.max(axis=0) + 1
    half = [side / 2.0 * np.arange(2 * lo[d], 2 * (lo[d] + n[d] - 1) + 1) for d in range(3)]
    G = grid_kernel_sum(half, X, weights, 1.0, -1.0 / ell ** 2).ravel()
    strides = np.array([(2 * n[1] - 1) * (2 * n[2] - 1), 2 * n[2] - 1, 1])
    quarter = [np.exp(-(side * np.arange(n[d])) ** 2 / (4.0 * ell ** 2)) for d in range(3)]
    M = len(J)
    Kuu, P = np.empty((M, M)), np.empty((M, M))
    rows = max(1, int(8e6 // M))
    for start in range(0, M, rows):
        a = slice(start, min(start + rows, M))
        E = np.ones((a.stop - start, M))
        mid = np.zeros((a.stop - start, M), dtype=np.int64)
        for d in range(3):
            E *= quarter[d][np.abs(J[a, d][:, None] - J[None, :, d])]
            mid += (J[a, d][:, None] + J[None, :, d]) * strides[d]
        Kuu[a] = sf2 * E * E
        P[a] = sf2 * sf2 * E * G[mid]
    return Kuu, P


def lattice_projection(index, side, X, values, sf2, ell):
    """Kuf values at the lattice nodes ``index`` (M, 3) of side ``side`` (m): sum_i values_i
    k(x_i, u_j) for X (m, 3) and values (m,), by one separable grid sum; shape (M,)."""
    lo = index.min(axis=0)
    J = index - lo
    n = J.max(axis=0) + 1
    axes = [side * np.arange(lo[d], lo[d] + n[d]) for d in range(3)]
    grid = grid_kernel_sum(axes, X, values, sf2, -0.5 / ell ** 2)
    return grid[J[:, 0], J[:, 1], J[:, 2]]


def dense_sigma(U, X, weights, values, sf2, ell):
    """(Kuu, Kuf diag(weights) Kfu, Kuf values) of any inducing points U (M, 3), by blocks of
    the rows of X (m, 3), weights and values (m,); shapes (M, M), (M, M), (M,). O(m M^2)."""
    scale = -0.5 / ell ** 2
    Kuu = kernel(U, U, sf2, scale)
    P, b = np.zeros_like(Kuu), np.zeros(len(U))
    for start in range(0, len(X), _CHUNK):
        K = kernel(U, X[start:start + _CHUNK], sf2, scale)  # (M, chunk)
        b += K @ values[start:start + _CHUNK]
        P += (K * weights[start:start + _CHUNK]) @ K.T
    return Kuu, P, b


def scaled_cholesky(A):
    """Lower Cholesky factor of a symmetric positive definite A (M, M), overwritten, by Jacobi
    scaling: L = D^-1 chol(D A D + e I) with D = diag(A)^-1/2, e the first of 0 and
    :data:`SIGMA_JITTERS` that factorises.

    Sigma's diagonal spans sigma_f^2 (nodes far from T) to ~1e8 (nodes among dense rows): its
    entries' rounding alone makes it indefinite unscaled; scaled, the smallest eigenvalues are
    the lattice's (Kuu is singular to rounding), so a relative jitter of 1e-12 may be needed.

    Returns
    -------
    L : ndarray of shape (M, M)
    jitter : float
        e, relative to each diagonal entry (0 if none was needed).
    """
    from scipy.linalg import LinAlgError

    d = 1.0 / np.sqrt(np.diag(A))
    A *= d[:, None]
    A *= d[None, :]
    for e in (0.0,) + SIGMA_JITTERS:
        try:
            S = A.copy() if e < SIGMA_JITTERS[-1] else A
            S.flat[::len(S) + 1] += e
            L = cholesky(S, lower=True, overwrite_a=True, check_finite=False)
            break
        except LinAlgError:
            continue
    else:  # pragma: no cover
        raise LinAlgError("the sparse GPIS's Sigma is not positive definite")
    L /= d[:, None]
    return L, e


class SparseGPIS(Params):
    """GPIS of inducing points on a lattice near T (DTC / VFE; module notes).

    Same estimator API as :class:`posecom.gpis.model.GPIS` (``fit`` returns self, ``predict``
    with ``return_std``, ``predict_grid``, ``predict_mean``, fitted state ending in ``_``).

    Parameters
    ----------
    sigma_f, length_scale, sigma_n, optimize, bounds, n_restarts, random_state, optimizer, prior,
    restart_subsample, fit_subsample
        As :class:`posecom.gpis.model.GPIS`; ``fit_subsample`` defaults to 1200 rows.
    spacing : float, default=SPACING
        Lattice side, in length scales (the first one tried: it grows with ``max_inducing``).
    reach : float, default=REACH
        Inducing points are the nodes within this many length scales of a row of T.
    max_inducing : int, default=MAX_INDUCING
        Most inducing points; the lattice side grows (up to ``MAX_SPACING`` l) to keep to it.
    inducing : array-like of shape (M, 3), optional
        Explicit inducing points (m) instead of the lattice (Sigma is then O(m M^2)).
    jitter : float, default=JITTER
        Added to Kuu's diagonal, times sigma_f^2; >= 0.

    Attributes
    ----------
    X_train_, y_train_, prior_, sigma_f_, length_scale_, sigma_n_, theta_
        As :class:`posecom.gpis.model.GPIS`.
    log_marginal_likelihood_value_ : float
        LML of the hyperparameter fit's rows (the subsample), not of all of T.
    inducing_ : ndarray of shape (M, 3)
        Inducing points (m).
    spacing_ : float
        Lattice side (m; NaN for explicit inducing points).
    L_uu_, L_sigma_ : ndarray of shape (M, M)
        Lower Cholesky factors of Kuu + jitter sigma_f^2 I and of Sigma.
    w_ : ndarray of shape (M,)
        Sigma^-1 Kuf Lambda^-1 (y - m(X)): the mean's weights.
    optimised_at_ : int
        Rows of T when the hyperparameters were last optimised.
    n_iter_, n_fev_, n_hev_ : int
        As :class:`posecom.gpis.model.GPIS` (0 when the hyperparameters were kept).
    """

    _param_names = _PARAM_NAMES

    def __init__(self, sigma_f=1.0, length_scale=0.03, sigma_n=0.01, optimize=True, bounds=None,
                 n_restarts=3, random_state=0, optimizer="newton", prior="zero",
                 restart_subsample=None, fit_subsample=1200, spacing=SPACING, reach=REACH,
                 max_inducing=MAX_INDUCING, inducing=None, jitter=JITTER):
        self.sigma_f = sigma_f
        self.length_scale = length_scale
        self.sigma_n = sigma_n
        self.optimize = optimize
        self.bounds = bounds
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.optimizer = optimizer
        self.prior = prior
        self.restart_subsample = restart_subsample
        self.fit_subsample = fit_subsample
        self.spacing = spacing
        self.reach = reach
        self.max_inducing = max_inducing
        self.inducing = inducing
        self.jitter = jitter

    def _check_fitted(self):
        if not hasattr(self, "w_"):
            raise NotFittedError("Expected a fitted SparseGPIS; call fit(X, y) before using it")

    def _check_own(self):
        for name in ("spacing", "reach"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Expected {name} > 0 (length scales), got {v!r}")
        if not (isinstance(self.max_inducing, int | np.integer) and self.max_inducing > 0):
            raise ValueError(f"Expected max_inducing as an integer > 0, got "
                             f"{self.max_inducing!r}")
        if not (np.isfinite(self.jitter) and self.jitter >= 0):
            raise ValueError(f"Expected jitter >= 0, got {self.jitter!r}")

    def _hyper_estimator(self):
        """The exact GPIS whose hyperparameter fit this model shares."""
        return hyperparameter_estimator(self)

    # -- fitting ----------------------------------------------------------------------------

    def fit(self, X, y, warm_start=None):
        """Fit the hyperparameters on a subsample, then the inducing points' posterior.

        Parameters
        ----------
        X : array-like of shape (m, 3)
            Training points (m).
        y : array-like of shape (m,)
        warm_start : SparseGPIS, GPIS, LocalGPIS or tuple of 3 floats, optional
            As :meth:`posecom.gpis.model.GPIS.fit`; a fitted SparseGPIS also lends its
            optimisation schedule and lattice side (incremental update).

        Returns
        -------
        self : SparseGPIS
        """
        from posecom.gpis.schedule import kept_schedule

        self._check_own()
        hyper = self._hyper_estimator()
        previous = warm_start if isinstance(warm_start, SparseGPIS) else None
        X, y, theta0 = hyper._check_fit(X, y, warm_start)
        X, y = X.copy(), y.copy()
        prior = make_prior(self.prior).fit(X, y)
        r = y - prior(X)
        with _one_blas_thread():
            if kept_schedule(previous, X):
                theta = previous.theta_
                self.optimised_at_ = previous.optimised_at_
                hyper.n_iter_ = hyper.n_fev_ = hyper.n_hev_ = 0
            else:
                theta = hyper._optimised_theta(X, r, theta0, warm_start is not None)
                self.optimised_at_ = len(X)
            lml = self._subsample_lml(hyper, X, r, theta)  # of these rows, kept theta or not
            self.X_train_, self.y_train_, self.prior_ = X, y, prior
            self.theta_ = np.asarray(theta, dtype=np.float64).copy()
            self.sigma_f_, self.length_scale_, self.sigma_n_ = (float(v) for v in np.exp(theta))
            self.log_marginal_likelihood_value_ = float(lml)
            self.n_iter_, self.n_fev_, self.n_hev_ = hyper.n_iter_, hyper.n_fev_, hyper.n_hev_
            same = previous is not None and np.array_equal(previous.theta_, self.theta_)
            self._posterior(r, previous.spacing_ / self.length_scale_ if same else None)
        return self

    @staticmethod
    def _subsample_lml(hyper, X, r, theta):
        """LML at ``theta`` of the rows the hyperparameters were fitted on."""
        from posecom.gpis.likelihood import LogMarginalLikelihood
        from posecom.gpis.model import _over, subsample_rows

        rows = (subsample_rows(X, hyper.fit_subsample) if _over(len(X), hyper.fit_subsample)
                else np.arange(len(X)))
        return LogMarginalLikelihood(X[rows], r[rows]).value(theta)

    def _lattice(self, spacing):
        """Lattice indices and side (m): from ``spacing`` l, grown while over max_inducing."""
        ell = self.length_scale_
        while True:
            index = lattice_nodes(self.X_train_, spacing * ell, self.reach * ell)
            if len(index) <= self.max_inducing or spacing >= MAX_SPACING * (1 - 1e-9):
                break
            spacing = min(spacing * 2.0 ** (1.0 / 3.0), MAX_SPACING)
        if len(index) > self.max_inducing:
            warnings.warn(f"the sparse GPIS needs {len(index):,} inducing points at its "
                          f"coarsest lattice ({MAX_SPACING:g} length scales), more than "
                          f"max_inducing = {self.max_inducing:,}: it takes more memory and "
                          f"time than its budget; use --gpis local", PosecomWarning,
                          stacklevel=4)
        elif spacing > WARN_SPACING * (1 + 1e-9):
            warnings.warn(f"the sparse GPIS coarsened its lattice to {spacing:.2g} length "
                          f"scales to keep to {self.max_inducing:,} inducing points: its mean "
                          f"and std may differ from the exact GPIS's by 0.01-0.05 (docs/"
                          f"scale.md); use --gpis local", PosecomWarning, stacklevel=4)
        return index, spacing * ell

    def _posterior(self, r, spacing=None):
        """Kuu, Sigma, their factors and w on the residuals ``r`` (module notes)."""
        sf2, ell = self.sigma_f_ ** 2, self.length_scale_
        weights = np.full(len(r), 1.0 / self.sigma_n_ ** 2)
        if self.inducing is None:
            index, self.spacing_ = self._lattice(self.spacing if spacing is None else spacing)
            self.inducing_ = index * self.spacing_
            Kuu, P = lattice_sigma(index, self.spacing_, self.X_train_, weights, sf2, ell)
            b = lattice_projection(index, self.spacing_, self.X_train_, weights * r, sf2, ell)
        else:
            from posecom.validation import check_points

            self.inducing_, self.spacing_ = check_points(self.inducing, "inducing").copy(), np.nan
            Kuu, P, b = dense_sigma(self.inducing_, self.X_train_, weights, weights * r, sf2,
                                    ell)
        Kuu.flat[::len(Kuu) + 1] += self.jitter * sf2
        P += Kuu
        self.L_uu_ = cholesky(Kuu, lower=True, overwrite_a=True, check_finite=False)
        self.L_sigma_, self.sigma_jitter_ = scaled_cholesky(P)
        self.w_ = cho_solve((self.L_sigma_, True), b, check_finite=False)

    # -- prediction -------------------------------------------------------------------------

    def predict(self, X, return_std=False):
        """Posterior mean and, optionally, std of the latent f (as GPIS.predict), by DTC.

        Parameters
        ----------
        X : array-like of shape (n, 3)
            Query points (m).
        return_std : bool, default=False

        Returns
        -------
        mean : ndarray of shape (n,)
        std : ndarray of shape (n,)
            Only if ``return_std``.
        """
        from posecom.validation import check_points

        self._check_fitted()
        X = check_points(X, "X")
        sf2, scale = self.sigma_f_ ** 2, -0.5 / self.length_scale_ ** 2
        mean = self.prior_(X) if len(X) else np.zeros(0)
        std = np.empty(len(X)) if return_std else None
        with _one_blas_thread():
            for start in range(0, len(X), _CHUNK):
                block = slice(start, min(start + _CHUNK, len(X)))
                Ks = kernel(self.inducing_, X[block], sf2, scale)  # (M, b)
                mean[block] += self.w_ @ Ks
                if return_std:
                    q = solve_triangular(self.L_uu_, Ks, lower=True, check_finite=False)
                    s = solve_triangular(self.L_sigma_, Ks, lower=True, check_finite=False,
                                         overwrite_b=True)
                    var = sf2 - np.einsum("ij,ij->j", q, q) + np.einsum("ij,ij->j", s, s)
                    std[block] = np.sqrt(np.maximum(var, 0.0))
        return (mean, std) if return_std else mean

    def predict_grid(self, axes):
        """Posterior mean on the regular grid of ``axes`` (as :meth:`predict` at its points),
        by one separable kernel sum over the inducing points.

        Parameters
        ----------
        axes : sequence of three ndarray, shapes (nx,), (ny,), (nz,)
            Grid coordinates (m) per axis.

        Returns
        -------
        mean : ndarray of shape (nx, ny, nz)
        """
        self._check_fitted()
        axes = check_axes(axes)
        with _one_blas_thread():
            mean = grid_kernel_sum(axes, self.inducing_, self.w_, self.sigma_f_ ** 2,
                                   -0.5 / self.length_scale_ ** 2)
        mean += grid_prior(self.prior_, axes)
        return mean

    def predict_mean(self, X, atol=1e-4):
        """Posterior mean at X (n, 3), shape (n,): :meth:`predict`'s (``atol`` > 0, units of
        y, is accepted for the API of :meth:`posecom.gpis.model.GPIS.predict_mean`)."""
        if not (np.isfinite(atol) and atol > 0):
            raise ValueError(f"Expected atol > 0, got {atol}")
        return self.predict(X)

    def summary(self):
        """One line saying what the fitted model is (for the command line's report)."""
        self._check_fitted()
        side = ("" if not np.isfinite(self.spacing_)
                else f" on a {self.spacing_ * 1e3:.3g} mm lattice")
        return (f"sparse GPIS: {len(self.inducing_):,} inducing points{side} for "
                f"{len(self.X_train_):,} rows")

    @property
    def n_inducing_(self):
        """Number of inducing points."""
        self._check_fitted()
        return len(self.inducing_)
