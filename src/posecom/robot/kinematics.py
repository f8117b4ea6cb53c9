"""Constant-curvature kinematics of an n-section continuum arm (paper section 2).

A configuration is an array of shape (n, 3) of rows (s, kappa, phi): section length (m),
curvature (1/m, >= 0) and bending-plane orientation (rad). Each section's frame sits at its base
point with the local z axis tangent to the backbone; the section bends toward
(cos phi, sin phi, 0) of that frame (Webster & Jones 2010):

    T(s, kappa, phi) = Rz(phi) . [Ry(kappa s), p] . Rz(-phi),
    p = ((1 - cos kappa s) / kappa, 0, sin kappa s / kappa).

Sections chain by multiplication, so each phi is relative to the previous section's end frame.
The translation uses sinc forms, which are exact and smooth through kappa = 0 (no branch):
(1 - cos x) / kappa = s (x/2) sinc(x/2)^2 and sin x / kappa = s sinc(x), with x = kappa s.
"""

import numpy as np

from ..validation import check_array, check_transform


def _sinc(x):
    """sin(x) / x, exact at 0 (numpy's sinc is the normalised one)."""
    return np.sinc(np.asarray(x) / np.pi)


def arc_displacement(s, kappa):
    """In-plane end point of an arc that starts at the origin heading along +a.

    Parameters
    ----------
    s : array-like, shape (...)
        Arc length (m).
    kappa : array-like, shape (...)
        Signed curvature (1/m); positive bends toward +b.

    Returns
    -------
    a, b : ndarray, shape (...)
        Forward and lateral displacement (m).
    """
    s = np.asarray(s, dtype=float)
    x = np.asarray(kappa, dtype=float) * s
    return s * _sinc(x), s * 0.5 * x * _sinc(0.5 * x) ** 2


def check_config(config, n_sections=None):
    """Return ``config`` as a finite (n, 3) array of (s, kappa, phi) rows.

    Raises
    ------
    ValueError
        If the shape is wrong, a value is not finite, a length is not positive or a curvature
        is negative.
    """
    config = check_array(config, (n_sections, 3), "configuration")
    if np.any(config[:, 0] <= 0):
        raise ValueError(f"Expected section lengths s > 0, got {config[:, 0].tolist()}")
    if np.any(config[:, 1] < 0):
        raise ValueError(f"Expected curvatures kappa >= 0, got {config[:, 1].tolist()}")
    return config


def section_transform(s, kappa, phi):
    """Homogeneous transform from a section's base frame to its end frame.

    Parameters
    ----------
    s, kappa, phi : float or array-like, shape (...)
        Length (m), curvature (1/m) and orientation (rad).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
    """
    s, kappa, phi = np.broadcast_arrays(
        np.asarray(s, float), np.asarray(kappa, float), np.asarray(phi, float))
    theta = kappa * s
    a, b = arc_displacement(s, kappa)
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    T = np.zeros(s.shape + (4, 4))
    # Rz(phi) Ry(theta) Rz(-phi), written out.
    T[..., 0, 0] = cp * cp * ct + sp * sp
    T[..., 0, 1] = cp * sp * (ct - 1.0)
    T[..., 0, 2] = cp * st
    T[..., 1, 0] = cp * sp * (ct - 1.0)
    T[..., 1, 1] = sp * sp * ct + cp * cp
    T[..., 1, 2] = sp * st
    T[..., 2, 0] = -cp * st
    T[..., 2, 1] = -sp * st
    T[..., 2, 2] = ct
    T[..., 0, 3] = cp * b
    T[..., 1, 3] = sp * b
    T[..., 2, 3] = a
    T[..., 3, 3] = 1.0
    return T


