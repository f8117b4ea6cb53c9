"""The GPIS estimator of the paper's section 3.3: a zero-mean Gaussian process on R^3.

The kernel is the squared exponential with white noise (paper eq. 2),

    k(x, x') = sigma_f^2 exp(-|x - x'|^2 / (2 l^2)) + sigma_n^2 delta(x, x'),

and the three hyperparameters maximise the log marginal likelihood (Rasmussen & Williams,
*Gaussian Processes for Machine Learning*, 2006, "R&W" below: Alg. 2.1 and eqs. 5.8-5.9) with its
analytic gradient, by L-BFGS-B in log space within bounds. The class follows the scikit-learn
estimator conventions: ``fit`` returns ``self``, the fitted state ends in ``_``.

Written by hand for speed (DESIGN.md): the squared distances are computed once per fit; each
likelihood evaluation is one Cholesky factorisation, one inverse from the factor (LAPACK
``potri``) and a few element-wise passes, the traces of eq. 5.9 being element-wise sums.
"""

import contextlib

import numpy as np
from scipy.linalg import lapack, solve_triangular
from scipy.optimize import minimize
from scipy.spatial.distance import cdist, pdist, squareform

from posecom.errors import PosecomError
from posecom.validation import check_array, check_points

try:  # optional (a scikit-learn dependency): pins BLAS to one thread during the fit
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    threadpool_limits = None

#: Default bounds (SI units) of (sigma_f, length_scale, sigma_n); see :class:`GPIS`.
DEFAULT_BOUNDS = ((0.05, 10.0), (0.003, 0.2), (1e-3, 1.0))

_CHUNK = 4096  # query rows per block in predict, bounds memory to ~ _CHUNK * m floats
_LOG_2PI = np.log(2.0 * np.pi)
_JITTER = (1e-10, 1e-8, 1e-6)  # relative to sigma_f^2, tried when K is not positive definite
_LBFGS_OPTIONS = {"maxiter": 200, "ftol": 1e-10}
_GTOL_PER_POINT = 1e-5  # stop when |projected dLML/dtheta| < 1e-5 m
_FIRST_STEP = 0.01  # largest first step of L-BFGS-B in log-hyperparameter space
_NOISE = 1e-10  # relative rounding level of the LML, below which changes are not progress
_MAX_STALL = 3  # evaluations without progress before a start is stopped
_PARAM_NAMES = ("sigma_f", "length_scale", "sigma_n", "optimize", "bounds", "n_restarts",
                "random_state")


def _one_blas_thread():
    """Context in which BLAS/LAPACK run on one thread, if threadpoolctl is installed.

    The fit's LAPACK calls are O(m^3) on m <= a few thousand: OpenBLAS's threads gain little
    there (potri does not scale) and, when another process holds a core, slow small
    factorisations down by 10-20x.
    """
    if threadpool_limits is None:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


class _Stalled(Exception):
    """Stops an L-BFGS-B start that no longer makes progress (raised in its objective)."""


class NotFittedError(PosecomError, AttributeError):
    """A :class:`GPIS` was used before ``fit``."""


