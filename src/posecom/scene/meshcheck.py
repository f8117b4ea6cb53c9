"""Checks that a user mesh can be an object: not flat, and its faces turned outward.

- A mesh of fewer than :data:`MIN_FACES` faces, or whose vertices lie within
  :data:`FLAT_RATIO` of its size from one plane (a sheet, a single triangle), bounds no
  volume: the arm has nothing to wrap around and IoU is undefined. Refused (MeshError).
- A closed (watertight) mesh whose signed volume is negative has its faces wound inward, so
  every inside test (IoU, evaluation) sees it inside out: its faces are turned outward, with
  a :class:`~posecom.errors.MeshWarning`. An open mesh is kept as it is.
"""

import warnings

import numpy as np
import trimesh

from ..errors import MeshError, MeshWarning

#: Fewest faces of a surface that can bound a volume (a tetrahedron).
MIN_FACES = 4
#: Smallest ratio of the thinnest to the widest principal extent of an object's vertices.
FLAT_RATIO = 1e-3


def check_solid(vertices, faces, path):
    """Refuse a flat mesh; return the faces of a closed inside-out mesh turned outward.

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int, shape (F, 3)
    path : str or Path
        The file, for the messages.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int, shape (F, 3)
        Wound outward if the mesh is closed.
    """
    v, f = np.asarray(vertices, float), np.asarray(faces, np.int64)
    if len(f) < MIN_FACES:
        raise MeshError(f"mesh file {path} has {len(f)} face(s): it bounds no volume; an "
                        f"object must be a solid's surface (at least {MIN_FACES} faces)")
    centred = v - v.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)
    if spread[-1] <= FLAT_RATIO * spread[0]:
        raise MeshError(f"mesh file {path} is flat (a sheet: its vertices lie in one plane); "
                        f"an object must be a solid's surface, e.g. a closed mesh")
    mesh = trimesh.Trimesh(v, f, process=False)
    if mesh.is_watertight and mesh.volume < 0:
        warnings.warn(f"mesh file {path}: its faces were wound inward (negative volume); "
                      f"turned them outward", MeshWarning, stacklevel=3)
        f = f[:, ::-1].copy()
    return v, f
