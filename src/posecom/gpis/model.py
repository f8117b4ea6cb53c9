"""The GPIS estimator of the paper's section 3.3: a zero-mean Gaussian process on R^3.

The kernel is the squared exponential with white noise (paper eq. 2),

    k(x, x') = sigma_f^2 exp(-|x - x'|^2 / (2 l^2)) + sigma_n^2 delta(x, x'),

and the three hyperparameters maximise the log marginal likelihood (Rasmussen & Williams,
*Gaussian Processes for Machine Learning*, 2006, "R&W" below: Alg. 2.1 and eqs. 5.8-5.9) in log
space within bounds, by projected Newton ascent with the analytic Hessian (or scipy's L-BFGS-B
with the analytic gradient); see :mod:`posecom.gpis.likelihood` and
:mod:`posecom.gpis.optimize`. The class follows the scikit-learn estimator conventions: ``fit``
returns ``self``, the fitted state ends in ``_``.
"""

import warnings

import numpy as np
from scipy.linalg import solve_triangular
from scipy.spatial.distance import cdist
from threadpoolctl import threadpool_limits

from posecom.errors import PosecomError, PosecomWarning
from posecom.gpis.gridsum import check_axes, grid_kernel_sum, grid_prior
from posecom.gpis.likelihood import LogMarginalLikelihood, cholesky_state
from posecom.gpis.optimize import maximize_lbfgsb, maximize_newton, round_trip
from posecom.gpis.prior import make_prior
from posecom.validation import check_array, check_points

#: Default bounds (SI units) of (sigma_f, length_scale, sigma_n); see :class:`GPIS`.
DEFAULT_BOUNDS = ((0.05, 10.0), (0.003, 0.2), (1e-3, 1.0))

#: A fit warns when X spans more than this many of the largest length scale allowed (a
#: tabletop object spans 1-3 of the default bounds' 0.2 m; millimetres read as metres, 500).
MAX_SPAN_LENGTH_SCALES = 100

#: The hyperparameter optimizers of :class:`GPIS`, by name.
OPTIMIZERS = {"newton": maximize_newton, "L-BFGS-B": maximize_lbfgsb}

_CHUNK = 4096  # query rows per block in predict, bounds memory to ~ _CHUNK * m floats (1.5x
# that with a float32 factor: a float32 copy of each block)
#: The precisions of :class:`GPIS`'s factorisation of all rows.
PRECISIONS = ("double", "single")

_PARAM_NAMES = ("sigma_f", "length_scale", "sigma_n", "optimize", "bounds", "n_restarts",
                "random_state", "optimizer", "prior", "restart_subsample", "fit_subsample")


def _one_blas_thread():
    """Context in which BLAS/LAPACK run on one thread.

    The fit's LAPACK calls are O(m^3) on m <= a few thousand: OpenBLAS's threads gain little
    there (potri does not scale) and, when another process holds a core, slow small
    factorisations down by 10-20x.
    """
    return threadpool_limits(limits=1, user_api="blas")


def hyperparameter_estimator(model):
    """The exact GPIS whose hyperparameter fit ``model`` shares (a scalable model's: its
    parameters of the same names, on the residuals of its own prior, hence ``prior="zero"``)."""
    return GPIS(**{name: getattr(model, name) for name in _PARAM_NAMES if name != "prior"},
                prior="zero")


class NotFittedError(PosecomError, AttributeError):
    """A :class:`GPIS` was used before ``fit``."""


def subsample_rows(X, k):
    """``k`` rows of ``X`` evenly spaced in lexicographic order (by x, then y, then z).

    The choice depends on the set of points, not on the order of the rows, so a fit on the
    subsample is a function of the training set alone.
    """
    order = np.lexsort(np.asarray(X).T[::-1])
    return order[np.linspace(0, len(X) - 1, int(k)).round().astype(int)]


def _over(m, k):
    """Whether ``m`` rows exceed a subsample size ``k`` (None: no subsampling)."""
    return k is not None and m > k


