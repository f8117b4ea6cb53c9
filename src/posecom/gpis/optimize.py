"""Maximisers of the log marginal likelihood over a box of log-hyperparameters.

Two methods, both taking a :class:`~posecom.gpis.likelihood.LogMarginalLikelihood`:

- :func:`maximize_newton` (the default of :class:`~posecom.gpis.model.GPIS`): projected Newton
  ascent (Bertsekas, "Projected Newton methods for optimization problems with simple
  constraints", SIAM J. Control Optim. 20, 1982) with the analytic Hessian, refreshed by BFGS
  updates while the quadratic model predicts the gain well. The LML of a GPIS training set is a
  long, curved valley in (sigma_f, l); one exact Hessian gives the curvature that L-BFGS-B has to
  learn over 9-12 gradient steps.
- :func:`maximize_lbfgsb`: scipy's L-BFGS-B (what scikit-learn uses), kept as the reference.

Both return ``(theta, lml, counts)`` with ``counts`` the numbers of iterations, LML values
(Cholesky factorisations), gradients and Hessians. :func:`round_trip` moves an optimum to where
log(exp(theta)) == theta, so a model refitted at its recorded hyperparameters is the same.
"""

import contextlib

import numpy as np
from scipy.optimize import minimize

_NOISE = 1e-10  # relative rounding level of the LML (cond(K) up to ~1e11), not progress below
_MAX_STEP = 1.0  # largest Newton step, in log space (a factor e on a hyperparameter)
_ARMIJO = 1e-4  # sufficient-increase constant of the backtracking line search
_MIN_STEP = 1e-6  # smallest line-search step before giving up
_MAX_ITER = 100
_LBFGS_OPTIONS = {"maxiter": 200, "ftol": 1e-10}
_GTOL_PER_POINT = 1e-5  # L-BFGS-B stops when |projected dLML/dtheta| < 1e-5 m
_FIRST_STEP = 0.01  # largest first step of L-BFGS-B in log-hyperparameter space
_MAX_STALL = 3  # L-BFGS-B evaluations without progress before a start is stopped


def _counts():
    return {"n_iter": 0, "n_fev": 0, "n_jev": 0, "n_hev": 0}


def _free(theta, grad, log_bounds):
    """Mask (3,) of the variables not held at a bound by a gradient pointing outwards."""
    at_lo = (theta <= log_bounds[:, 0]) & (grad < 0)
    at_hi = (theta >= log_bounds[:, 1]) & (grad > 0)
    return ~(at_lo | at_hi)


def _newton_step(grad, B, free):
    """Ascent step on the free variables with B ~ -Hessian made positive definite.

    Returns (step (3,), predicted gain); eigenvalues of B are replaced by their magnitude
    (floored), so the step ascends even where the LML is not concave.
    """
    step = np.zeros(3)
    if not free.any():
        return step, 0.0
    w, V = np.linalg.eigh(B[np.ix_(free, free)])
    w = np.maximum(np.abs(w), 1e-9 * max(np.abs(w).max(), 1e-300))
    g = grad[free]
    step[free] = V @ ((V.T @ g) / w)
    return step, 0.5 * float(g @ step[free])


def maximize_newton(lik, theta0, log_bounds, max_iter=_MAX_ITER):
    """Projected Newton ascent of ``lik`` from ``theta0`` within ``log_bounds`` (3, 2).

    Each iteration holds the variables at a bound whose gradient points outwards, takes the
    Newton step on the others (capped at ``_MAX_STEP``), projects it on the box and backtracks
    until the Armijo condition holds. After a full step whose gain the quadratic model predicted
    within 25 %, the curvature is carried on by a BFGS update; otherwise the exact Hessian is
    computed at the new point. Stops when the predicted gain of the next step is below the
    rounding level of the LML.

    Returns
    -------
    theta : ndarray of shape (3,)
    lml : float
        ``-inf`` if K is not positive definite at ``theta0``.
    counts : dict
        ``n_iter``, ``n_fev``, ``n_jev``, ``n_hev``.
    """
    lo, hi = log_bounds[:, 0], log_bounds[:, 1]
    counts = _counts()
    theta = np.clip(np.asarray(theta0, dtype=np.float64), lo, hi)
    lml = lik.value(theta)
    counts["n_fev"] += 1
    if not np.isfinite(lml):
        return theta, lml, counts
    grad = lik.gradient()
    B = -lik.hessian()
    counts["n_jev"] += 1
    counts["n_hev"] += 1
    tol = _NOISE * max(abs(lml), lik.m)
    for _ in range(max_iter):
        step, gain = _newton_step(grad, B, _free(theta, grad, log_bounds))
        if gain <= tol:
            break
        step *= min(1.0, _MAX_STEP / np.abs(step).max())
        t = 1.0
        while True:  # backtracking: a rejected trial costs one Cholesky factorisation
            trial = np.clip(theta + t * step, lo, hi)
            lml_t = lik.value(trial)
            counts["n_fev"] += 1
            if lml_t >= lml + _ARMIJO * float(grad @ (trial - theta)):
                break
            t *= 0.5
            if t < _MIN_STEP:
                return theta, lml, counts
        s = trial - theta
        grad_t = lik.gradient()
        counts["n_jev"] += 1
        predicted = float(grad @ s - 0.5 * s @ B @ s)
        if t == 1.0 and predicted > 0 and abs((lml_t - lml) / predicted - 1.0) < 0.25:
            # BFGS update of B ~ -Hessian (Nocedal & Wright eq. 6.19) with y = -(g_t - g)
            yv = grad - grad_t
            Bs = B @ s
            ys, sBs = float(yv @ s), float(s @ Bs)
            if ys > 1e-12 * np.linalg.norm(yv) * np.linalg.norm(s) and sBs > 0:
                B = B - np.outer(Bs, Bs) / sBs + np.outer(yv, yv) / ys
        else:
            B = -lik.hessian()
            counts["n_hev"] += 1
        theta, lml, grad = trial, lml_t, grad_t
        counts["n_iter"] += 1
    return theta, lml, counts