def forward_kinematics(config, base=None):
    """Frames of every section, base first.

    Parameters
    ----------
    config : array-like, shape (n, 3)
        Rows (s, kappa, phi).
    base : array-like, shape (4, 4), optional
        Pose of the arm base in the world; identity if omitted.

    Returns
    -------
    frames : ndarray, shape (n + 1, 4, 4)
        ``frames[0]`` is the base, ``frames[i]`` the end frame of section i.
    """
    config = check_config(config)
    base = np.eye(4) if base is None else check_transform(base, "base")
    local = section_transform(config[:, 0], config[:, 1], config[:, 2])
    frames = np.empty((len(config) + 1, 4, 4))
    frames[0] = base
    for i, T in enumerate(local):
        frames[i + 1] = frames[i] @ T
    return frames


def arc_lengths_of_sections(config):
    """Cumulative arc length at each section boundary, shape (n + 1,), starting at 0."""
    config = check_config(config)
    return np.concatenate([[0.0], np.cumsum(config[:, 0])])


def backbone(config, arc_length, base=None):
    """Backbone points and unit tangents at the given arc lengths from the base.

    Parameters
    ----------
    config : array-like, shape (n, 3)
    arc_length : array-like, shape (k,)
        Arc lengths in [0, total length] (m); values outside are clipped.
    base : array-like, shape (4, 4), optional

    Returns
    -------
    points : ndarray, shape (k, 3)
    tangents : ndarray, shape (k, 3)
        Unit backbone tangents (the local z axis).
    section : ndarray of int, shape (k,)
        Index (0-based) of the section each point lies on.
    """
    config = check_config(config)
    frames = forward_kinematics(config, base)
    bounds = arc_lengths_of_sections(config)
    sigma = np.clip(np.atleast_1d(np.asarray(arc_length, float)), 0.0, bounds[-1])
    section = np.clip(np.searchsorted(bounds, sigma, side="right") - 1, 0, len(config) - 1)
    local = section_transform(sigma - bounds[section], config[section, 1], config[section, 2])
    world = frames[section] @ local
    return world[:, :3, 3], world[:, :3, 2], section


def sample_backbone(config, spacing, base=None):
    """Backbone samples every ``spacing`` metres from the base to the tip (tip included).

    Returns
    -------
    points, tangents, section, arc_length : ndarrays of shape (k, 3), (k, 3), (k,), (k,)
    """
    if not spacing > 0:
        raise ValueError(f"Expected spacing > 0, got {spacing}")
    total = arc_lengths_of_sections(config)[-1]
    count = int(np.ceil(total / spacing - 1e-9)) + 1
    sigma = np.linspace(0.0, total, count)
    points, tangents, section = backbone(config, sigma, base)
    return points, tangents, section, sigma


def section_samples(configs, steps, base=None):
    """Backbone points of many configurations at once, ``steps`` equal steps along each
    section (its end included, its start left out: the previous section's end, or the base).

    The batched form of :func:`backbone` at those arc lengths: one chain of section transforms
    (as :func:`forward_kinematics`) over all configurations, for a trajectory of tens of them.

    Parameters
    ----------
    configs : array-like, shape (k, n, 3)
        Rows (s, kappa, phi) of k configurations of n sections.
    steps : int
        Samples per section, >= 1.
    base : array-like, shape (4, 4), optional

    Returns
    -------
    points : ndarray, shape (k, n, steps, 3)
        Section i's samples at arc lengths s_i j / steps, j = 1..steps, from its base (m).
    """
    q = np.asarray(configs, float)
    s, kappa, phi = q[..., 0], q[..., 1], q[..., 2]  # (k, n) each
    ends = section_transform(s, kappa, phi)
    base = np.eye(4) if base is None else check_transform(base, "base")
    frames = [np.broadcast_to(base, ends[:, 0].shape)]
    for i in range(q.shape[1] - 1):  # each section's base frame: the chain of the ones before
        frames.append(frames[-1] @ ends[:, i])
    t = np.arange(1, steps + 1) / steps
    along = section_transform(s[..., None] * t, kappa[..., None], phi[..., None])
    return (np.stack(frames, axis=1)[:, :, None] @ along)[..., :3, 3]