class _Likelihood:
    """LML of one training set X (m, 3), y (m,), with (m, m) buffers reused between calls."""

    def __init__(self, X, y):
        self.y = y
        self.D2 = squareform(pdist(X, "sqeuclidean"))  # (m, m), once per fit
        # potri leaves K^-1 in the upper triangle of the C-ordered buffer K only (the lower one
        # of its Fortran-ordered transpose). For symmetric A and S with zero diagonal,
        # sum(A * S) = sum(A * 2 triu(S)), so the weight 2 triu(D2) reads just that triangle.
        self.WD2 = np.triu(self.D2, 1)
        self.WD2 *= 2.0
        self.E = np.empty_like(self.D2)
        self.K = np.empty_like(self.D2)

    def _factor(self, theta):
        """Cholesky of K(theta) in place; return (sf2, l2, sn2, factor view) or None."""
        sf2, l2, sn2 = np.exp(2.0 * np.asarray(theta, dtype=np.float64))
        np.multiply(self.D2, -0.5 / l2, out=self.E)
        np.exp(self.E, out=self.E)
        diag = np.einsum("ii->i", self.K)  # writable view of the diagonal
        for jitter in (0.0, *_JITTER):
            np.multiply(self.E, sf2, out=self.K)
            diag += sn2 + jitter * sf2
            # R&W Alg. 2.1, line 2: L = cholesky(K + sigma_n^2 I); K.T is Fortran-ordered, so
            # LAPACK works in place and leaves L^T in the upper triangle of self.K.
            c, info = lapack.dpotrf(self.K.T, lower=1, overwrite_a=1, clean=0)
            if info == 0:
                return sf2, l2, sn2 + jitter * sf2, c
        return None

    def _lml(self, alpha):
        # R&W Alg. 2.1, line 7 (eq. 5.8): -y^T alpha / 2 - sum(log diag L) - m/2 log(2 pi)
        m = self.y.shape[0]
        return float(-0.5 * self.y @ alpha - np.log(np.diagonal(self.K)).sum()
                     - 0.5 * m * _LOG_2PI)

    def __call__(self, theta, eval_gradient=False):
        """LML at log-hyperparameters ``theta`` (and its gradient w.r.t. ``theta``)."""
        fac = self._factor(theta)
        if fac is None:  # not positive definite even with jitter: let the optimizer back off
            return (-np.inf, np.zeros(3)) if eval_gradient else -np.inf
        sf2, l2, sn2, c = fac
        # R&W Alg. 2.1, line 3: alpha = L^T \ (L \ y)
        alpha, _ = lapack.dpotrs(c, self.y, lower=1)
        lml = self._lml(alpha)
        if not eval_gradient:
            return lml
        # R&W eq. 5.9: dLML/dtheta_j = tr((alpha alpha^T - K^-1) dK/dtheta_j) / 2, with
        # dK/dlog sf = 2 sf2 E, dK/dlog l = sf2 E * D2 / l2, dK/dlog sn = 2 sn2 I, E the
        # exponential. As sf2 E = K - sn2 I, the first needs no matrix work:
        # sf2 alpha^T E alpha = y^T alpha - sn2 alpha^T alpha, sf2 tr(K^-1 E) = m - sn2 tr(K^-1).
        lapack.dpotri(c, lower=1, overwrite_c=1)  # upper triangle of self.K is now K^-1
        tr_kinv = np.trace(self.K)
        S = np.multiply(self.E, self.WD2, out=self.E)  # 2 triu(E * D2)
        tr_s = np.einsum("ij,ij->", self.K, S)  # tr(K^-1 (E * D2)), no BLAS threads
        a_s_a = alpha @ np.einsum("ij,j->i", S, alpha)  # alpha^T (E * D2) alpha
        ya, aa = self.y @ alpha, alpha @ alpha
        m = self.y.shape[0]
        grad = np.array([
            ya - m - sn2 * (aa - tr_kinv),
            0.5 * sf2 / l2 * (a_s_a - tr_s),
            sn2 * (aa - tr_kinv),
        ])
        return lml, grad

    def fitted_state(self, theta):
        """Return (L, alpha, lml) at ``theta``: lower Cholesky factor (m, m), (m,), float."""
        fac = self._factor(theta)
        if fac is None:
            raise PosecomError("Expected a positive definite kernel matrix; widen the sigma_n "
                               "bounds or remove duplicate training points")
        c = fac[3]
        alpha, _ = lapack.dpotrs(c, self.y, lower=1)
        L = np.triu(self.K).T  # lower factor, Fortran-ordered as LAPACK likes it
        return L, alpha, self._lml(alpha)


