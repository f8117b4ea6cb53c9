"""Noise of the tactile skin: perturbed contact points and contact normals.

The model, per contact (independent across contacts):

- **Position**: ``p' = p + e``, ``e ~ N(0, position_std^2 I_3)`` (metres), isotropic. Each
  coordinate of ``p' - p`` has standard deviation ``position_std``; the distance ``|p' - p|``
  follows a Maxwell (chi, 3 degrees of freedom) law of mean ``2 sqrt(2 / pi) position_std``.
- **Normal**: ``n`` is turned by a random small rotation. A tangent vector ``g`` is drawn as an
  isotropic Gaussian of standard deviation ``normal_std`` (radians) in the plane orthogonal to
  ``n`` (a 3-D Gaussian with its component along ``n`` removed), and ``n`` is moved along the
  great circle toward ``g`` by the angle ``|g|``: ``n' = cos|g| n + sin|g| g / |g|`` (the
  exponential map of the unit sphere). ``n'`` is a unit vector, the rotation axis ``n x g`` is
  uniformly distributed about ``n``, and the angle between ``n`` and ``n'`` is exactly
  Rayleigh-distributed with scale ``normal_std``: mean ``normal_std sqrt(pi / 2)``, RMS
  ``normal_std sqrt(2)``. To first order in ``normal_std`` this is "add ``g`` to ``n`` and
  renormalise" (``n' = (n + g) / |n + g|``); unlike that form it stays exact for large
  ``normal_std``.

Arm points (the robot's proprioception) are left untouched: this is the noise of the skin only.

Random numbers come from a seeded ``numpy.random.Generator``: the same seed gives the same
noise. Both draws (positions, then normals, ``3 k`` normal deviates each) are always taken, even
when a standard deviation is 0, so that switching one noise off does not change the other's
samples. A zero standard deviation returns its input values unchanged (bit for bit).
"""

import dataclasses

import numpy as np

from ..validation import check_points

__all__ = ["perturb_contacts", "perturb_observation"]

#: Largest accepted deviation of an input normal's length from 1.
_UNIT_TOL = 1e-3


#: Offset of the skin-noise generator's seed from the session's seed, so that the noise draws
#: are not those of the session's own generator (initial planes, restarts).
NOISE_SEED_OFFSET = 7919


def noise_rng(seed):
    """The skin-noise generator of a session with ``seed`` (the same in runs and the bench)."""
    return np.random.default_rng(seed + NOISE_SEED_OFFSET)


def _check_std(value, name):
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"Expected {name} >= 0, got {value}")
    return value


def perturb_contacts(points, normals, position_std, normal_std, rng=None):
    """Noisy copies of contact points and their unit normals.

    Parameters
    ----------
    points : array-like, shape (k, 3)
        Contact points (m); k = 0 is allowed.
    normals : array-like, shape (k, 3)
        Unit normals at the contacts (lengths within 1e-3 of 1).
    position_std : float
        Standard deviation (m) of each coordinate of the isotropic Gaussian position noise.
    normal_std : float
        Standard deviation (rad) of the tangent-plane rotation of each normal; the angle
        between a normal and its noisy copy is Rayleigh-distributed with this scale.
    rng : numpy.random.Generator or int or None
        The generator, or a seed for ``numpy.random.default_rng``.

    Returns
    -------
    noisy_points : ndarray, shape (k, 3)
    noisy_normals : ndarray, shape (k, 3)
        Unit vectors. Each output equals its input exactly when its standard deviation is 0.

    Raises
    ------
    ValueError
        If the shapes differ, a value is not finite, a normal is not of unit length or a
        standard deviation is negative.
    """
    p = check_points(points, "points")
    n = check_points(normals, "normals")
    if n.shape != p.shape:
        raise ValueError(f"Expected normals of shape {p.shape}, got {n.shape}")
    position_std = _check_std(position_std, "position_std (m)")
    normal_std = _check_std(normal_std, "normal_std (rad)")
    norm = np.linalg.norm(n, axis=1)
    if np.any(np.abs(norm - 1.0) > _UNIT_TOL):
        raise ValueError(f"Expected unit normals, got norms from {norm.min():.6g} to "
                         f"{norm.max():.6g}")
    rng = np.random.default_rng(rng)
    e = rng.standard_normal(p.shape)
    g = rng.standard_normal(n.shape)
    noisy_p = p + position_std * e if position_std > 0 else p.copy()
    if normal_std == 0:
        return noisy_p, n.copy()
    u = n / norm[:, None]
    g = normal_std * (g - np.sum(g * u, axis=1, keepdims=True) * u)  # tangent-plane Gaussian
    angle = np.linalg.norm(g, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.where(angle[:, None] > 0, g / angle[:, None], 0.0)
    noisy_n = np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * direction
    noisy_n /= np.linalg.norm(noisy_n, axis=1, keepdims=True)
    return noisy_p, noisy_n


def perturb_observation(obs, position_std, normal_std, rng=None):
    """A copy of a wrap observation with noisy contacts (:func:`perturb_contacts`).

    Parameters
    ----------
    obs : posecom.gpis.data.WrapObservation
    position_std : float
        Position noise (m).
    normal_std : float
        Normal noise (rad).
    rng : numpy.random.Generator or int or None

    Returns
    -------
    WrapObservation
        A new observation: contact points and normals perturbed, every other field (plane, arm
        points, completeness) as in ``obs``; ``obs`` itself is not modified.
    """
    p = np.asarray(obs.contact_points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(obs.contact_normals, dtype=np.float64).reshape(-1, 3)
    noisy_p, noisy_n = perturb_contacts(p, n, position_std, normal_std, rng)
    return dataclasses.replace(obs, contact_points=noisy_p, contact_normals=noisy_n)
