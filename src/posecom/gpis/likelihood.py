"""Log marginal likelihood of the GPIS and its first and second derivatives.

The model is the paper's eq. 2, k(x, x') = sigma_f^2 exp(-|x - x'|^2 / (2 l^2)) + sigma_n^2
delta(x, x'), with the hyperparameters in log space, theta = log(sigma_f, l, sigma_n). The value
and gradient follow Rasmussen & Williams, *Gaussian Processes for Machine Learning*, 2006 ("R&W"):
Alg. 2.1 and eqs. 5.8-5.9; the Hessian differentiates eq. 5.9 once more.

Written by hand for speed: the squared distances are computed once per training set
and the (m, m) buffers are reused. Evaluation is staged so that an optimizer pays only for what it
uses: :meth:`LogMarginalLikelihood.value` is one Cholesky factorisation (all a rejected
line-search trial costs), :meth:`~LogMarginalLikelihood.gradient` adds one ``potri`` inverse and
:meth:`~LogMarginalLikelihood.hessian` one matrix product.
"""

import numpy as np
from scipy.linalg import lapack
from scipy.spatial.distance import cdist, pdist, squareform

from posecom.errors import PosecomError

_LOG_2PI = np.log(2.0 * np.pi)
_JITTER = (1e-10, 1e-8, 1e-6)  # relative to sigma_f^2, tried when K is not positive definite
#: Largest residual |y - K alpha| (units of y, any row) of a single-precision solve
#: (:func:`cholesky_state`): the posterior mean at the data within about 1e-4 of double's,
#: where y steps by 1 over the offset d (5 mm): 0.5 um of surface. Above it, double.
SINGLE_RESIDUAL = 1e-4


