"""A GPIS of local experts, for training sets too large for the exact one (GPisMap-style).

The exact GPIS (:class:`posecom.gpis.model.GPIS`) factorises one m x m kernel matrix: O(m^3)
time and O(m^2) memory, 8 GB at m = 20 000. This model gives the same posterior up to a
documented error at a cost linear in m, from three observations:

1. **Locality.** Under the squared-exponential kernel the data farther than a few length
   scales from a query barely move its posterior (at 3 l a single point's covariance is
   exp(-4.5) = 1.1 % of sigma_f^2), and dense data between screen it further. Space is cut
   into cubic cells on a lattice anchored at the origin; each cell with data within a margin h
   of it gets an *expert*, an exact GP on those rows only (the cell grown by h on every side).
   A query is answered by the expert of its cell; a cell without an expert has no data within
   h and answers with the prior (mean m(x), std sigma_f). The cell side is the one of h, 2 h,
   4 h, ... of least cost, factorisations and queries (:func:`plan_experts`): on an object a
   few length scales across that is one expert for all of it, on a large one many.
   How far is far enough depends on the data: dense wraps screen within 1.5 l, sparse ones
   with sigma_f at its cap not within 3 l. So h starts at :data:`OVERLAP` l = 1.5 l and
   doubles while doubling it moves the mean at probe points near the data by more than
   :data:`AGREEMENT` (what 2 h adds is what h leaves out); if it still does at
   :data:`MAX_OVERLAP` l, a warning says so.
2. **Redundancy.** Dense skins (1 mm taxels) put tens of points within one length scale. Rows
   of the same target y in one voxel of side v are merged into one at their centroid with noise
   variance sigma_n^2 / n (exact for n repeated observations at one place, second order in v / l
   otherwise). v starts at :data:`MERGE_START` l (finer than any structure the GP resolves) and
   doubles, up to :data:`MERGE_MAX` l, while the largest expert exceeds ``max_expert_rows``.
3. **Shared hyperparameters.** sigma_f, l and sigma_n are those of the exact GPIS fitted on the
   ``fit_subsample`` rows of its own subsample rule (:func:`posecom.gpis.model.subsample_rows`),
   so below that size this model and the exact one share their hyperparameters exactly.

Incremental updates (:meth:`LocalGPIS.fit` with ``warm_start`` a fitted LocalGPIS): the
hyperparameters are kept unless T has grown by ``REOPTIMISE_GROWTH`` since they were last
optimised or is not the previous rows and more (:func:`posecom.gpis.schedule.kept_schedule`;
then one warm optimisation); with them kept, an expert whose rows are unchanged
keeps its Cholesky factor, one whose old rows are the first rows of its new ones extends it by
a block (O(n_old^2 k) for k new rows, not O(n^3)), and only the others are factorised afresh.
Every expert's alpha is recomputed, since the prior (the hull of the contacts) moves with T.

The errors against the exact GPIS are measured by ``benchmarks/bench_scale.py`` (docs/scale.md)
and bounded in ``tests/gpis/test_local.py``.
"""

import itertools
import warnings

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular

from posecom.errors import PosecomWarning
from posecom.gpis.cells import (
    Expert,
    cell_keys,
    expert_rows,
    kernel,
    merge_error,
    merge_rows,
    noisy_kernel,
    p99,
    plan_experts,
)
from posecom.gpis.gridsum import cell_ranges, check_axes, grid_kernel_sum, grid_prior
from posecom.gpis.model import NotFittedError, Params, _one_blas_thread, hyperparameter_estimator
from posecom.gpis.prior import make_prior
from posecom.gpis.schedule import kept_schedule

#: An expert holds the rows within this many length scales of its cell, to start with: the
#: margin doubles (up to :data:`MAX_OVERLAP`) while neighbouring experts disagree.
OVERLAP = 1.5
MAX_OVERLAP = 12.0
#: Neighbouring experts agree when their means at the contacts they share differ by at most
#: this (units of y, 99th percentile): 0.05 of the -1/0/+1 labels is about 0.25 mm of surface
#: where the mean changes by 1 over the offset d = 5 mm.
AGREEMENT = 0.05
#: The margin check holds two levels of experts at once (and a kernel matrix): it stops, with
#: a warning, where that would pass this many bytes (3 x the current level's factors).
MAX_CHECK_BYTES = 3e9
#: Rows an expert should hold at most: merging coarsens until the largest fits (if it can).
MAX_EXPERT_ROWS = 1500

_PARAM_NAMES = ("sigma_f", "length_scale", "sigma_n", "optimize", "bounds", "n_restarts",
                "random_state", "optimizer", "prior", "restart_subsample", "fit_subsample",
                "overlap", "cell", "max_expert_rows", "merge")


