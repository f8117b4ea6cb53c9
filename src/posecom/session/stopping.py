"""When the shape is known: the stopping rules of a session (paper section 3.4 and beyond).

The paper stops when the largest uncertainty measure u of the available planes is below a
threshold (0.15). Read literally that rule has two holes, measured on objects it was not tuned
on (docs/estimation.md, "Stopping"): a plane whose cut of the estimate is empty has no u and is
ignored, so an estimate that covers only the part already touched looks certain; and u is a
posterior std in the units of y, which is only comparable with 0.15 while the fitted signal std
sigma_f is about 1 (the zero prior mean). With a prior mean the GP models a residual, sigma_f
is fitted far below 1, and every std is small whether or not the shape is known.

``coverage`` (the default) stops only when

- the estimate is a closed surface inside the query region: the posterior mean is positive
  (outside) at every grid point of the region's walls and ceiling (the floor is the table);
- the fitted sigma_f is below its upper bound: a fit pinned at the bound is an overfit the
  bound stopped (the likelihood would raise sigma_f further), and u / sigma_f then shrinks
  with the bound, not with what is known (docs/estimation.md, "Stopping");
- every available plane has a measured u: its cut of the estimate is not empty;
- the largest u, relative to the fitted sigma_f (the prior std, so u / sigma_f is 1 where the
  data say nothing), is below the threshold;
- the estimate is supported: no more than ``UNSUPPORTED_SHARE`` of its surface lies farther
  than ``UNSUPPORTED_DISTANCE`` from every contact (:mod:`posecom.session.support`). There the
  surface is the prior mean's guess, which the posterior is sure of whatever the object is
  (docs/estimation.md, "Low confidence"), so a small u says nothing about it.

``paper`` is the paper's rule on the absolute u, planes without a cut ignored.
"""

import numpy as np

from .support import low_confidence_reason

STOP_RULES = ("coverage", "paper")
DEFAULT_STOP = "coverage"


def surface_closed(grid_mean):
    """Whether the estimate stays inside the region: mean > 0 on its walls and ceiling.

    Parameters
    ----------
    grid_mean : ndarray, shape (nx, ny, nz)
        Posterior mean on the region's grid (z index 0 is the floor, the table).

    Returns
    -------
    bool
    """
    g = np.asarray(grid_mean)
    faces = (g[0], g[-1], g[:, 0], g[:, -1], g[:, :, -1])
    return bool(all(np.all(f > 0) for f in faces))


def relative_uncertainties(u, sigma_f):
    """u / sigma_f: the share of the prior std left on each plane (NaN stays NaN)."""
    return np.asarray(u, float) / float(sigma_f)


#: sigma_f within this relative distance of its upper bound counts as at the bound.
AT_BOUND = 1e-6


def check_stop(uncertainties, sigma_f, grid_mean, threshold, rule=DEFAULT_STOP,
               sigma_f_max=None, unsupported=None):
    """Whether a session may stop on the threshold, and why not if it may not.

    Parameters
    ----------
    uncertainties : ndarray, shape (p,)
        The paper's u (mean posterior std along the plane's cut) of every available plane;
        NaN where the plane does not cut the estimate.
    sigma_f : float
        Fitted signal std of the GPIS.
    grid_mean : ndarray, shape (nx, ny, nz)
        Posterior mean on the region's grid.
    threshold : float
    rule : {"coverage", "paper"}
    sigma_f_max : float, optional
        Upper bound of sigma_f in the fit; None skips that condition.
    unsupported : float or callable, optional
        The estimate's unsupported share (:func:`posecom.session.support.unsupported_share`),
        or a function of no argument that gives it, called only if the rule reaches that
        condition; None or NaN skips it.

    Returns
    -------
    stop : bool
    reason : str
        Why the session goes on ("" when it stops): the first unmet condition.
    """
    u = np.asarray(uncertainties, float)
    if rule == "paper":
        finite = u[np.isfinite(u)]
        if finite.size and finite.max() < threshold:
            return True, ""
        return False, "no measured plane" if not finite.size else "u above the threshold"
    if rule != "coverage":
        raise ValueError(f"Expected a stop rule among {STOP_RULES}, got {rule!r}")
    if reason := _fit_reason(sigma_f, grid_mean, sigma_f_max):
        return False, reason
    if not np.all(np.isfinite(u)):
        n = int(np.count_nonzero(~np.isfinite(u)))
        return False, f"the planes of {_wraps(n)} do not cut the estimate"
    relative = relative_uncertainties(u, sigma_f)
    if u.size and relative.max() >= threshold:
        n = int(np.count_nonzero(relative >= threshold))
        return False, (f"u / sigma_f of {_wraps(n)} at or above the threshold {threshold:g} "
                       f"(the largest {relative.max():.3f})")
    if callable(unsupported):
        unsupported = unsupported()
    if low_confidence_reason(unsupported):
        return False, (f"{100 * unsupported:.1f} % of the estimate's surface is far from every "
                       f"contact (low confidence)")
    return True, ""


