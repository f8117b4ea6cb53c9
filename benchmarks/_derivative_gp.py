"""An exact GPIS with gradient observations: contact normals as observations of grad f.

Measurement code for ``benchmarks/bench_normals.py``, not part of the posecom package. The model
is posecom's exact GPIS (:class:`posecom.gpis.model.GPIS`: the squared-exponential kernel on the
residual of a prior mean, Cholesky with the same jitter ladder) with a second kind of row: at a
point x_p, the three components of the gradient of f are observed.

The GP models the residual r(x) = f(x) - m(x) ~ GP(0, k), with

    k(x, x') = sigma_f^2 exp(-|x - x'|^2 / (2 l^2)).

Differentiation is linear, so the derivatives of a GP are jointly Gaussian with its values, and
their covariances are the derivatives of k (Rasmussen & Williams, *Gaussian Processes for
Machine Learning*, 2006, section 9.4; Solak et al., "Derivative observations in Gaussian process
models of dynamic systems", NIPS 15 (2002)). For the SE kernel they are in closed form; with
D = x - x' (m):

    cov(f(x), f(x'))             = k(x, x')
    cov(f(x), d f(x') / dx'_j)   = k(x, x') D_j / l^2
    cov(d f(x) / dx_i, f(x'))    = -k(x, x') D_i / l^2
    cov(d f(x) / dx_i, d f(x') / dx'_j) = k(x, x') (delta_ij / l^2 - D_i D_j / l^4)

Observations: value rows y_v - m(X_v) with noise variance sigma_n^2 and gradient rows
G_p - grad m(x_p) (three per point, point-major: row 3 p + j is component j of point p) with
noise variance sigma_g^2 per component. The prior's gradient is taken by central differences
(:func:`prior_gradient`): the hull prior is piecewise linear, so they are exact inside a facet.

The checks (:func:`check_mean_gradient`, :func:`check_equals_gpis`) are what
``bench_normals.py --check`` and ``tests/test_bench_normals.py`` run.
"""

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

from posecom.gpis.gridsum import BLOCK_BYTES, axis_factors, check_axes, grid_point_array
from posecom.gpis.likelihood import _JITTER
from posecom.gpis.model import subsample_rows

#: Step (m) of the central differences of the prior mean: the hull prior changes by 1 over
#: w = 5 mm, so rounding is ~1e-16 / 1e-6 of its slope, and a facet is far wider than 2 h.
PRIOR_STEP = 1e-6

#: Query rows per block in predict: bounds the cross-covariance to ~1024 x (nv + 3 ng) floats.
CHUNK = 1024


def prior_gradient(prior, X, h=PRIOR_STEP):
    """Gradient of the prior mean by central differences.

    Parameters
    ----------
    prior : callable
        ``prior(X) -> (n,)``, a fitted posecom prior (units of y).
    X : ndarray, shape (n, 3)
        Points (m).
    h : float
        Difference step (m).

    Returns
    -------
    ndarray, shape (n, 3)
        d m / dx (units of y per m). At a kink of a piecewise-linear prior (a hull edge or
        vertex, the clip at |s| = w) it is the mean of the one-sided slopes.
    """
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    G = np.empty_like(X)
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        G[:, j] = (prior(X + e) - prior(X - e)) / (2.0 * h)
    return G


def se_kernel(A, B, sigma_f, length_scale):
    """k(A_a, B_b) = sigma_f^2 exp(-|A_a - B_b|^2 / (2 l^2)), shape (na, nb)."""
    K = cdist(A, B, "sqeuclidean")
    K *= -0.5 / length_scale ** 2
    np.exp(K, out=K)
    K *= sigma_f ** 2
    return K


def value_gradient_cov(A, B, sigma_f, length_scale):
    """cov(f(A_a), d f(B_b) / dx_j) = k D_j / l^2, D = A_a - B_b; shape (na, 3 nb).

    Column 3 b + j is component j at B_b. The transpose of ``value_gradient_cov(B, A)`` is
    cov(grad f(A), f(B)) (the sign flips with D), used by :meth:`DerivativeGP.predict_gradient`.
    """
    K = se_kernel(A, B, sigma_f, length_scale)
    D = A[:, None, :] - B[None, :, :]
    return (K[:, :, None] * D / length_scale ** 2).reshape(len(A), 3 * len(B))


