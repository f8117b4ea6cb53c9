"""Planar kinematics of an arm whose sections all bend in one wrapping plane.

The planner works in the plane's (u, w) coordinates with signed curvature (positive turns left,
toward +w); :meth:`posecom.wrapping.planes.WrapPlane.to_config` converts to (s, kappa, phi). The
base sits at the origin heading along +u. These are the same arcs as
:mod:`posecom.robot.kinematics` (tests check the two against each other), vectorised for speed:
the planner evaluates thousands of them per wrap.
"""

import numpy as np


def arc_displacement(s, kappa):
    """End point of an arc from the origin heading along +a, as (forward, lateral) arrays.

    The half-angle forms s sinc(x/2) cos(x/2) = sin(x) / kappa and
    s (x/2) sinc(x/2)^2 = (1 - cos x) / kappa, x = kappa s, need one sine, one cosine and one
    division, are exact at kappa = 0 and lose no digits near it: the same arcs as
    :func:`posecom.robot.kinematics.arc_displacement` (to rounding), without the overhead of
    ``np.sinc``.

    Parameters
    ----------
    s, kappa : array-like
        Arc lengths (m) and signed curvatures (1/m); they broadcast.

    Returns
    -------
    a, b : ndarray
        Forward and lateral displacement (m).
    """
    s = np.asarray(s, dtype=float)
    half = 0.5 * np.asarray(kappa, dtype=float) * s
    sinc = np.ones_like(half)
    np.divide(np.sin(half), half, out=sinc, where=half != 0.0)
    ss = s * sinc
    return ss * np.cos(half), ss * half * sinc


def section_starts(s, kappa):
    """Start point and heading of every section, plus the tip.

    Parameters
    ----------
    s, kappa : ndarray, shape (n,)
        Lengths (m) and signed curvatures (1/m).

    Returns
    -------
    points : ndarray, shape (n + 1, 2)
        ``points[i]`` starts section i; ``points[n]`` is the tip.
    headings : ndarray, shape (n + 1,)
        Tangent angle from +u (rad) at those points.
    """
    headings = np.zeros(len(s) + 1)
    np.cumsum(kappa * s, out=headings[1:])
    a, b = arc_displacement(s, kappa)
    c, si = np.cos(headings[:-1]), np.sin(headings[:-1])
    points = np.zeros((len(s) + 1, 2))
    np.cumsum(c * a - si * b, out=points[1:, 0])
    np.cumsum(si * a + c * b, out=points[1:, 1])
    return points, headings


def section_bounds(s):
    """Arc length from the base to every section start, plus the tip, shape (n + 1,)."""
    bounds = np.zeros(len(s) + 1)
    np.cumsum(s, out=bounds[1:])
    return bounds


def section_index(bounds, sigma):
    """Section (0-based) holding each arc length ``sigma``; a section start belongs to it."""
    return np.clip(np.searchsorted(bounds, sigma, side="right") - 1, 0, len(bounds) - 2)


def taxel_arcs(length, spacing):
    """Arc lengths of the taxels of an arm ``length`` long: every ``spacing``, plus the tip."""
    return np.append(np.arange(0.0, length - 0.25 * spacing, spacing), length)


def planar_backbone(s, kappa, sigma):
    """Points, headings and section index at arc lengths ``sigma`` from the base.

    Parameters
    ----------
    s, kappa : ndarray, shape (n,)
    sigma : ndarray, shape (k,)
        Arc lengths in [0, sum(s)].

    Returns
    -------
    points : ndarray, shape (k, 2)
    headings : ndarray, shape (k,)
    section : ndarray of int, shape (k,)
    """
    starts, headings = section_starts(s, kappa)
    bounds = section_bounds(s)
    section = section_index(bounds, sigma)
    local = sigma - bounds[section]
    k = kappa[section]
    a, b = arc_displacement(local, k)
    h0 = headings[section]
    c, si = np.cos(h0), np.sin(h0)
    points = np.empty((len(sigma), 2))
    points[:, 0] = starts[section, 0] + (c * a - si * b)
    points[:, 1] = starts[section, 1] + (si * a + c * b)
    return points, h0 + k * local, section
