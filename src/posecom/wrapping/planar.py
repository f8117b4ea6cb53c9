"""Planar kinematics of an arm whose sections all bend in one wrapping plane.

The planner works in the plane's (u, w) coordinates with signed curvature (positive turns left,
toward +w); :meth:`posecom.wrapping.planes.WrapPlane.to_config` converts to (s, kappa, phi). The
base sits at the origin heading along +u. These are the same arcs as
:mod:`posecom.robot.kinematics` (tests check the two against each other), vectorised for speed.
"""

import numpy as np

from ..robot.kinematics import arc_displacement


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
    headings = np.concatenate([[0.0], np.cumsum(kappa * s)])
    a, b = arc_displacement(s, kappa)
    c, si = np.cos(headings[:-1]), np.sin(headings[:-1])
    steps = np.column_stack([c * a - si * b, si * a + c * b])
    points = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    return points, headings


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
    bounds = np.concatenate([[0.0], np.cumsum(s)])
    section = np.clip(np.searchsorted(bounds, sigma, side="right") - 1, 0, len(s) - 1)
    local = sigma - bounds[section]
    k = kappa[section]
    a, b = arc_displacement(local, k)
    h0 = headings[section]
    c, si = np.cos(h0), np.sin(h0)
    points = starts[section] + np.column_stack([c * a - si * b, si * a + c * b])
    return points, h0 + k * local, section
