"""Constrained inverse kinematics of one section: (s, kappa) from its start frame and a target.

An arc that leaves the origin tangent to +a and ends at (a, b) has chord c = |(a, b)|, chord
angle beta = atan2(b, a), turning angle 2 beta, curvature 2 sin(beta) / c and length
c beta / sin(beta). When that lies outside the bounds, the section takes the admissible
(s, kappa) whose end point is closest to the target (the constrained IK of the paper's [28]):
the minimum lies on an edge of the (s, kappa) box, and each edge is searched in closed form
(kappa fixed: the end point runs on a circle) or by a sampled 1-D search refined by Newton steps
(s fixed).
"""

import numpy as np

from .kinematics import arc_displacement


def arc_through(a, b):
    """Unconstrained planar arc to (a, b): signed curvature and length.

    Parameters
    ----------
    a, b : float
        Target in the section's start frame: forward and lateral (left positive) (m).

    Returns
    -------
    s, kappa : float
        Length (m) and signed curvature (1/m). The turning angle is below 2 pi.
    """
    c = np.hypot(a, b)
    if c == 0.0:
        return 0.0, 0.0
    beta = np.arctan2(b, a)
    # c beta / sin beta with the beta -> 0 limit: np.sinc(x) = sin(pi x) / (pi x).
    return c / np.sinc(beta / np.pi), 2.0 * np.sin(beta) / c


def _closest_on_fixed_curvature(a, b, kappa, s_min, s_max):
    """Best s in [s_min, s_max] for a fixed nonzero curvature: end points lie on a circle."""
    # Circle centre (0, 1/kappa); the end point at arc length s has angle kappa s around it.
    r = 1.0 / kappa
    angle = np.arctan2(a, np.sign(r) * (r - b))  # polar angle of the target about the centre
    s_star = (angle % (2 * np.pi)) / abs(kappa)
    candidates = np.array([s_min, s_max, np.clip(s_star, s_min, s_max),
                           np.clip(s_star - 2 * np.pi / abs(kappa), s_min, s_max)])
    pa, pb = arc_displacement(candidates, kappa)
    best = np.argmin((pa - a) ** 2 + (pb - b) ** 2)
    return candidates[best]


def _closest_on_fixed_length(a, b, s, kappa_max, samples=48):
    """Best kappa in [-kappa_max, kappa_max] for a fixed length, by sampling then Newton."""
    ks = np.linspace(-kappa_max, kappa_max, samples)
    pa, pb = arc_displacement(s, ks)
    k = ks[np.argmin((pa - a) ** 2 + (pb - b) ** 2)]
    h = 1e-6 * max(kappa_max, 1.0)
    for _ in range(4):
        # Newton on f(k) = |p(k) - t|^2 with central differences (cheap, smooth in k).
        f0, fp, fm = (np.sum((np.array(arc_displacement(s, kk)) - (a, b)) ** 2)
                      for kk in (k, k + h, k - h))
        d2 = (fp - 2 * f0 + fm) / h ** 2
        if d2 <= 0:
            break
        k = float(np.clip(k - (fp - fm) / (2 * h) / d2, -kappa_max, kappa_max))
    return k


def planar_section_ik(a, b, s_min, s_max, kappa_max):
    """Admissible (s, kappa) whose end point is closest to the target (a, b).

    Parameters
    ----------
    a, b : float
        Target in the section's start frame (m).
    s_min, s_max : float
        Length bounds (m).
    kappa_max : float
        Bound on |kappa| (1/m).

    Returns
    -------
    s, kappa : float
        Length and signed curvature within the bounds.
    exact : bool
        True if the end point reaches the target (no bound active).
    """
    s, kappa = arc_through(a, b)
    if s_min <= s <= s_max and abs(kappa) <= kappa_max:
        return float(s), float(kappa), True
    candidates = []
    for k in (kappa_max, -kappa_max):
        candidates.append((_closest_on_fixed_curvature(a, b, k, s_min, s_max), k))
    for s_edge in (s_min, s_max):
        candidates.append((s_edge, _closest_on_fixed_length(a, b, s_edge, kappa_max)))
    cs = np.array([c[0] for c in candidates])
    ck = np.array([c[1] for c in candidates])
    pa, pb = arc_displacement(cs, ck)
    best = int(np.argmin((pa - a) ** 2 + (pb - b) ** 2))
    return float(cs[best]), float(ck[best]), False


def section_ik(start_frame, target, s_bounds, kappa_max):
    """Constrained IK of one section in 3-D.

    Parameters
    ----------
    start_frame : array-like, shape (4, 4)
        The section's base frame (local z tangent to the backbone).
    target : array-like, shape (3,)
        Desired end point in the same (world) frame (m).
    s_bounds : tuple of float
        (s_min, s_max) in m.
    kappa_max : float
        Upper bound on curvature (1/m).

    Returns
    -------
    section : ndarray, shape (3,)
        (s, kappa, phi) with kappa >= 0 and phi in (-pi, pi].
    exact : bool
        True if the target is reached within the bounds.
    """
    T = np.asarray(start_frame, float)
    q = T[:3, :3].T @ (np.asarray(target, float) - T[:3, 3])
    lateral = np.hypot(q[0], q[1])
    phi = float(np.arctan2(q[1], q[0])) if lateral > 0 else 0.0
    s, kappa, exact = planar_section_ik(q[2], lateral, s_bounds[0], s_bounds[1], kappa_max)
    if kappa < 0:  # bend the other way: same plane, opposite side
        kappa, phi = -kappa, phi + np.pi
    if phi > np.pi:
        phi -= 2 * np.pi
    return np.array([s, kappa, phi]), exact
