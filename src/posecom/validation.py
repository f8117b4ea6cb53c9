"""``check_*`` validators: raise ``ValueError`` with the expected and the received form."""

import numpy as np


def check_array(a, shape, name="array"):
    """Return ``a`` as a finite float64 array of the given shape.

    Parameters
    ----------
    a : array-like
        The input.
    shape : tuple
        Expected shape; ``None`` entries match any size.
    name : str
        What the array is, for the message.

    Returns
    -------
    a : ndarray
        A float64 copy (or view) of ``a``.
    """
    a = np.asarray(a, dtype=np.float64)
    dims = ", ".join("n" if d is None else str(d) for d in shape)
    expected = f"({dims}{',' if len(shape) == 1 else ''})"
    if a.ndim != len(shape) or any(d is not None and d != s
                                   for d, s in zip(shape, a.shape, strict=True)):
        raise ValueError(f"Expected {name} of shape {expected}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"Expected finite values in {name}, got NaN or inf")
    return a


def check_points(points, name="points"):
    """Return ``points`` as a finite (m, 3) float64 array."""
    return check_array(points, (None, 3), name)


def check_vector(v, name="vector"):
    """Return ``v`` as a finite (3,) float64 array."""
    return check_array(v, (3,), name)


def check_unit_vector(v, name="vector", tol=1e-6):
    """Return ``v`` as a finite (3,) unit vector; raise if its norm is not 1 within ``tol``."""
    v = check_vector(v, name)
    norm = np.linalg.norm(v)
    if abs(norm - 1.0) > tol:
        raise ValueError(f"Expected {name} of unit length, got norm {norm:.6g}")
    return v


def check_transform(T, name="transform"):
    """Return ``T`` as a finite (4, 4) homogeneous transform with a rotation block."""
    T = check_array(T, (4, 4), name)
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) \
            or np.linalg.det(R) < 0:
        raise ValueError(f"Expected {name} to be a rigid transform (rotation and translation)")
    return T
