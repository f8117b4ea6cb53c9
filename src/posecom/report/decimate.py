"""Making a session small enough for one HTML file: meshes, trajectories, point sets.

Meshes are decimated by vertex clustering: vertices in one cubic cell of a grid merge into
their mean (their per-vertex values, e.g. the posterior std, are averaged too), faces that
collapse are dropped. It keeps every connected piece and the outline of the shape to about
one cell, needs nothing beyond numpy and is deterministic. Lengths are metres.
"""

import numpy as np

#: Cell growth per try while a decimated mesh still has too many faces.
_GROWTH = 1.25


def _cluster(vertices, faces, values, cell):
    """One clustering pass on a grid of ``cell`` (m): (vertices, faces, values)."""
    keys = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, inverse, vertices)
    merged /= counts[:, None]
    merged_values = None
    if values is not None:
        merged_values = np.bincount(inverse, weights=values, minlength=len(counts)) / counts
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    # One copy of each triangle, whatever its winding start (the first copy's winding kept).
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    used = np.unique(f)
    remap = np.full(len(merged), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return (merged[used], remap[f],
            None if merged_values is None else merged_values[used])


def decimate_mesh(vertices, faces, values=None, max_faces=4000):
    """A triangle mesh with at most ``max_faces`` faces, by vertex clustering.

    Parameters
    ----------
    vertices : array-like, shape (v, 3)
    faces : array-like of int, shape (f, 3)
    values : array-like, shape (v,), optional
        A value per vertex (e.g. the posterior std), averaged over each merged cluster.
    max_faces : int
        Face budget (>= 1). A mesh within it is returned as it is.

    Returns
    -------
    vertices : ndarray, shape (v', 3)
    faces : ndarray of int64, shape (f', 3)
    values : ndarray, shape (v',), or None
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    values = None if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
    if max_faces < 1:
        raise ValueError(f"Expected max_faces >= 1, got {max_faces}")
    if len(faces) <= max_faces:
        return vertices, faces, values
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                axis=1).sum()
    # A surface of area A on cells of size h keeps about 2 A / h^2 triangles.
    cell = max(np.sqrt(2.0 * area / max_faces), 1e-9)
    while True:
        v, f, val = _cluster(vertices, faces, values, cell)
        if len(f) <= max_faces:
            return v, f, val
        cell *= _GROWTH


def evenly(count, keep):
    """Indices of ``keep`` items spread evenly over ``count``, the first and last included."""
    if count <= keep:
        return np.arange(count)
    return np.unique(np.round(np.linspace(0, count - 1, max(keep, 2))).astype(np.int64))