class LocalGPIS(Params):
    """GPIS of local exact experts on a lattice of cells, with merged dense rows.

    Same estimator API as :class:`posecom.gpis.model.GPIS` (``fit`` returns self, ``predict``
    with ``return_std``, ``predict_mean``, fitted state ending in ``_``); the module docstring
    gives the method.

    Parameters
    ----------
    sigma_f, length_scale, sigma_n, optimize, bounds, n_restarts, random_state, optimizer, prior,
    restart_subsample, fit_subsample
        As :class:`posecom.gpis.model.GPIS`; ``fit_subsample`` (rows of the hyperparameter
        fit) defaults to 1200 here: the exact likelihood of all rows is what this model avoids.
    overlap : float, default=OVERLAP
        First margin h of an expert's rows around its cell, in length scales; it doubles while
        the experts disagree (module notes).
    cell : float, optional
        Cell side (m); h if None.
    max_expert_rows : int, default=MAX_EXPERT_ROWS
        Merging coarsens (up to ``MERGE_MAX`` l) until the largest expert holds at most this.
    merge : bool, default=True
        Merge rows of equal y voxel by voxel; False keeps every row (the experts are then
        exact GPs on subsets of T).

    Attributes
    ----------
    X_train_, y_train_, prior_, sigma_f_, length_scale_, sigma_n_, theta_
        As :class:`posecom.gpis.model.GPIS`.
    log_marginal_likelihood_value_ : float
        LML of the hyperparameter fit's rows (the subsample), not of all of T.
    experts_ : dict
        Cell key -> :class:`Expert`.
    cell_, margin_, voxel_ : float
        Cell side, expert margin and merge voxel (m; voxel 0 if nothing merged).
    overlap_ : float
        The margin in length scales after the agreement check.
    merge_error_ : float
        99th percentile of |merged - unmerged| means at probe contacts (units of y); merging
        is made finer while it exceeds :data:`AGREEMENT`.
    disagreement_ : float
        99th percentile of how much doubling the margin moved the mean at the probe points
        (units of y; 0 if never doubled).
    n_merged_ : int
        Rows the experts are built on after merging.
    n_factorised_, n_extended_, n_reused_ : int
        Experts factorised afresh, extended by a block, and reused as they were in this fit.
    optimised_at_ : int
        Rows of T when the hyperparameters were last optimised.
    """

    _param_names = _PARAM_NAMES

    def __init__(self, sigma_f=1.0, length_scale=0.03, sigma_n=0.01, optimize=True, bounds=None,
                 n_restarts=3, random_state=0, optimizer="newton", prior="zero",
                 restart_subsample=None, fit_subsample=1200, overlap=OVERLAP, cell=None,
                 max_expert_rows=MAX_EXPERT_ROWS, merge=True):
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
        self.overlap = overlap
        self.cell = cell
        self.max_expert_rows = max_expert_rows
        self.merge = merge

    def _check_fitted(self):
        if not hasattr(self, "experts_"):
            raise NotFittedError("Expected a fitted LocalGPIS; call fit(X, y) before using it")

    def _hyper_estimator(self):
        """The exact GPIS whose hyperparameter fit this model shares."""
        return hyperparameter_estimator(self)

    def _check_own(self):
        if not (np.isfinite(self.overlap) and self.overlap > 0):
            raise ValueError(f"Expected overlap > 0 (length scales), got {self.overlap!r}")
        if self.cell is not None and not (np.isfinite(self.cell) and self.cell > 0):
            raise ValueError(f"Expected cell as a positive side (m) or None, got {self.cell!r}")
        if not (isinstance(self.max_expert_rows, int | np.integer) and self.max_expert_rows > 1):
            raise ValueError(f"Expected max_expert_rows as an integer > 1, got "
                             f"{self.max_expert_rows!r}")

    # -- fitting ----------------------------------------------------------------------------

    def fit(self, X, y, warm_start=None):
        """Fit the hyperparameters on a subsample, then every expert (see the module notes).

        Parameters
        ----------
        X : array-like of shape (m, 3)
        y : array-like of shape (m,)
        warm_start : LocalGPIS, GPIS or tuple of 3 floats, optional
            As :meth:`posecom.gpis.model.GPIS.fit`; a fitted LocalGPIS also lends its experts
            (incremental update) and its optimisation schedule.

        Returns
        -------
        self : LocalGPIS
        """
        self._check_own()
        hyper = self._hyper_estimator()
        previous = warm_start if isinstance(warm_start, LocalGPIS) else None
        X, y, theta0 = hyper._check_fit(X, y, warm_start)
        X, y = X.copy(), y.copy()
        prior = make_prior(self.prior).fit(X, y)
        r = y - prior(X)  # for the hyperparameters; the experts' residuals are on merged rows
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
            self._build_experts(previous if same else None)
        return self

    def _subsample_lml(self, hyper, X, r, theta):
        """LML at ``theta`` of the rows the hyperparameters were fitted on."""
        from posecom.gpis.likelihood import LogMarginalLikelihood
        from posecom.gpis.model import _over, subsample_rows

        rows = (subsample_rows(X, hyper.fit_subsample) if _over(len(X), hyper.fit_subsample)
                else np.arange(len(X)))
        return LogMarginalLikelihood(X[rows], r[rows]).value(theta)

    def _merged(self, previous=None):
        """(X, y, noise variance, expert rows) of the experts: T merged and cut (see
        :func:`plan_experts`), or on ``previous``'s voxel and cell where it lends them."""
        self.margin_ = self.overlap_ * self.length_scale_
        X, y = self.X_train_, self.y_train_
        if previous is not None:
            voxel, cell = previous.voxel_, max(previous.cell_, self.margin_)
            Xm, ym, count = merge_rows(X, y, voxel)
            groups = expert_rows(Xm, cell, self.margin_)
        else:
            # a cell below the margin would put each row in (2 h / c + 1)^3 experts
            cells = None if self.cell is None else (max(float(self.cell), self.margin_),)
            voxel, cell, (Xm, ym, count), groups = plan_experts(
                X, y, self.length_scale_, self.margin_, self.max_expert_rows, self.merge, cells,
                self._max_voxel)
        self.voxel_, self.cell_, self.n_merged_ = voxel, cell, len(Xm)
        return Xm, ym, self.sigma_n_ ** 2 / count, groups

    def _build_experts(self, previous):
        """The experts: merging made finer while it moves the mean, then the margin doubled
        from ``overlap`` l while doubling it moves the mean (module notes).

        Merging is checked by :meth:`_merge_error`; the margin h by building the experts of
        2 h too and comparing both means at probe points (:meth:`_probes`), each answered by
        its own cell's expert: what 2 h adds is what h leaves out. The first h that agrees to
        :data:`AGREEMENT` is kept; at :data:`MAX_OVERLAP` l the last level is kept and, if it
        still moved the mean, a warning says so. A warm fit keeps ``previous``'s margin and
        voxel (and lends its experts) without the checks.
        """
        if previous is not None:
            self.overlap_, self._max_voxel = previous.overlap_, previous.voxel_
            self.merge_error_, self.disagreement_ = previous.merge_error_, previous.disagreement_
            self._experts(previous)
            return
        self.overlap_, self._max_voxel = float(self.overlap), np.inf
        while True:
            Xm, ym = self._experts(None)
            self.merge_error_ = self._merge_error(Xm, ym)
            if self.merge_error_ <= AGREEMENT or self.voxel_ == 0:
                break
            self._max_voxel = self.voxel_ / 2  # merge finer
        self._max_voxel = self.voxel_  # the margins' levels keep this merging
        P, self.disagreement_ = self._probes(Xm), 0.0
        while not self._whole():
            here, mean_here = self._level(), self._residual_mean(P)
            if 2 * self.overlap_ > MAX_OVERLAP * (1 + 1e-9):
                break
            size = 8.0 * sum(len(e.X) ** 2 for e in {id(e): e for e in
                                                     self.experts_.values()}.values())
            if 3 * size > MAX_CHECK_BYTES:
                warnings.warn(f"the local GPIS margin ({self.overlap_:g} length scales) was not "
                              f"checked: its experts' factors take {size / 1e9:.1f} GB; the "
                              f"estimate may differ from the exact GPIS", PosecomWarning,
                              stacklevel=3)
                return
            self.overlap_ *= 2
            self._experts(None)
            self.disagreement_ = p99(self._residual_mean(P) - mean_here)
            if self.disagreement_ <= AGREEMENT:
                self.__dict__.update(here)  # h was enough: keep its (smaller) experts
                self.__dict__.pop("_tree", None)
                break
        if self.disagreement_ > AGREEMENT and not self._whole():  # whole: the exact GP
            warnings.warn(f"the local GPIS moved by {self.disagreement_:.2g} (y units, 99th "
                          f"percentile near the data) when its experts' margins doubled to "
                          f"{self.overlap_:g} length scales: the estimate may differ from the "
                          f"exact GPIS by as much; use the exact one (GPIS, --gpis exact) if "
                          f"it fits", PosecomWarning, stacklevel=3)

    def _whole(self):
        """Whether every expert holds every merged row: 2 h then adds none, and gives each probe
        (within l of a row: in a cell with an expert at h >= l) the same exact-GP answer."""
        return self.overlap_ >= 1 and all(len(e.X) == self.n_merged_
                                          for e in self.experts_.values())

    _LEVEL = ("overlap_", "margin_", "cell_", "voxel_", "n_merged_", "experts_",
              "n_factorised_", "n_extended_", "n_reused_")

    def _level(self):
        """The experts' state at the current margin (to go back to it)."""
        return {k: getattr(self, k) for k in self._LEVEL}

    def _probes(self, Xm, count=500):
        """``count`` merged rows evenly spaced in lexicographic order, and each moved by l along
        +-x, +-y and +-z: the data and the gaps between wraps, where a GP extrapolates."""
        from posecom.gpis.model import subsample_rows

        base = Xm[subsample_rows(Xm, min(count, len(Xm)))]
        shifts = np.vstack([np.zeros(3), np.eye(3), -np.eye(3)]) * self.length_scale_
        return (base[None, :, :] + shifts[:, None, :]).reshape(-1, 3)

    def _residual_mean(self, P):
        """k*^T alpha of the expert of each point's cell (0 where its cell has none)."""
        sf2, scale = self.sigma_f_ ** 2, -0.5 / self.length_scale_ ** 2
        out = np.zeros(len(P))
        for key, rows in self._groups(P)[0].items():
            e = self.experts_[key]
            out[rows] = kernel(P[rows], e.X, sf2, scale) @ e.alpha
        return out

    def _merge_error(self, Xm, ym):
        """How far merging moves the mean (:func:`posecom.gpis.cells.merge_error`)."""
        if self.voxel_ == 0:
            return 0.0
        return merge_error(self.X_train_, self.y_train_, Xm, ym, self.voxel_, self.prior_,
                           (self.sigma_f_, self.length_scale_, self.sigma_n_))

    def _experts(self, previous):
        """Factorise (or reuse, or extend) each expert's K, and its alpha; (X, y) merged."""
        Xm, ym, noise, groups = self._merged(previous)
        # each merged row's residual: its y (all rows of a voxel share it) less the prior there
        rm = ym - self.prior_(Xm)
        sf2, scale = self.sigma_f_ ** 2, -0.5 / self.length_scale_ ** 2
        reuse = previous is not None
        self.experts_ = {}
        self.n_factorised_ = self.n_extended_ = self.n_reused_ = 0
        shared = {}  # experts of the same rows (all of them, with wide margins) share one
        for key, rows in groups.items():
            same = shared.get(rows.tobytes())
            if same is not None:
                self.experts_[key] = same
                continue
            Xe, ne = Xm[rows], noise[rows]
            old = previous.experts_.get(key) if reuse else None
            L = self._factor(Xe, ne, old, sf2, scale)
            self.experts_[key] = shared[rows.tobytes()] = Expert(
                Xe, ne, L, cho_solve((L, True), rm[rows], check_finite=False))
        if hasattr(self, "_tree"):
            del self._tree
        return Xm, ym

    def _factor(self, Xe, ne, old, sf2, scale):
        """Lower Cholesky factor of an expert's K, reusing ``old``'s where its rows lead."""
        k = len(old.X) if old is not None else 0
        if old is None or k > len(Xe) or not (np.array_equal(old.X, Xe[:k])
                                              and np.array_equal(old.noise, ne[:k])):
            self.n_factorised_ += 1
            return cholesky(noisy_kernel(Xe, ne, sf2, scale), lower=True, check_finite=False)
        if k == len(Xe):
            self.n_reused_ += 1
            return old.L
        # block Cholesky: [[L11, 0], [L21, L22]] with L21 = K21 L11^-T, L22 L22^T = K22 - L21 L21^T
        self.n_extended_ += 1
        new = Xe[k:]
        L21 = solve_triangular(old.L, kernel(Xe[:k], new, sf2, scale), lower=True,
                               check_finite=False).T
        S = noisy_kernel(new, ne[k:], sf2, scale)
        S -= L21 @ L21.T
        L = np.zeros((len(Xe), len(Xe)))
        L[:k, :k], L[k:, :k] = old.L, L21
        L[k:, k:] = cholesky(S, lower=True, check_finite=False)
        return L

    # -- prediction -------------------------------------------------------------------------

    def _groups(self, X):
        """{expert key: query rows} for the queries in cells with an expert, and the rest."""
        keys = cell_keys(np.floor(X / self.cell_))
        order = np.argsort(keys, kind="stable")
        sk = keys[order]
        cut = np.flatnonzero(np.diff(sk)) + 1
        found, rest = {}, []
        for key, rows in zip(sk[np.r_[0, cut]].tolist(), np.split(order, cut), strict=True):
            if key in self.experts_:
                found[key] = rows
            else:
                rest.append(rows)
        return found, (np.concatenate(rest) if rest else np.zeros(0, dtype=np.int64))

    def predict(self, X, return_std=False):
        """Posterior mean and, optionally, std of the latent f (as GPIS.predict), expert by
        expert.

        Parameters
        ----------
        X : array-like of shape (n, 3)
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
        std = np.full(len(X), self.sigma_f_) if return_std else None
        if not len(X):
            return (mean, std) if return_std else mean
        found, _ = self._groups(X)
        with _one_blas_thread():
            for key, rows in found.items():
                e = self.experts_[key]
                Ks = kernel(X[rows], e.X, sf2, scale)
                mean[rows] += Ks @ e.alpha
                if return_std:
                    V = solve_triangular(e.L, Ks.T, lower=True, check_finite=False,
                                         overwrite_b=True)
                    std[rows] = np.sqrt(np.maximum(sf2 - np.einsum("ij,ij->j", V, V), 0.0))
        return (mean, std) if return_std else mean

    def predict_grid(self, axes):
        """Posterior mean on the regular grid of ``axes`` (as :meth:`predict` at its points).

        The grid splits into one box per cell; each box with an expert gets its kernel sum by
        the separable product (:func:`posecom.gpis.gridsum.grid_kernel_sum`).

        Parameters
        ----------
        axes : sequence of three ndarray, shapes (nx,), (ny,), (nz,)

        Returns
        -------
        mean : ndarray of shape (nx, ny, nz)
        """
        self._check_fitted()
        axes = check_axes(axes)
        sf2, scale = self.sigma_f_ ** 2, -0.5 / self.length_scale_ ** 2
        mean = grid_prior(self.prior_, axes)
        runs = [cell_ranges(a, side) for a, side in zip(axes, np.broadcast_to(self.cell_, 3),
                                                        strict=True)]
        with _one_blas_thread():
            for (i, sx), (j, sy), (k, sz) in itertools.product(*runs):
                e = self.experts_.get(int(cell_keys(np.array([[i, j, k]]))[0]))
                if e is not None:
                    box = (axes[0][sx], axes[1][sy], axes[2][sz])
                    mean[sx, sy, sz] += grid_kernel_sum(box, e.X, e.alpha, sf2, scale)
        return mean

    def predict_mean(self, X, atol=1e-4):
        """Posterior mean, exact to ``atol`` of :meth:`predict`'s, skipping rows far from the
        data (as :meth:`posecom.gpis.model.GPIS.predict_mean`).

        A query's mean is its expert's k*^T alpha_e + m(x); each term is at most sigma_f^2
        exp(-r^2 / 2 l^2) |alpha_e,i| at distance >= r from every merged row, so beyond
        r = l sqrt(2 ln(sigma_f^2 max_e sum|alpha_e| / atol)) the mean is the prior's to atol.
        """
        from scipy.spatial import cKDTree

        from posecom.validation import check_points

        self._check_fitted()
        X = check_points(X, "X")
        if not (np.isfinite(atol) and atol > 0):
            raise ValueError(f"Expected atol > 0, got {atol}")
        total = self.sigma_f_ ** 2 * max(float(np.abs(e.alpha).sum())
                                         for e in self.experts_.values())
        if not total > atol:
            return self.prior_(X)
        cutoff = self.length_scale_ * float(np.sqrt(2.0 * np.log(total / atol)))
        if not hasattr(self, "_tree"):
            self._tree = cKDTree(np.concatenate([e.X for e in self.experts_.values()]))
        near = np.isfinite(self._tree.query(X, distance_upper_bound=cutoff)[0])
        mean = self.prior_(X)
        if np.any(near):
            mean[near] = self.predict(X[near])
        return mean

    def summary(self):
        """One line saying what the fitted model is (for the command line's report)."""
        self._check_fitted()
        unique = {id(e): len(e.X) for e in self.experts_.values()}
        merged = f", rows merged at {self.voxel_ * 1e3:.2g} mm" if self.voxel_ else ""
        return (f"local-expert GPIS: {len(unique)} experts of up to {max(unique.values()):,} "
                f"rows, margin {self.overlap_:g} l{merged}")

    @property
    def n_experts_(self):
        """Number of experts."""
        self._check_fitted()
        return len(self.experts_)