class Params:
    """Constructor parameters, scikit-learn's way: ``get_params``, ``set_params``, the repr.

    A subclass lists its parameter names in ``_param_names``; ``__init__`` stores each as is.
    """

    _param_names = ()

    def get_params(self, deep=True):
        """Return the constructor parameters as a dict (scikit-learn convention)."""
        return {name: getattr(self, name) for name in self._param_names}

    def set_params(self, **params):
        """Set constructor parameters; return self."""
        for name, value in params.items():
            if name not in self._param_names:
                raise ValueError(f"Expected a parameter among {self._param_names}, got "
                                 f"{name!r}")
            setattr(self, name, value)
        return self

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


class GPIS(Params):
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
    optimizer : {"newton", "L-BFGS-B"}, default="newton"
        ``"newton"``: projected Newton ascent with the analytic Hessian
        (:func:`posecom.gpis.optimize.maximize_newton`), 2-3 likelihood evaluations from a warm
        start; ``"L-BFGS-B"``: scipy's, with the analytic gradient, as scikit-learn does.
    prior : {"zero", "sphere", "ellipsoid", "hull", "sections"} or prior object, default="zero"
        Prior mean m(x) (:mod:`posecom.gpis.prior`, ``PRIORS``): ``"zero"`` is the paper's;
        the others a clipped signed distance to a shape fitted to the y = 0 points. The GP is
        fitted to y - m(X) and ``predict`` adds m back; the std does not depend on it.
    restart_subsample : int, optional
        Cold fits with restarts on more points than this run every start on a subsample of
        this many rows (evenly spaced in lexicographic order of X, so it does not depend on the
        order of the rows), then one local optimisation from the best of them on all rows (or
        on ``fit_subsample`` rows). ``None``: every start on all rows.
    fit_subsample : int, optional
        Fits on more rows than this optimise the hyperparameters (from the warm start, or the
        best restart) on a subsample of this many rows (chosen as above), then factorise all
        rows once at that optimum: the cost of a fit is then one Cholesky of the full K, not
        one per optimiser step. ``None``: the optimisation runs on all rows.
    precision : {"double", "single"}, default="double"
        Precision of the factorisation of all rows at fixed hyperparameters (after an
        optimisation on ``fit_subsample`` rows, or with ``optimize=False``): ``"single"``
        factorises K in float32, twice as fast, with the mean and std within about
        cond(K) 6e-8 of double's (:func:`posecom.gpis.likelihood.cholesky_state`); double if
        K is not positive definite in float32 or the solve's residual is above
        ``SINGLE_RESIDUAL``. The optimisation itself, on all rows or a subsample, is always
        double.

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
        Lower Cholesky factor of K = K_f + sigma_n^2 I (float32 if factorised in single
        precision).
    alpha_ : ndarray of shape (m,)
        K^-1 y.
    prior_ : prior object
        The fitted prior mean.
    n_iter_, n_fev_, n_hev_ : int
        Optimizer iterations, LML evaluations (Cholesky factorisations) and Hessian
        evaluations, summed over all starts (0 if not optimized).
    """

    _param_names = (*_PARAM_NAMES, "precision")

    def __init__(self, sigma_f=1.0, length_scale=0.03, sigma_n=0.01, optimize=True, bounds=None,
                 n_restarts=3, random_state=0, optimizer="newton", prior="zero",
                 restart_subsample=None, fit_subsample=None, precision="double"):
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
        self.precision = precision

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
        At m = 1000 on one core an LML value costs about 12 ms (one Cholesky), with its
        gradient 33 ms (one ``potri`` more), with its Hessian 75 ms (one matrix product more);
        the fit holds five (m, m) float64 buffers (40 MB at m = 1000).
        """
        X, y, theta0 = self._check_fit(X, y, warm_start)
        X = X.copy()
        y = y.copy()
        prior = make_prior(self.prior).fit(X, y)
        r = y - prior(X)  # the GP models the residual (the prior evaluated once)
        with _one_blas_thread():
            if self.optimize and not _over(len(X), self.fit_subsample):
                lik = LogMarginalLikelihood(X, r)  # the optimiser's, on all rows
                theta = self._optimised_theta(X, r, theta0, warm_start is not None, lik)
                state = lik.fitted_state(theta)
            else:  # all rows are factorised once, at the optimum of a subsample (or as given)
                theta = self._optimised_theta(X, r, theta0, warm_start is not None)
                state = cholesky_state(X, r, theta, single=self.precision == "single")
            self.L_, self.alpha_, self.log_marginal_likelihood_value_ = state
        self.X_train_, self.y_train_, self.prior_ = X, y, prior
        self.theta_ = np.asarray(theta, dtype=np.float64).copy()
        self.sigma_f_, self.length_scale_, self.sigma_n_ = (float(v) for v in np.exp(theta))
        return self

    def _check_fit(self, X, y, warm_start):
        """(X, y, theta0) of ``fit``'s arguments, checked; ``theta0`` the start in log space."""
        X = check_points(X, "X")
        y = check_array(y, (None,), "y")
        if X.shape[0] < 2:
            raise ValueError(f"Expected at least 2 training points, got {X.shape[0]}")
        if y.shape[0] != X.shape[0]:
            raise ValueError(f"Expected y of length {X.shape[0]} (one value per row of X), "
                             f"got {y.shape[0]}")
        self._warn_span(X)
        if hasattr(warm_start, "sigma_f_") or isinstance(warm_start, GPIS):
            warm_start._check_fitted()
            warm_start = (warm_start.sigma_f_, warm_start.length_scale_, warm_start.sigma_n_)
        if warm_start is None:
            theta0 = self._log_hyper((self.sigma_f, self.length_scale, self.sigma_n),
                                     "(sigma_f, length_scale, sigma_n)")
        else:
            theta0 = self._log_hyper(warm_start, "warm_start")
        if not isinstance(self.n_restarts, int | np.integer) or self.n_restarts < 0:
            raise ValueError(f"Expected n_restarts as an integer >= 0, got {self.n_restarts!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"Expected precision among {PRECISIONS}, got {self.precision!r}")
        if self.optimize and self.optimizer not in OPTIMIZERS:
            raise ValueError(f"Expected optimizer among {sorted(OPTIMIZERS)}, "
                             f"got {self.optimizer!r}")
        return X, y, theta0

    def _warn_span(self, X):
        """A warning when X spans more than :data:`MAX_SPAN_LENGTH_SCALES` of the largest
        length scale the bounds allow: coordinates in millimetres, most likely (the fit would
        sit at its bound and the mean be the prior's nearly everywhere)."""
        l_max = (float(np.exp(self._log_bounds()[1, 1])) if self.optimize
                 else float(self.length_scale))
        span = float(np.ptp(X, axis=0).max())
        if span > MAX_SPAN_LENGTH_SCALES * l_max:
            warnings.warn(f"X spans {span:.3g} m, {span / l_max:.0f} times the largest length "
                          f"scale {l_max:g} m: are the coordinates in millimetres? posecom "
                          f"works in metres", PosecomWarning, stacklevel=4)

    def _optimised_theta(self, X, r, theta0, warm, lik=None):
        """The log-hyperparameters of a fit on residuals ``r`` from ``theta0``: the best
        optimum over the starts (one if ``warm``), on the ``fit_subsample`` rows or on all of
        them (``lik``, built if None); ``theta0`` itself if not ``optimize``.

        Sets ``n_iter_``, ``n_fev_`` and ``n_hev_``.
        """
        self.n_iter_ = self.n_fev_ = self.n_hev_ = 0
        if not self.optimize:
            return theta0
        log_bounds = self._log_bounds()
        starts = [np.clip(theta0, log_bounds[:, 0], log_bounds[:, 1])]
        if not warm and self.n_restarts > 0:
            rng = np.random.default_rng(self.random_state)
            starts += list(rng.uniform(log_bounds[:, 0], log_bounds[:, 1],
                                       size=(self.n_restarts, 3)))
            starts = self._subsample_starts(X, r, starts, log_bounds)
        if _over(len(X), self.fit_subsample):
            rows = subsample_rows(X, self.fit_subsample)
            lik = LogMarginalLikelihood(X[rows], r[rows])
        elif lik is None:
            lik = LogMarginalLikelihood(X, r)
        return round_trip(self._best_of(lik, starts, log_bounds))

    def _subsample_starts(self, X, r, starts, log_bounds):
        """The starts of the full fit: all of them, or the best of them on a subsample
        (``restart_subsample``)."""
        if not _over(len(X), self.restart_subsample):
            return starts
        rows = subsample_rows(X, self.restart_subsample)
        return [self._best_of(LogMarginalLikelihood(X[rows], r[rows]), starts, log_bounds)]

    def _best_of(self, lik, starts, log_bounds):
        """Maximise from each start with ``self.optimizer``; return the best theta."""
        maximize = OPTIMIZERS[self.optimizer]
        best_theta, best_lml = starts[0], -np.inf
        for theta0 in starts:
            theta, lml, counts = maximize(lik, theta0, log_bounds)
            self.n_iter_ += counts["n_iter"]
            self.n_fev_ += counts["n_fev"]
            self.n_hev_ += counts["n_hev"]
            if np.isfinite(lml) and lml > best_lml:
                best_theta, best_lml = theta, lml
        return best_theta

    def summary(self):
        """One line saying what the fitted model is (for the command line's report)."""
        self._check_fitted()
        return f"exact GPIS on {len(self.X_train_):,} rows"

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
            lik = LogMarginalLikelihood(self.X_train_, self.y_train_ - self.prior_(self.X_train_))
            return lik(theta, eval_gradient=eval_gradient)

    # -- prediction -------------------------------------------------------------------------

    def mean_cutoff(self, atol):
        """Distance (m) beyond which the data move the posterior mean by less than ``atol``.

        Each term of k*^T alpha is at most sigma_f^2 exp(-r^2 / 2 l^2) |alpha_i| at a
        distance >= r from every training point, so the sum is below ``atol`` beyond
        r = l sqrt(2 ln(sigma_f^2 sum|alpha| / atol)); there the mean is the prior's.
        """
        self._check_fitted()
        total = self.sigma_f_ ** 2 * float(np.abs(self.alpha_).sum())
        if not total > atol:
            return 0.0
        return self.length_scale_ * float(np.sqrt(2.0 * np.log(total / atol)))

    def predict_mean(self, X, atol=1e-4):
        """Posterior mean, exact to ``atol`` (units of y), skipping rows far from the data.

        Rows farther than :meth:`mean_cutoff` from every training point get the prior mean
        (the error bound is proven there); the others the full k*^T alpha + m(x). On a
        region much larger than the object most grid points are far from the data.

        Parameters
        ----------
        X : array-like of shape (n, 3)
        atol : float
            Largest error allowed (units of y), > 0.

        Returns
        -------
        mean : ndarray of shape (n,)
        """
        from scipy.spatial import cKDTree

        self._check_fitted()
        X = check_points(X, "X")
        if not (np.isfinite(atol) and atol > 0):
            raise ValueError(f"Expected atol > 0, got {atol}")
        cached = getattr(self, "_tree", None)  # (the rows it is of, the tree): a refit's own
        if cached is None or cached[0] is not self.X_train_:
            self._tree = cached = (self.X_train_, cKDTree(self.X_train_))
        near = np.isfinite(cached[1].query(X, distance_upper_bound=self.mean_cutoff(atol))[0])
        mean = self.prior_(X)
        if np.any(near):
            mean[near] = self.predict(X[near])
        return mean

    def predict_grid(self, axes):
        """Posterior mean on the regular grid of ``axes``, exactly (no cutoff).

        The kernel is separable over the axes, so k*^T alpha on the grid is one matrix product
        (:func:`posecom.gpis.gridsum.grid_kernel_sum`); equal to :meth:`predict` at the grid's
        points to rounding.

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
        mean = grid_kernel_sum(axes, self.X_train_, self.alpha_, self.sigma_f_ ** 2,
                               -0.5 / self.length_scale_ ** 2)
        return mean + grid_prior(self.prior_, axes)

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
            mean[block] = Ks @ self.alpha_ + self.prior_(X[block])
            if return_std:
                # R&W Alg. 2.1, lines 5-6: v = L \ k*, V[f*] = k** - v^T v (in L's
                # precision; the sum of squares in double)
                V = solve_triangular(self.L_, Ks.T.astype(self.L_.dtype, copy=False),
                                     lower=True, check_finite=False, overwrite_b=True)
                if V.dtype == np.float64:
                    var = sf2 - np.einsum("ij,ij->j", V, V)
                else:
                    var = sf2 - np.einsum("ij,ij->j", V, V, dtype=np.float64)
                std[block] = np.sqrt(np.maximum(var, 0.0))
        return (mean, std) if return_std else mean