class LogMarginalLikelihood:
    """LML of one training set as a function of theta = log(sigma_f, length_scale, sigma_n).

    Parameters
    ----------
    X : ndarray of shape (m, 3)
        Training points.
    y : ndarray of shape (m,)
        Targets.

    Notes
    -----
    ``gradient()`` and ``hessian()`` refer to the theta of the last ``value(theta)``; where K
    is not positive definite even with jitter, the value is ``-inf`` and both derivatives are
    zero (an optimizer then backs off). Holds three (m, m) float64 buffers, four once a
    gradient and five once a Hessian has been asked for (40 MB at m = 1000).
    """

    def __init__(self, X, y):
        self.y = y
        self.m = y.shape[0]
        self.D2 = squareform(pdist(X, "sqeuclidean"))  # (m, m), once per training set
        self._WD2 = None  # 2 triu(D2), made by the first gradient (a factor alone needs none)
        self.E = np.empty_like(self.D2)
        self.K = np.empty_like(self.D2)
        self._G = None  # dK/dlog l, allocated by the first hessian()
        self._stage = None  # None (no factor), "factor", "inverse" or "hessian"

    @property
    def WD2(self):
        """2 triu(D2, 1): potri leaves K^-1 in the upper triangle of the C-ordered buffer K
        only (the lower one of its Fortran-ordered transpose). For symmetric A and S with zero
        diagonal, sum(A * S) = sum(A * 2 triu(S)), so this weight reads just that triangle."""
        if self._WD2 is None:
            self._WD2 = np.triu(self.D2, 1)
            self._WD2 *= 2.0
        return self._WD2

    # -- stages ---------------------------------------------------------------------------------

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

    def value(self, theta):
        """LML at log-hyperparameters ``theta`` (R&W eq. 5.8); ``-inf`` if K is singular."""
        fac = self._factor(theta)
        if fac is None:
            self._stage = None
            return -np.inf
        self._sf2, self._l2, self._sn2, self._c = fac
        # R&W Alg. 2.1, line 3: alpha = L^T \ (L \ y)
        self.alpha, _ = lapack.dpotrs(self._c, self.y, lower=1)
        # R&W Alg. 2.1, line 7: -y^T alpha / 2 - sum(log diag L) - m/2 log(2 pi)
        self._value = float(-0.5 * self.y @ self.alpha - np.log(np.diagonal(self.K)).sum()
                            - 0.5 * self.m * _LOG_2PI)
        self._stage = "factor"
        return self._value

    def gradient(self):
        """dLML/dtheta (3,) at the theta of the last :meth:`value` (R&W eq. 5.9)."""
        if self._stage is None:
            return np.zeros(3)
        if self._stage != "factor":
            return self._grad
        sf2, l2, sn2, alpha, m = self._sf2, self._l2, self._sn2, self.alpha, self.m
        # R&W eq. 5.9: dLML/dtheta_j = tr((alpha alpha^T - K^-1) dK/dtheta_j) / 2, with
        # dK/dlog sf = 2 sf2 E, dK/dlog l = sf2 E * D2 / l2, dK/dlog sn = 2 sn2 I, E the
        # exponential. As sf2 E = K - sn2 I, the first needs no matrix work:
        # sf2 alpha^T E alpha = y^T alpha - sn2 alpha^T alpha, sf2 tr(K^-1 E) = m - sn2 tr(K^-1).
        lapack.dpotri(self._c, lower=1, overwrite_c=1)  # upper triangle of K is now K^-1
        self._tr_kinv = np.trace(self.K)
        S = np.multiply(self.E, self.WD2, out=self.E)  # 2 triu(E * D2)
        tr_s = np.einsum("ij,ij->", self.K, S)  # tr(K^-1 (E * D2)), no BLAS threads
        a_s_a = alpha @ np.einsum("ij,j->i", S, alpha)  # alpha^T (E * D2) alpha
        self._ya, self._aa = self.y @ alpha, alpha @ alpha
        # kept for the Hessian: tr(K^-1 G) and alpha^T G alpha with G = dK/dlog l
        self._tr_wg, self._a_g_a = sf2 / l2 * tr_s, sf2 / l2 * a_s_a
        self._grad = np.array([
            self._ya - m - sn2 * (self._aa - self._tr_kinv),
            0.5 * (self._a_g_a - self._tr_wg),
            sn2 * (self._aa - self._tr_kinv),
        ])
        self._stage = "inverse"
        return self._grad

    def hessian(self):
        """d2LML/dtheta2 (3, 3) at the theta of the last :meth:`value`.

        With W = K^-1, K_i = dK/dtheta_i and u_i = K_i alpha, differentiating R&W eq. 5.9 gives

            H_ij = -u_i^T W u_j + alpha^T K_ij alpha / 2 + tr(W K_i W K_j) / 2 - tr(W K_ij) / 2.

        K_sf = 2 (K - sn2 I) and K_sn = 2 sn2 I reduce every term but tr((W G)^2), G = K_l, to
        traces and sums of W: one matrix product W G in all.
        """
        if self._stage is None:
            return np.zeros((3, 3))
        if self._stage == "hessian":
            return self._hess
        self.gradient()
        sf2, l2, sn2, alpha, m = self._sf2, self._l2, self._sn2, self.alpha, self.m
        W = self.K
        if self._G is None:
            self._G = np.empty_like(self.D2)
            self._lower = np.tri(m, k=-1, dtype=bool)
        G = self._G
        np.copyto(W, W.T, where=self._lower)  # the full symmetric K^-1
        # self.E holds S = 2 triu(E * D2) from gradient(); E * D2 has a zero diagonal, so
        # G = sf2 / l2 * E * D2 = sf2 / (2 l2) (S + S^T)
        np.add(self.E, self.E.T, out=G)
        G *= 0.5 * sf2 / l2
        Ga = G @ alpha
        P = np.multiply(G, self.D2, out=self.E)  # l2 * d2E-part: K_ll = G * D2 / l2 - 2 G
        a_q_a = alpha @ (P @ alpha) / l2
        tr_wq = np.einsum("ij,ij->", W, P) / l2
        A = np.matmul(W, G, out=self.E)  # the one O(m^3) product, W G
        tr_wa = np.einsum("ij,ij->", W, A)  # tr(W W G) (W symmetric)
        tr_aa = np.einsum("ij,ji->", A, A)  # tr(W G W G)
        w2 = np.einsum("ij,ij->", W, W)  # tr(W W)
        tr_w, ya, aa, tr_wg, a_g_a = self._tr_kinv, self._ya, self._aa, self._tr_wg, self._a_g_a

        U = np.column_stack([2.0 * (self.y - sn2 * alpha), Ga, 2.0 * sn2 * alpha])
        uwu = U.T @ (W @ U)
        # tr(W K_i W K_j)
        T = np.array([
            [4.0 * (m - 2.0 * sn2 * tr_w + sn2**2 * w2), 2.0 * (tr_wg - sn2 * tr_wa),
             4.0 * sn2 * (tr_w - sn2 * w2)],
            [0.0, tr_aa, 2.0 * sn2 * tr_wa],
            [0.0, 0.0, 4.0 * sn2**2 * w2],
        ])
        # alpha^T K_ij alpha - tr(W K_ij); K_ss = 2 K_s, K_sl = 2 G, K_ll = G * D2 / l2 - 2 G,
        # K_nn = 2 K_n, the other second derivatives are 0
        Q = np.array([
            [4.0 * (ya - sn2 * aa) - 4.0 * (m - sn2 * tr_w), 2.0 * (a_g_a - tr_wg), 0.0],
            [0.0, (a_q_a - 2.0 * a_g_a) - (tr_wq - 2.0 * tr_wg), 0.0],
            [0.0, 0.0, 4.0 * sn2 * (aa - tr_w)],
        ])
        H = np.triu(0.5 * (Q + T) - uwu)
        self._hess = H + np.triu(H, 1).T  # exactly symmetric
        self._stage = "hessian"
        return self._hess

    # -- conveniences ---------------------------------------------------------------------------

    def __call__(self, theta, eval_gradient=False):
        """LML at ``theta`` and, if ``eval_gradient``, its gradient (3,)."""
        lml = self.value(theta)
        return (lml, self.gradient()) if eval_gradient else lml

    def fitted_state(self, theta):
        """Return (L, alpha, lml) at ``theta``: lower Cholesky factor (m, m), (m,), float."""
        lml = self.value(theta)
        if self._stage is None:
            raise PosecomError("Expected a positive definite kernel matrix; widen the sigma_n "
                               "bounds or remove duplicate training points")
        L = np.triu(self.K).T  # lower factor, Fortran-ordered as LAPACK likes it
        return L, self.alpha.copy(), lml