def _wraps(n):
    return f"{n} candidate wrap{'' if n == 1 else 's'}"


def why_not_known(final_u, wrapped, sigma_f, grid_mean, threshold, rule=DEFAULT_STOP,
                  sigma_f_max=None, unsupported=None):
    """Why a session's final estimate is not known, over every candidate plane ("" if it is).

    At a stop other than the threshold (planes exhausted, ``--max-wraps``) the rule is checked
    on every candidate, wrapped or not, with the final estimate's u: a wrapped plane that does
    not cut the estimate was swept by the arm without a contact there, so it counts as known
    (u = 0), an unwrapped one as unknown.

    Parameters
    ----------
    final_u : ndarray, shape (p,)
        u of every candidate on the final estimate; NaN where a plane does not cut it.
    wrapped : ndarray of bool, shape (p,)
        Which candidates the session wrapped.
    sigma_f, grid_mean, threshold, rule, sigma_f_max, unsupported
        As :func:`check_stop`.

    Returns
    -------
    str
    """
    u, wrapped = np.asarray(final_u, float).copy(), np.asarray(wrapped, bool)
    u[wrapped & ~np.isfinite(u)] = 0.0
    reason = check_stop(u, sigma_f, grid_mean, threshold, rule, sigma_f_max, unsupported)[1]
    if reason.startswith("u / sigma_f of"):  # say which of them more wraps can still reach
        high = relative_uncertainties(u, sigma_f) >= threshold
        n, total = int((wrapped & high).sum()), int(high.sum())
        if n == total:
            reason += "; all of them wrapped already"
        elif n:
            reason += f"; {n} of them wrapped already"
    return reason


def reads_wrapped_u(final_u, wrapped, grid_mean, rule=DEFAULT_STOP, sigma_f=None,
                    sigma_f_max=None):
    """Whether :func:`why_not_known` reads the u of the wrapped planes, or its answer is
    decided without them (``final_u`` NaN there): under ``coverage`` an estimate that runs
    into the walls, a fit at sigma_f's upper bound, or a plane left that does not cut it, is
    the reason whatever they are.
    """
    if rule != "coverage":
        return True
    if _fit_reason(sigma_f, grid_mean, sigma_f_max):
        return False
    left = np.asarray(final_u, float)[~np.asarray(wrapped, bool)]
    return bool(np.all(np.isfinite(left)))


def _fit_reason(sigma_f, grid_mean, sigma_f_max):
    """The coverage rule's reasons that need no plane's u ("" if neither holds): an estimate
    that runs into the region's walls, a fit at sigma_f's upper bound (within
    :data:`AT_BOUND`, relative; not checked if either is None)."""
    if not surface_closed(grid_mean):
        return "the estimate runs into the region's walls"
    if sigma_f_max is not None and sigma_f is not None and sigma_f >= sigma_f_max * (
            1.0 - AT_BOUND):
        return "the fit's sigma_f is at its upper bound (an overfit)"
    return ""