class _Stalled(Exception):
    """Stops an L-BFGS-B start that no longer makes progress (raised in its objective)."""


def maximize_lbfgsb(lik, theta0, log_bounds):
    """scipy's L-BFGS-B on -LML from ``theta0`` within ``log_bounds`` (3, 2).

    Returns ``(theta, lml, counts)`` as :func:`maximize_newton` (``n_jev`` = ``n_fev``,
    ``n_hev`` = 0).
    """
    counts = _counts()
    theta0 = np.clip(np.asarray(theta0, dtype=np.float64), log_bounds[:, 0], log_bounds[:, 1])
    lml0, grad0 = lik(theta0, eval_gradient=True)
    counts["n_fev"] += 1
    # L-BFGS-B's first trial point is x0 - g projected on the box: scale -LML so that this step
    # is at most _FIRST_STEP in log space (later steps use the curvature).
    scale = max(1.0, np.max(np.abs(grad0) * _free(theta0, grad0, log_bounds)) / _FIRST_STEP)
    run = {"cache": (theta0.copy(), lml0, grad0), "best": (lml0, theta0), "stall": 0}

    def objective(theta):
        cached = run.pop("cache", None)
        if cached is not None and np.array_equal(cached[0], theta):
            lml, grad = cached[1:]
        else:
            counts["n_fev"] += 1
            lml, grad = lik(theta, eval_gradient=True)
            # Near the optimum, rounding in log|K| makes the line search fail again and again:
            # stop after _MAX_STALL evaluations within that noise of the best LML (a real
            # backtrack is not counted).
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
        counts["n_iter"] += 1

    options = dict(_LBFGS_OPTIONS, gtol=_GTOL_PER_POINT * lik.m / scale)
    with contextlib.suppress(_Stalled):
        minimize(objective, theta0, jac=True, method="L-BFGS-B", bounds=log_bounds,
                 options=options, callback=count)
    counts["n_jev"] = counts["n_fev"]
    lml, theta = run["best"]
    return theta, lml, counts


def round_trip(theta):
    """``theta`` moved (by a few ulps at most) to where log(exp(theta)) == theta.

    A session records the hyperparameters exp(theta), and a resumed one refits at
    log(hyperparameters) (:func:`posecom.session.explore.refit`); at such a theta that refit is
    the same model to the bit, whether or not the session went on from it. Iterating
    log(exp(.)) reaches a fixed point in a few steps (up to 6 measured, depending on the CPU's
    exp and log); the few values that do not settle take the nearest neighbouring double that
    is one.
    """
    theta = np.array(theta, dtype=np.float64)
    for _ in range(_ROUND_TRIP_STEPS):
        back = np.log(np.exp(theta))
        if np.array_equal(back, theta):
            return theta
        theta = back
    for i in np.flatnonzero(np.log(np.exp(theta)) != theta):
        theta.flat[i] = _nearest_fixed_point(float(theta.flat[i]))
    return theta


#: Steps of log(exp(.)) tried before the neighbours of a value are searched.
_ROUND_TRIP_STEPS = 16


def _nearest_fixed_point(x, reach=8):
    """A value near ``x`` with log(exp(v)) == v: the log of one of the doubles within ``reach``
    ulps of exp(x) (the values log(exp(.)) can take), the nearest to ``x``; ``x`` if none."""
    best, y_up, y_down = x, np.exp(x), np.exp(x)
    for _ in range(reach + 1):
        for v in (np.log(y_up), np.log(y_down)):
            if np.log(np.exp(v)) == v and (best == x or abs(v - x) < abs(best - x)):
                best = float(v)
        y_up, y_down = np.nextafter(y_up, np.inf), np.nextafter(y_down, 0.0)
    return best