def cholesky_state(X, y, theta, single=False):
    """(L, alpha, lml) at ``theta`` on one (m, m) buffer: a fit's factor of all of T.

    The same numbers as :meth:`LogMarginalLikelihood.fitted_state` (the same operations in the
    same order, so the same bits), without its distance, exponential and copy buffers: a fit
    that optimised on a subsample factorises all of T just once, and there the buffers (four
    of 96 MB at m = 3,500) and their page faults cost as much as the factorisation.

    Parameters
    ----------
    X : ndarray of shape (m, 3)
    y : ndarray of shape (m,)
    theta : ndarray of shape (3,)
        log(sigma_f, length_scale, sigma_n).
    single : bool
        Factorise in single precision, in double if float32 finds K not positive definite or
        the solve's residual is above :data:`SINGLE_RESIDUAL`.

    Returns
    -------
    L : ndarray of shape (m, m)
        Lower Cholesky factor of K (Fortran-ordered, zero above the diagonal; float32 if
        ``single``).
    alpha : ndarray of shape (m,)
        K^-1 y.
    lml : float
    """
    sf2, l2, sn2 = np.exp(2.0 * np.asarray(theta, dtype=np.float64))
    if single:
        # Single precision (twice LAPACK's flops per cycle, half the memory), kept only if its
        # solve is within SINGLE_RESIDUAL: the factor is that of K rounded to float32 (6e-8
        # per entry), so alpha, the mean and the std are within about cond(K) 6e-8 sigma_f of
        # double's (on a session's T at m = 3,985: the mean within 1.1e-5 and the std within
        # 2.8e-6 of sigma_f 0.61, benchmarks/bench_precision.py), and cond(K) is not known
        # beforehand. The mean's error at the data is -(I - sigma_n^2 K^-1) r for the residual
        # r, no larger than r in norm; the std is not checked itself (docs/estimation.md,
        # "Single-precision steering factors").
        state = _factor_state(X, y, sf2, l2, sn2, np.float32, (0.0,))
        if state is not None and _largest_residual(X, y, state[1], sf2, l2,
                                                   sn2) <= SINGLE_RESIDUAL:
            return state
    state = _factor_state(X, y, sf2, l2, sn2, np.float64, (0.0, *_JITTER))
    if state is None:
        raise PosecomError("Expected a positive definite kernel matrix; widen the sigma_n "
                           "bounds or remove duplicate training points")
    return state