def gradient_gradient_cov(A, B, sigma_f, length_scale):
    """cov(d f(A_a) / dx_i, d f(B_b) / dx_j) = k (delta_ij / l^2 - D_i D_j / l^4).

    Returns shape (3 na, 3 nb), rows 3 a + i, columns 3 b + j; D = A_a - B_b.
    """
    l2 = length_scale ** 2
    K = se_kernel(A, B, sigma_f, length_scale)
    D = A[:, None, :] - B[None, :, :]
    H = np.eye(3)[None, None] / l2 - D[:, :, :, None] * D[:, :, None, :] / (l2 * l2)
    H *= K[:, :, None, None]
    return H.transpose(0, 2, 1, 3).reshape(3 * len(A), 3 * len(B))


def _cholesky(K, noise, sf2):
    """Lower Cholesky factor of K + diag(noise), with posecom's jitter ladder (relative to
    sigma_f^2), so that without gradient rows the factor is the exact GPIS's."""
    for jitter in (0.0, *_JITTER):
        A = K.copy()
        A[np.diag_indices_from(A)] += noise + jitter * sf2
        try:
            return np.linalg.cholesky(A), jitter
        except np.linalg.LinAlgError:
            continue
    raise np.linalg.LinAlgError("kernel matrix not positive definite even with jitter")