class GPIS:
    """Gaussian process implicit surface: zero-mean GP with a squared-exponential kernel.

    Parameters
    ----------
    sigma_f : float, default=1.0
        Signal standard deviation (units of y); the initial guess when ``optimize``.
    length_scale : float, default=0.03
        Length scale l (m); the initial guess when ``optimize``.
    sigma_n : float, default=0.01
        Noise standard deviation (units of y); the initial guess when ``optimize``.
    optimize : bool, default=True
        Maximise the log marginal likelihood over the three hyperparameters; if False, use
        them as given.
    bounds : sequence of 3 (low, high) pairs, default=None
        Bounds of (sigma_f, length_scale, sigma_n), positive, in their own units. ``None``
        means ``DEFAULT_BOUNDS`` = sigma_f in [0.05, 10], l in [0.003, 0.2] m, sigma_n in
        [1e-3, 1], chosen for an object of ~0.1 m in a ~0.1 m region with y in {-1, 0, +1}:
        l spans a few mm (finer than the generated-point offset d) to twice the region, and
        sigma_n >= 1e-3 keeps cond(K) <= 1 + m sigma_f^2 / sigma_n^2 ~ 1e11 at m = 1000, so
        the Cholesky factorisation never fails. An initial guess outside is clipped into them.
    n_restarts : int, default=3
        Extra optimizer starts drawn log-uniformly within the bounds (cold fits only).
    random_state : int, numpy.random.Generator or None, default=0
        Seed of ``np.random.default_rng`` for the restarts.

    Attributes
    ----------
    X_train_ : ndarray of shape (m, 3)
    y_train_ : ndarray of shape (m,)
    sigma_f_, length_scale_, sigma_n_ : float
        Fitted hyperparameters.
    theta_ : ndarray of shape (3,)
        ``log([sigma_f_, length_scale_, sigma_n_])``.
    log_marginal_likelihood_value_ : float
        LML at ``theta_``.
    L_ : ndarray of shape (m, m)
        Lower Cholesky factor of K = K_f + sigma_n^2 I.
    alpha_ : ndarray of shape (m,)
        K^-1 y.
    n_iter_, n_fev_ : int
        L-BFGS-B iterations and LML evaluations, summed over all starts (0 if not optimized).
    """

    def __init__(self, sigma_f=1.0, length_scale=0.03, sigma_n=0.01, optimize=True, bounds=None,
                 n_restarts=3, random_state=0):
        self.sigma_f = sigma_f
        self.length_scale = length_scale
        self.sigma_n = sigma_n
        self.optimize = optimize
        self.bounds = bounds
        self.n_restarts = n_restarts
        self.random_state = random_state

    def get_params(self, deep=True):
        """Return the constructor parameters as a dict (scikit-learn convention)."""
        return {name: getattr(self, name) for name in _PARAM_NAMES}

    def set_params(self, **params):
        """Set constructor parameters; return self."""
        for name, value in params.items():
            if name not in _PARAM_NAMES:
                raise ValueError(f"Expected a parameter among {_PARAM_NAMES}, got {name!r}")
            setattr(self, name, value)
        return self

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"GPIS({args})"

    # -- validation -------------------------------------------------------------------------

    def _log_bounds(self):
        b = DEFAULT_BOUNDS if self.bounds is None else self.bounds
        b = check_array(b, (3, 2), "bounds")
        if np.any(b <= 0):
            raise ValueError(f"Expected positive bounds, got {b.tolist()}")
        if np.any(b[:, 0] > b[:, 1]):
            raise ValueError(f"Expected bounds as (low, high) with low <= high, got {b.tolist()}")
        return np.log(b)

    @staticmethod
    def _log_hyper(values, name):
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"Expected {name} as 3 positive finite numbers (sigma_f, "
                             f"length_scale, sigma_n), got {values!r}")
        return np.log(v)

    def _check_fitted(self):
        if not hasattr(self, "alpha_"):
            raise NotFittedError("Expected a fitted GPIS; call fit(X, y) before using it")

    # -- fitting ----------------------------------------------------------------------------

    def fit(self, X, y, warm_start=None):
        """Fit the GP to the training set, optimizing the hyperparameters if ``optimize``.

        Parameters
        ----------
        X : array-like of shape (m, 3)
            Training points, m >= 2.
        y : array-like of shape (m,)
            Targets (0 on the surface, +1 outside, -1 inside in the paper).
        warm_start : GPIS or tuple of 3 floats, optional
            A previous fitted GPIS, or (sigma_f, length_scale, sigma_n): the optimizer starts
            there and does no restarts. With ``optimize=False`` these values are used as they
            are.

        Returns
        -------
        self : GPIS

        Notes
        -----
        Each LML evaluation costs one Cholesky and one ``potri`` (about 30 ms at m = 1000 on
        one core); the fit holds four (m, m) float64 buffers (32 MB at m = 1000).
        """
        X = check_points(X, "X")
        y = check_array(y, (None,), "y")
        if X.shape[0] < 2:
            raise ValueError(f"Expected at least 2 training points, got {X.shape[0]}")
        if y.shape[0] != X.shape[0]:
            raise ValueError(f"Expected y of length {X.shape[0]} (one value per row of X), "
                             f"got {y.shape[0]}")
        if isinstance(warm_start, GPIS):
            warm_start._check_fitted()
            warm_start = (warm_start.sigma_f_, warm_start.length_scale_, warm_start.sigma_n_)
        if warm_start is None:
            theta0 = self._log_hyper((self.sigma_f, self.length_scale, self.sigma_n),
                                     "(sigma_f, length_scale, sigma_n)")
        else:
            theta0 = self._log_hyper(warm_start, "warm_start")
        if not isinstance(self.n_restarts, int | np.integer) or self.n_restarts < 0:
            raise ValueError(f"Expected n_restarts as an integer >= 0, got {self.n_restarts!r}")

        X = X.copy()
        y = y.copy()
        self.n_iter_ = self.n_fev_ = 0
        with _one_blas_thread():
            lik = _Likelihood(X, y)
            if self.optimize:
                log_bounds = self._log_bounds()
                starts = [np.clip(theta0, log_bounds[:, 0], log_bounds[:, 1])]
                if warm_start is None and self.n_restarts > 0:
                    rng = np.random.default_rng(self.random_state)
                    starts += list(rng.uniform(log_bounds[:, 0], log_bounds[:, 1],
                                               size=(self.n_restarts, 3)))
                theta = self._optimize(lik, starts, log_bounds)
            else:
                theta = theta0
            self.L_, self.alpha_, self.log_marginal_likelihood_value_ = lik.fitted_state(theta)
        self.X_train_, self.y_train_ = X, y
        self.theta_ = np.asarray(theta, dtype=np.float64).copy()
        self.sigma_f_, self.length_scale_, self.sigma_n_ = (float(v) for v in np.exp(theta))
        return self

    def _optimize(self, lik, starts, log_bounds):
        """Run L-BFGS-B (minimising -LML) from each start; return the best theta."""
        m = lik.y.shape[0]
        best_theta, best_lml = starts[0], -np.inf
        for theta0 in starts:
            theta0 = np.asarray(theta0, dtype=np.float64)
            lml0, grad0 = lik(theta0, eval_gradient=True)
            self.n_fev_ += 1
            # L-BFGS-B's first trial point is x0 - g projected on the box: scale -LML so that
            # this step is at most _FIRST_STEP in log space (later steps use the curvature).
            free = ~(((theta0 <= log_bounds[:, 0]) & (grad0 < 0))
                     | ((theta0 >= log_bounds[:, 1]) & (grad0 > 0)))
            scale = max(1.0, np.max(np.abs(grad0) * free) / _FIRST_STEP)
            run = {"cache": (theta0.copy(), lml0, grad0), "best": (lml0, theta0), "stall": 0}

            def objective(theta, run=run, scale=scale):
                cached = run.pop("cache", None)
                if cached is not None and np.array_equal(cached[0], theta):
                    lml, grad = cached[1:]
                else:
                    self.n_fev_ += 1
                    lml, grad = lik(theta, eval_gradient=True)
                    # Near the optimum, rounding in log|K| (cond(K) up to ~1e11) makes the
                    # line search fail again and again: stop after _MAX_STALL evaluations
                    # within that noise of the best LML (a real backtrack is not counted).
                    best = run["best"][0]
                    if lml > best:
                        run["best"] = (lml, theta.copy())
                    if not np.isfinite(best) or lml > best + _NOISE * abs(best):
                        run["stall"] = 0
                    elif lml >= best - _NOISE * abs(best):
                        run["stall"] += 1
                    if run["stall"] >= _MAX_STALL:
                        raise _Stalled
                return -lml / scale, -grad / scale

            def count(_xk):
                self.n_iter_ += 1

            options = dict(_LBFGS_OPTIONS, gtol=_GTOL_PER_POINT * m / scale)
            with contextlib.suppress(_Stalled):
                minimize(objective, theta0, jac=True, method="L-BFGS-B", bounds=log_bounds,
                         options=options, callback=count)
            lml, theta = run["best"]
            if np.isfinite(lml) and lml > best_lml:
                best_theta, best_lml = theta, lml
        return best_theta

    def log_marginal_likelihood(self, theta=None, eval_gradient=False):
        """Log marginal likelihood of the training data (R&W eq. 5.8).

        Parameters
        ----------
        theta : array-like of shape (3,), optional
            (log sigma_f, log length_scale, log sigma_n). ``None`` returns the value at the
            fitted hyperparameters.
        eval_gradient : bool, default=False
            Also return the gradient w.r.t. ``theta`` (R&W eq. 5.9); needs ``theta``.

        Returns
        -------
        lml : float
            ``-inf`` if K is not positive definite even with jitter.
        grad : ndarray of shape (3,)
            Only if ``eval_gradient``.
        """
        self._check_fitted()
        if theta is None:
            if eval_gradient:
                raise ValueError("Expected theta when eval_gradient=True, got None")
            return self.log_marginal_likelihood_value_
        theta = check_array(theta, (3,), "theta")
        with _one_blas_thread():
            return _Likelihood(self.X_train_, self.y_train_)(theta, eval_gradient=eval_gradient)

    # -- prediction -------------------------------------------------------------------------

    def predict(self, X, return_std=False):
        """Posterior mean (paper eq. 3) and, optionally, standard deviation (eq. 4).

        The standard deviation is that of the latent function f, sqrt(k** - k*^T K^-1 k*),
        without the observation noise sigma_n^2 (scikit-learn's with a ``WhiteKernel`` includes
        it). Queries are processed in blocks of 4096 rows; the variance is clipped at 0.

        Parameters
        ----------
        X : array-like of shape (n, 3)
            Query points.
        return_std : bool, default=False
            Also return the posterior standard deviation.

        Returns
        -------
        mean : ndarray of shape (n,)
        std : ndarray of shape (n,)
            Only if ``return_std``.
        """
        self._check_fitted()
        X = check_points(X, "X")
        sf2 = self.sigma_f_ ** 2
        scale = -0.5 / self.length_scale_ ** 2
        n = X.shape[0]
        mean = np.empty(n)
        std = np.empty(n) if return_std else None
        for start in range(0, n, _CHUNK):
            block = slice(start, min(start + _CHUNK, n))
            Ks = cdist(X[block], self.X_train_, "sqeuclidean")  # (b, m)
            Ks *= scale
            np.exp(Ks, out=Ks)
            Ks *= sf2
            mean[block] = Ks @ self.alpha_
            if return_std:
                # R&W Alg. 2.1, lines 5-6: v = L \ k*, V[f*] = k** - v^T v
                V = solve_triangular(self.L_, Ks.T, lower=True, check_finite=False,
                                     overwrite_b=True)
                var = sf2 - np.einsum("ij,ij->j", V, V)
                std[block] = np.sqrt(np.maximum(var, 0.0))
        return (mean, std) if return_std else mean