def _factor_state(X, y, sf2, l2, sn2, dtype, jitters):
    """(L, alpha, lml) of K in ``dtype`` (``?potrf`` on one (m, m) buffer), the first of
    ``jitters`` (relative to sf2) that makes K positive definite; None if none does."""
    m = len(y)
    K = np.empty((m, m), dtype=dtype)
    prefix = "d" if dtype == np.float64 else "s"
    for jitter in jitters:
        _upper_kernel(X, sf2, l2, K)
        np.einsum("ii->i", K)[...] += sn2 + jitter * sf2
        # K.T is Fortran-ordered; its lower triangle (K's upper one) is all potrf reads
        _, info = getattr(lapack, prefix + "potrf")(K.T, lower=1, overwrite_a=1, clean=0)
        if info == 0:
            break
    else:
        return None
    for i in range(1, m):  # clear the strict upper triangle of L (rows of K.T's transpose)
        K[i, :i] = 0.0
    L = K.T
    alpha, _ = getattr(lapack, prefix + "potrs")(L, y.astype(dtype, copy=False), lower=1)
    alpha = alpha.astype(np.float64, copy=False)
    lml = float(-0.5 * y @ alpha - np.log(np.diagonal(L), dtype=np.float64).sum()
                - 0.5 * m * _LOG_2PI)
    return L, alpha, lml


def _largest_residual(X, y, alpha, sf2, l2, sn2):
    """max |y - K alpha| with K's rows rebuilt in double, a block at a time (about a sixth of
    a single-precision factorisation's time at m = 4,000)."""
    worst = 0.0
    for i in range(0, len(y), _KERNEL_ROWS):
        block = _kernel_block(X[i:i + _KERNEL_ROWS], X, sf2, l2)
        rows = np.arange(i, i + len(block))
        block[rows - i, rows] += sn2
        worst = max(worst, float(np.abs(y[rows] - block @ alpha).max()))
    return worst


#: Rows of K per block in :func:`_upper_kernel`.
_KERNEL_ROWS = 256


def _upper_kernel(X, sf2, l2, K):
    """sf2 exp(-|x_i - x_j|^2 / 2 l2) into the upper triangle of ``K`` (row blocks from their
    diagonal on; the strict lower triangle is left partly unset).

    Element by element the operations of the full matrix, so the same bits, at half the
    distance and exponential work.
    """
    m = len(X)
    for i in range(0, m, _KERNEL_ROWS):
        K[i:i + _KERNEL_ROWS, i:] = _kernel_block(X[i:i + _KERNEL_ROWS], X[i:], sf2, l2)


def _kernel_block(A, B, sf2, l2):
    """sf2 exp(-|a - b|^2 / 2 l2) of every pair of rows, in double (the operations of the full
    matrix, element by element)."""
    block = cdist(A, B, "sqeuclidean")
    block *= -0.5 / l2
    np.exp(block, out=block)
    block *= sf2
    return block