class DerivativeGP:
    """Exact GP regression on value rows and gradient rows, at fixed hyperparameters.

    Parameters
    ----------
    sigma_f : float
        Signal std (units of y).
    length_scale : float
        l (m).
    sigma_n : float
        Noise std of a value row (units of y).
    sigma_g : float
        Noise std of each gradient component (units of y per m).
    prior : callable
        Fitted prior mean, ``prior(X) -> (n,)`` (e.g. the default model's ``prior_``).

    Attributes
    ----------
    alpha_ : ndarray, shape (nv + 3 ng,)
        (K + noise)^-1 r, value rows first.
    lml_ : float
        Log marginal likelihood of the residuals (R&W eq. 2.30).
    m_ : int
        Rows, nv + 3 ng.
    jitter_ : float
        The jitter the factorisation needed (relative to sigma_f^2).
    """

    def __init__(self, sigma_f, length_scale, sigma_n, sigma_g, prior):
        self.sigma_f_, self.length_scale_ = float(sigma_f), float(length_scale)
        self.sigma_n_, self.sigma_g_ = float(sigma_n), float(sigma_g)
        self.prior_ = prior

    def _kernel(self, Xv, Xg):
        """K of all rows, values then gradients, shape (nv + 3 ng, nv + 3 ng)."""
        sf, ell = self.sigma_f_, self.length_scale_
        Kvv = se_kernel(Xv, Xv, sf, ell)
        if len(Xg) == 0:
            return Kvv
        Kvg = value_gradient_cov(Xv, Xg, sf, ell)
        return np.block([[Kvv, Kvg], [Kvg.T, gradient_gradient_cov(Xg, Xg, sf, ell)]])

    def fit(self, Xv, yv, Xg=None, Gg=None):
        """Factorise K + noise on the rows and solve for alpha; returns self.

        Parameters
        ----------
        Xv : ndarray, shape (nv, 3)
            Value rows' points (m).
        yv : ndarray, shape (nv,)
            Observed values (0 surface, +1 outside, -1 inside).
        Xg : ndarray, shape (ng, 3), optional
            Gradient rows' points (m); none if omitted.
        Gg : ndarray, shape (ng, 3), optional
            Observed gradients at ``Xg`` (units of y per m).
        """
        Xv = np.asarray(Xv, dtype=np.float64).reshape(-1, 3)
        Xg = np.zeros((0, 3)) if Xg is None else np.asarray(Xg, dtype=np.float64).reshape(-1, 3)
        Gg = np.zeros((0, 3)) if Gg is None else np.asarray(Gg, dtype=np.float64).reshape(-1, 3)
        r = np.r_[np.asarray(yv, dtype=np.float64) - self.prior_(Xv),
                  (Gg - prior_gradient(self.prior_, Xg)).reshape(-1)]
        noise = np.r_[np.full(len(Xv), self.sigma_n_ ** 2), np.full(3 * len(Xg),
                                                                     self.sigma_g_ ** 2)]
        self.L_, self.jitter_ = _cholesky(self._kernel(Xv, Xg), noise, self.sigma_f_ ** 2)
        self.alpha_ = cho_solve((self.L_, True), r, check_finite=False)
        self.lml_ = float(-0.5 * r @ self.alpha_ - np.log(np.diag(self.L_)).sum()
                          - 0.5 * len(r) * np.log(2.0 * np.pi))
        self.Xv_, self.Xg_, self.m_ = Xv, Xg, len(r)
        return self

    def _cross(self, X):
        """cov(f(X), every row), shape (n, nv + 3 ng)."""
        sf, ell = self.sigma_f_, self.length_scale_
        Kv = se_kernel(X, self.Xv_, sf, ell)
        if len(self.Xg_) == 0:
            return Kv
        return np.hstack([Kv, value_gradient_cov(X, self.Xg_, sf, ell)])

    def predict(self, X, return_std=False):
        """Posterior mean and, optionally, std of f (no noise), as ``GPIS.predict``.

        Parameters
        ----------
        X : ndarray, shape (n, 3)
            Query points (m).
        return_std : bool

        Returns
        -------
        mean : ndarray, shape (n,)
        std : ndarray, shape (n,)
            Only with ``return_std``.
        """
        X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
        mean = np.empty(len(X))
        std = np.empty(len(X)) if return_std else None
        for start in range(0, len(X), CHUNK):
            block = slice(start, min(start + CHUNK, len(X)))
            Ks = self._cross(X[block])
            mean[block] = Ks @ self.alpha_ + self.prior_(X[block])
            if return_std:  # R&W Alg. 2.1: v = L \ k*, V[f*] = k** - v^T v
                V = solve_triangular(self.L_, Ks.T, lower=True, check_finite=False)
                var = self.sigma_f_ ** 2 - np.einsum("ij,ij->j", V, V)
                std[block] = np.sqrt(np.maximum(var, 0.0))
        return (mean, std) if return_std else mean

    def predict_gradient(self, X):
        """Gradient of the posterior mean, analytic (the prior's by differences).

        Parameters
        ----------
        X : ndarray, shape (n, 3)
            Query points (m).

        Returns
        -------
        ndarray, shape (n, 3)
            d mean / dx (units of y per m).
        """
        X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
        sf, ell = self.sigma_f_, self.length_scale_
        B = value_gradient_cov(self.Xv_, X, sf, ell).T  # cov(grad f(X), values), (3 n, nv)
        if len(self.Xg_):
            B = np.hstack([B, gradient_gradient_cov(X, self.Xg_, sf, ell)])
        return (B @ self.alpha_).reshape(len(X), 3) + prior_gradient(self.prior_, X)

    def predict_grid(self, axes):
        """Posterior mean on the grid of ``axes`` exactly, by the kernel's separability.

        As :meth:`posecom.gpis.model.GPIS.predict_grid` (:mod:`posecom.gpis.gridsum`): every
        column of the cross-covariance is a product of one factor per axis; a gradient
        column on axis j has the factor D_j / l^2 on that axis only. What
        :func:`posecom.gpis.surface.extract_isosurface` calls.

        Parameters
        ----------
        axes : sequence of three ndarray, shapes (nx,), (ny,), (nz,)
            Grid coordinates (m).

        Returns
        -------
        ndarray, shape (nx, ny, nz)
        """
        axes = check_axes(axes)
        ng = len(self.Xg_)
        centres = np.vstack([self.Xv_, np.repeat(self.Xg_, 3, axis=0)])
        on_axis = np.r_[np.full(len(self.Xv_), -1), np.tile(np.arange(3), ng)]
        scale = -0.5 / self.length_scale_ ** 2
        F = []
        for j, a in enumerate(axes):
            E = axis_factors(a, centres[:, j], scale)
            cols = on_axis == j
            E[:, cols] *= (a[:, None] - centres[None, cols, j]) / self.length_scale_ ** 2
            F.append(E)
        F[0] *= self.sigma_f_ ** 2 * self.alpha_[None, :]
        shape = tuple(a.size for a in axes)
        out = np.empty(shape)
        rows = max(1, int(BLOCK_BYTES // (8 * shape[2] * len(centres))))
        for start in range(0, shape[1], rows):
            stop = min(start + rows, shape[1])
            KR = (F[1][start:stop, None, :] * F[2][None, :, :]).reshape(-1, len(centres))
            out[:, start:stop, :] = (F[0] @ KR.T).reshape(shape[0], stop - start, shape[2])
        return out + self.prior_(grid_point_array(axes)).reshape(shape)


def _proportional_subsample(X, fraction, least):
    """Indices of round(len(X) fraction) rows of X (at least ``least``), posecom's choice."""
    if len(X) == 0:
        return np.zeros(0, dtype=int)
    if fraction >= 1.0:
        return np.arange(len(X))
    return subsample_rows(X, max(least, round(len(X) * fraction)))


def refit_hyperparameters(rows, prior, start, bounds, g, max_rows):
    """(sigma_f, l, sigma_n) maximising the derivative model's LML, sigma_g = sigma_n g.

    As the session's cold fit, the optimisation runs on a subsample of at most ``max_rows``
    rows (value rows and gradient points each in proportion, by
    :func:`posecom.gpis.model.subsample_rows`); L-BFGS-B on log parameters with a numerical
    gradient (no analytic one for the derivative model), from ``start``, within ``bounds``.

    Parameters
    ----------
    rows : tuple
        (Xv, yv, Xg, Gg) as :meth:`DerivativeGP.fit` takes them (Xg, Gg not None).
    prior : callable
    start : tuple of 3 float
        Starting (sigma_f, l (m), sigma_n), clipped into the bounds.
    bounds : sequence of 3 (low, high)
        The session's bounds (SI units).
    g : float
        Gradient scale (1/m): sigma_g = sigma_n g, the value noise over the distance 1/g.
    max_rows : int
        Largest nv + 3 ng the LML is evaluated on.

    Returns
    -------
    hyper : tuple of 3 float
    info : dict
        ``n_fev`` LML evaluations, ``rows_sub`` rows of the subsample.
    """
    Xv, yv, Xg, Gg = rows
    fraction = min(1.0, max_rows / (len(Xv) + 3 * len(Xg)))
    iv, ig = _proportional_subsample(Xv, fraction, 2), _proportional_subsample(Xg, fraction, 1)
    sub = (Xv[iv], yv[iv], Xg[ig], Gg[ig])
    log_bounds = np.log(np.asarray(bounds, dtype=np.float64))
    evaluations = [0]

    def negative_lml(theta):
        sf, ell, sn = np.exp(theta)
        evaluations[0] += 1
        try:
            return -DerivativeGP(sf, ell, sn, sn * g, prior).fit(*sub).lml_
        except np.linalg.LinAlgError:  # a step into an unfactorisable corner: reject it
            return 1e12

    theta0 = np.clip(np.log(start), log_bounds[:, 0], log_bounds[:, 1])
    result = minimize(negative_lml, theta0, method="L-BFGS-B", bounds=log_bounds,
                      options={"maxiter": 60})
    info = {"n_fev": evaluations[0], "rows_sub": len(iv) + 3 * len(ig)}
    return tuple(float(v) for v in np.exp(result.x)), info


# -- self-checks ---------------------------------------------------------------------------

#: Offset d (m) of the synthetic data, the session default.
CHECK_OFFSET = 0.005


def sphere_rows(rng, k, radius=0.03, centre=(0.05, 0.05, 0.04)):
    """Synthetic T of a sphere: k contacts with their +-d points, and the contacts' normals.

    Returns
    -------
    contacts, normals : ndarray, shape (k, 3)
        Points (m) and outward unit normals.
    X : ndarray, shape (3 k, 3)
        Contacts, then +d points (y = +1), then -d points (y = -1).
    y : ndarray, shape (3 k,)
    """
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p = np.asarray(centre) + radius * n
    X = np.vstack([p, p + CHECK_OFFSET * n, p - CHECK_OFFSET * n])
    return p, n, X, np.r_[np.zeros(k), np.ones(k), -np.ones(k)]


def check_mean_gradient(seed=2, prior=None, rtol=1e-5, atol=1e-4):
    """The analytic gradient of the posterior mean against central differences of ``predict``.

    A GP on value and gradient rows of a synthetic sphere, queried at 30 points off the
    prior's kinks. Returns the largest |difference| (units of y per m); raises
    AssertionError beyond ``atol + rtol |fd|``.
    """
    from posecom.gpis.prior import SphereMean

    rng = np.random.default_rng(seed)
    p, n, X, y = sphere_rows(rng, 40)
    prior = (SphereMean() if prior is None else prior).fit(X, y)
    model = DerivativeGP(0.8, 0.015, 0.02, 0.02 / CHECK_OFFSET, prior).fit(
        X[:80], y[:80], p[:20], n[:20] / CHECK_OFFSET)
    Q = rng.uniform(0.01, 0.09, (30, 3))
    if hasattr(prior, "signed_distance"):  # differences across the clip at |s| = w: skip
        Q = Q[np.abs(np.abs(prior.signed_distance(Q)) - prior.width) > 1e-4]
    h = 1e-6
    fd = np.column_stack([(model.predict(Q + h * e) - model.predict(Q - h * e)) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(model.predict_gradient(Q), fd, rtol=rtol, atol=atol)
    return float(np.abs(model.predict_gradient(Q) - fd).max())


def check_equals_gpis(seed=3, atol=1e-8):
    """Without gradient rows, mean, std, grid mean and LML equal posecom's exact GPIS.

    Both at the same hyperparameters and hull prior (with the table) on a synthetic sphere's
    T, at 2000 random points and on a 4 mm grid. Returns the largest |difference| of mean and
    std (units of y); raises AssertionError beyond ``atol``.
    """
    from posecom.gpis.model import GPIS
    from posecom.gpis.prior import HullMean

    rng = np.random.default_rng(seed)
    _, _, X, y = sphere_rows(rng, 80)
    ref = GPIS(optimize=False, prior=HullMean(table=0.0)).fit(X, y, warm_start=(0.9, 0.012,
                                                                              0.03))
    model = DerivativeGP(ref.sigma_f_, ref.length_scale_, ref.sigma_n_, 1.0,
                         ref.prior_).fit(X, y)
    Q = rng.uniform(0.0, 0.1, (2000, 3))
    m0, s0 = ref.predict(Q, return_std=True)
    m1, s1 = model.predict(Q, return_std=True)
    axes = [np.arange(0.0, 0.1, 0.004)] * 3
    worst = max(np.abs(m1 - m0).max(), np.abs(s1 - s0).max(),
                np.abs(model.predict_grid(axes) - ref.predict_grid(axes)).max())
    assert worst <= atol, f"derivative GP without gradient rows != GPIS: {worst:.3g} > {atol}"
    lml = ref.log_marginal_likelihood_value_
    assert abs(model.lml_ - lml) <= 1e-9 * abs(lml), f"LML {model.lml_} != GPIS's {lml}"
    return float(worst)


def check_grid_equals_predict(seed=4, atol=1e-10):
    """With gradient rows, ``predict_grid`` equals ``predict`` on the grid's points.

    Returns the largest |difference| (units of y); raises AssertionError beyond ``atol``.
    """
    from posecom.gpis.prior import HullMean

    rng = np.random.default_rng(seed)
    p, n, X, y = sphere_rows(rng, 60)
    prior = HullMean(table=0.0).fit(X, y)
    model = DerivativeGP(0.7, 0.012, 0.05, 0.05 / CHECK_OFFSET, prior).fit(
        X[:120], y[:120], p, n / CHECK_OFFSET)
    axes = [np.arange(0.0, 0.1, 0.004), np.arange(0.01, 0.09, 0.005), np.arange(0.0, 0.08, 0.004)]
    grid = model.predict_grid(axes).reshape(-1)
    worst = float(np.abs(grid - model.predict(grid_point_array(axes))).max())
    assert worst <= atol, f"predict_grid != predict: {worst:.3g} > {atol}"
    return worst
