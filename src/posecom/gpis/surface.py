"""The estimated shape: the GPIS zero-mean isosurface and plane uncertainty (paper 3.3, 3.4).

The estimator is duck-typed: any object with ``predict(X, return_std=False)`` returning the
posterior mean, or ``(mean, std)`` with ``return_std=True``, for ``X`` of shape (k, 3). The GPIS
mean is negative inside the object and positive outside; all lengths are metres in the world frame
(z up, table z = 0).
"""

import dataclasses
from dataclasses import dataclass

import numpy as np
from skimage.measure import marching_cubes

from posecom.gpis.gridsum import grid_point_array
from posecom.region import DEFAULT_REGION, check_region
from posecom.validation import check_points, check_unit_vector, check_vector

#: Default grid step (m). 4 mm gives 26 x 26 x 21 = 14 196 grid points over the default region:
#: a mean-only evaluation with m = 1000 training points is one 14 k x 1 k kernel product (0.2-0.4 s
#: measured on a shared 2-core machine), marching cubes a few ms, and the surface lies within
#: 0.1 mm of a 3 cm sphere, resolving centimetre features (the arm is 5 mm wide, sections 2-15 cm).
#: Each halving costs 8x; pass a smaller ``step`` for figures.
DEFAULT_GRID_STEP = 0.004

#: Largest grid accepted by :func:`grid_points` (points); beyond it memory and time blow up.
MAX_GRID_POINTS = 5_000_000

#: Grid values exactly 0 become this (count as outside), so marching cubes is well defined.
ZERO_NUDGE = 1e-12

#: Rows per ``predict`` call: the k x m kernel block of a chunk stays near 100 MB for m = 1500,
#: however fine the grid.
PREDICT_CHUNK = 8192


@dataclass(frozen=True, eq=False)
class Isosurface:
    """The zero-mean isosurface of a GPIS on a grid.

    Attributes
    ----------
    vertices : ndarray, shape (v, 3)
        Vertex positions in world metres; (0, 3) when the surface is empty.
    faces : ndarray of int, shape (f, 3)
        Vertex indices per triangle, wound so normals point outward (toward increasing mean).
    std : ndarray, shape (v,)
        Posterior standard deviation at each vertex.
    grid_mean : ndarray, shape (nx, ny, nz)
        Posterior mean on the grid (before the zero nudge).
    region : ndarray, shape (3, 2)
        Query region, rows (min, max) per axis.
    step : float
        Requested grid step (m).
    spacing : ndarray, shape (3,)
        Actual grid spacing per axis (m), at most ``step``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    std: np.ndarray
    grid_mean: np.ndarray
    region: np.ndarray
    step: float
    spacing: np.ndarray

    @classmethod
    def without_surface(cls, grid_mean, region, step):
        """An isosurface with no vertices over ``grid_mean``'s grid (nothing crosses 0)."""
        region = np.asarray(region, dtype=np.float64)
        spacing = (region[:, 1] - region[:, 0]) / (np.asarray(grid_mean.shape) - 1)
        return cls(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0), grid_mean,
                   region, step, spacing)

    @property
    def empty(self):
        """bool: True when the mean has no zero crossing in the region (no vertices)."""
        return self.vertices.shape[0] == 0

    @property
    def has_std(self):
        """bool: False when the vertex std was not computed (``vertex_std=False``)."""
        return not (len(self.std) and np.isnan(self.std[0]))

    def with_std(self, estimator):
        """This isosurface with the vertex std of ``estimator`` (itself if it has one)."""
        if self.has_std:
            return self
        _, std = _predict(estimator, self.vertices, True)
        return dataclasses.replace(self, std=std)


def vertex_std(estimator, vertices):
    """Posterior std (units of y) at points, shape (k,): the std an isosurface's vertices get."""
    return _predict(estimator, check_points(vertices, "vertices"), True)[1]


def _check_step(step, name="step"):
    step = float(step)
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"Expected {name} > 0 (m), got {step}")
    return step


def grid_points(region=DEFAULT_REGION, step=DEFAULT_GRID_STEP):
    """Regular grid over a region, both ends of every axis included.

    Parameters
    ----------
    region : array-like, shape (3, 2)
        Rows (min, max) per axis, metres.
    step : float
        Largest grid spacing (m); axis i has ``ceil(extent_i / step) + 1`` points.

    Returns
    -------
    points : ndarray, shape (nx * ny * nz, 3)
        Grid points in C order of ``shape`` (index ``(i, j, k)`` is row ``(i * ny + j) * nz + k``).
    shape : tuple of int
        ``(nx, ny, nz)``.
    """
    axes = grid_axes(region, step)
    return grid_point_array(axes), tuple(a.size for a in axes)


def grid_axes(region=DEFAULT_REGION, step=DEFAULT_GRID_STEP):
    """The coordinates (m) of :func:`grid_points` per axis: three increasing 1-D arrays."""
    region = check_region(region)
    step = _check_step(step)
    extent = region[:, 1] - region[:, 0]
    # The small slack keeps e.g. 0.1 / 0.004 = 25.000000000000004 from becoming 27 points.
    # (two points at least: marching cubes needs a cube, whose side is then the extent)
    counts = np.maximum(np.ceil(extent / step - 1e-9).astype(np.int64) + 1, 2)
    total = int(np.prod(counts))
    if total > MAX_GRID_POINTS:
        raise ValueError(f"Expected at most {MAX_GRID_POINTS} grid points, got {total} "
                         f"(shape {tuple(counts.tolist())}); use a larger step than {step} m")
    return [np.linspace(lo, hi, n) for (lo, hi), n in zip(region, counts, strict=True)]


def _predict_chunk(estimator, points, return_std):
    out = estimator.predict(points, return_std=return_std)
    mean, std = out if return_std else (out, None)
    k = points.shape[0]
    mean = np.asarray(mean, dtype=np.float64).reshape(-1)
    if mean.shape != (k,) or not np.all(np.isfinite(mean)):
        raise ValueError(f"Expected a finite predicted mean of shape ({k},), got {mean.shape}")
    if std is None:
        return mean, None
    std = np.asarray(std, dtype=np.float64).reshape(-1)
    if std.shape != (k,) or not np.all(np.isfinite(std)):
        raise ValueError(f"Expected a finite predicted std of shape ({k},), got {std.shape}")
    return mean, std


def _predict(estimator, points, return_std):
    """``estimator.predict`` in chunks of ``PREDICT_CHUNK`` rows, outputs checked."""
    if points.shape[0] == 0:
        return (np.zeros(0), np.zeros(0)) if return_std else np.zeros(0)
    parts = [_predict_chunk(estimator, points[i:i + PREDICT_CHUNK], return_std)
             for i in range(0, points.shape[0], PREDICT_CHUNK)]
    mean = np.concatenate([m for m, _ in parts])
    return (mean, np.concatenate([s for _, s in parts])) if return_std else mean


def _grid_mean(estimator, axes, shape):
    """The mean on the grid: by ``estimator.predict_grid(axes)`` where it has one (the GPIS
    models' separable product), else by ``predict`` on the grid's points; checked."""
    if not hasattr(estimator, "predict_grid"):
        return _predict(estimator, grid_point_array(axes), False).reshape(shape)
    mean = np.asarray(estimator.predict_grid(axes), dtype=np.float64)
    if mean.shape != shape or not np.all(np.isfinite(mean)):
        raise ValueError(f"Expected a finite grid mean of shape {shape}, got {mean.shape}")
    return mean


def supported_components(vertices, faces, support, radius):
    """Keep the connected components of a mesh that pass within ``radius`` of a support point.

    With a zero prior mean, the GPIS mean decays to 0 far from all data, so marching cubes also
    finds sheets there (the prior showing through, std close to sigma_f); they are no estimate
    of the object. The components that pass near a contact point (where y = 0 was observed) are.

    Parameters
    ----------
    vertices : ndarray, shape (v, 3)
    faces : ndarray of int, shape (f, 3)
    support : ndarray, shape (k, 3)
        Points known to be on the surface (the contacts).
    radius : float
        A component is kept if any of its vertices is within this distance of a support point.

    Returns
    -------
    keep_vertices : ndarray of bool, shape (v,)
    vertices, faces : ndarray
        The kept mesh, faces re-indexed.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    v = len(vertices)
    if v == 0 or len(support) == 0:
        return np.zeros(v, bool), vertices[:0], faces[:0]
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(v, v))
    _, label = connected_components(graph, directed=False)
    near = cKDTree(np.asarray(support, float)).query(vertices, distance_upper_bound=radius)[0]
    keep_labels = np.unique(label[np.isfinite(near)])
    keep = np.isin(label, keep_labels)
    index = np.full(v, -1)
    index[keep] = np.arange(np.count_nonzero(keep))
    kept_faces = index[faces[np.all(keep[faces], axis=1)]]
    return keep, vertices[keep], kept_faces


def extract_isosurface(estimator, region=DEFAULT_REGION, step=DEFAULT_GRID_STEP, support=None,
                       support_radius=None, vertex_std=True, closed_floor=False):
    """Zero-mean isosurface of an estimator over a region, with the posterior std at its vertices.

    Parameters
    ----------
    estimator : object
        Has ``predict(X, return_std=...)``: the mean on the grid (or ``predict_grid(axes)``
        where it has one), then calls with std on the vertices (``PREDICT_CHUNK`` rows at
        most per call).
    region : array-like, shape (3, 2)
        Query region, rows (min, max) per axis.
    step : float
        Largest grid spacing (m).
    support : array-like, shape (k, 3), optional
        Contact points: only the surface components that pass near them are kept
        (:func:`supported_components`); all components if omitted.
    support_radius : float, optional
        Distance for ``support``; default twice the largest grid spacing.
    vertex_std : bool
        Predict the std at the vertices; if False it is NaN (:meth:`Isosurface.with_std`
        adds it later), which saves a (v x m) triangular solve when only the plane cuts need
        the std.
    closed_floor : bool
        The region's floor is the table the object rests on: where the estimate reaches it
        (mean < 0 on the floor), the surface is closed there by the table plane, as the object
        is, instead of left open at the grid's edge.

    Returns
    -------
    Isosurface
        Empty (``empty`` is True, no vertices or faces) when the mean does not change sign on the
        grid (or no component is supported). Grid values exactly 0 count as outside (nudged
        to ``ZERO_NUDGE``), so a mean that only touches 0 gives an empty surface too.
    """
    region = check_region(region)
    step = _check_step(step)
    axes = grid_axes(region, step)
    shape = tuple(a.size for a in axes)
    spacing = (region[:, 1] - region[:, 0]) / (np.asarray(shape) - 1)
    grid_mean = _grid_mean(estimator, axes, shape)
    # marching_cubes works in float32: nudge after the cast so no value is exactly the level.
    volume = grid_mean.astype(np.float32)
    volume[volume == 0] = np.float32(ZERO_NUDGE)
    if volume.min() > 0 or volume.max() < 0:
        return Isosurface.without_surface(grid_mean, region, step)
    # With 'descent' skimage winds faces so that right-hand normals point toward increasing values
    # (its docs speak of a left-hand rule), i.e. outward here; the tests check the signed volume.
    origin = region[:, 0].copy()
    if closed_floor:  # one layer of "outside" below the floor, then the cap moved onto it
        volume = np.concatenate([np.ones_like(volume[:, :, :1]), volume], axis=2)
        origin[2] -= spacing[2]
    verts, faces, _, _ = marching_cubes(volume, level=0.0, spacing=tuple(spacing),
                                        gradient_direction="descent", allow_degenerate=False)
    vertices = verts.astype(np.float64) + origin
    if closed_floor:
        np.maximum(vertices[:, 2], region[2, 0], out=vertices[:, 2])
    faces = faces.astype(np.int64)
    if support is not None:
        radius = 2.0 * float(spacing.max()) if support_radius is None else float(support_radius)
        _, vertices, faces = supported_components(vertices, faces,
                                                  check_points(support, "support"), radius)
        if len(vertices) == 0:
            return Isosurface.without_surface(grid_mean, region, step)
    if vertex_std:
        _, std = _predict(estimator, vertices, True)
    else:
        std = np.full(len(vertices), np.nan)
    return Isosurface(vertices, faces, std, grid_mean, region, step, spacing)


def plane_cut(vertices, faces, plane_point, plane_normal, spacing, return_lengths=False):
    """Points sampled along the intersection of a triangle mesh with a plane.

    Every cut triangle gives one segment, split into ``ceil(length / spacing)`` equal pieces
    (at least one). The pieces are binned in cubes of side ``spacing`` (anchored at the
    origin); each cube gives one sample, the length-weighted centroid of its pieces' midpoints,
    standing for all the cut length in the cube (the midpoint rule of the integral along the
    cut, per cube). So the samples are about ``spacing`` apart however finely the mesh is
    triangulated (a marching-cubes mesh cuts into segments of a fraction of its step), every
    piece of the cut is counted once, and a sample is within the sagitta of the cut's curve
    (spacing^2 / 8 r at radius of curvature r: 0.2 mm at 8 mm and r = 4 cm) of the mesh.

    Parameters
    ----------
    vertices : array-like, shape (v, 3)
    faces : array-like of int, shape (f, 3)
    plane_point : array-like, shape (3,)
        A point of the plane.
    plane_normal : array-like, shape (3,)
        Unit normal of the plane.
    spacing : float
        Side (m) of the cubes in which the cut is sampled once.
    return_lengths : bool
        Also return the length of cut each sample stands for (they sum to the cut's length).

    Returns
    -------
    points : ndarray, shape (k, 3)
        On the plane; (0, 3) when the plane does not cut the mesh.
    lengths : ndarray, shape (k,)
        Only with ``return_lengths``: arc length (m) of each sample's piece.
    """
    vertices = check_points(vertices, "vertices")
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    p0 = check_vector(plane_point, "plane_point")
    n = check_unit_vector(plane_normal, "plane_normal")
    spacing = _check_step(spacing, "spacing")
    if faces.size and (faces.min() < 0 or faces.max() >= vertices.shape[0]):
        raise ValueError(f"Expected face indices in [0, {vertices.shape[0]}), got out of range")
    d = (vertices - p0) @ n
    side = d > 0  # a vertex on the plane (d == 0) counts as below it
    fs = side[faces]
    cut = fs.any(axis=1) & ~fs.all(axis=1)
    tri, fs = faces[cut], fs[cut]
    # The lone vertex is on the other side from the other two; the cut crosses its two edges.
    lone = np.argmax(fs != (fs.sum(axis=1, keepdims=True) >= 2), axis=1)
    rows = np.arange(tri.shape[0])
    a = tri[rows, lone]
    ends = []
    for shift in (1, 2):
        b = tri[rows, (lone + shift) % 3]
        t = d[a] / (d[a] - d[b])
        end = vertices[a] + t[:, None] * (vertices[b] - vertices[a])
        ends.append(end - ((end - p0) @ n)[:, None] * n)  # remove rounding off the plane
    start, stop = ends
    length = np.linalg.norm(stop - start, axis=1)
    pieces = np.maximum(1, np.ceil(length / spacing - 1e-9)).astype(np.int64)
    seg = np.repeat(rows, pieces)
    offset = np.cumsum(pieces) - pieces
    frac = (np.arange(seg.size) - offset[seg] + 0.5) / pieces[seg]
    points, lengths = _one_per_cube(start[seg] + frac[:, None] * (stop[seg] - start[seg]),
                                    (length / pieces)[seg], spacing)
    return (points, lengths) if return_lengths else points


def _one_per_cube(points, lengths, side):
    """Per cube of ``side``: the length-weighted centroid of its pieces and their total length."""
    if len(points) == 0:
        return points, lengths
    _, cube = np.unique(np.floor(points / side).astype(np.int64), axis=0, return_inverse=True)
    cube = cube.reshape(-1)
    # Weights never all zero (pieces of zero length where a vertex lies on the plane): a cube
    # of only those gets their plain centroid; the tiny weight changes no other sum.
    w = lengths + np.finfo(float).tiny
    centroid = np.column_stack([np.bincount(cube, weights=w * points[:, k])
                                for k in range(3)]) / np.bincount(cube, weights=w)[:, None]
    return centroid, np.bincount(cube, weights=lengths)


def _weighted_means(values, weights, counts):
    """Means of consecutive groups of ``counts`` values, weighted; NaN for empty groups."""
    group = np.repeat(np.arange(len(counts)), counts)
    with np.errstate(invalid="ignore", divide="ignore"):
        weighted = np.bincount(group, values * weights, len(counts)) / np.bincount(
            group, weights, len(counts))
        plain = np.bincount(group, values, len(counts)) / counts
    # All pieces of zero length (the plane only touches the mesh at a vertex): the plain mean.
    return np.where(np.isfinite(weighted), weighted, plain)


def plane_uncertainties(estimator, isosurface, planes, spacing=None):
    """Uncertainty ``u`` of several planes with one batched ``predict`` (chunked if large).

    Parameters
    ----------
    estimator : object
        Has ``predict(X, return_std=True)``.
    isosurface : Isosurface
    planes : sequence of (point, normal)
        Each a point (3,) and a unit normal (3,).
    spacing : float, optional
        Sample spacing along the cuts (m, :func:`plane_cut`), at most half the estimator's
        length scale ``length_scale_``; default the isosurface's grid step. u of cubes of 4-8 mm
        was within 0.003 sigma_f of u of 2 mm cubes on four sessions' estimates
        (``benchmarks/bench_cut.py``; docs/estimation.md, "Speed").

    Returns
    -------
    u : ndarray, shape (len(planes),)
        As :func:`plane_uncertainty`; NaN where the plane does not cut the isosurface.
    counts : ndarray of int, shape (len(planes),)
        Number of cut points per plane (0 where ``u`` is NaN).
    """
    # The std varies on the scale of l: two cubes per l at least.
    spacing = min(isosurface.step if spacing is None else spacing,
                  0.5 * getattr(estimator, "length_scale_", np.inf))
    # Planes of the same point and normal (one plane's two wrapping directions) have the same
    # cut: its std is predicted once (a triangular solve per point), the same u for each.
    distinct, which = {}, []
    for point, normal in planes:
        key = tuple((np.shape(v), np.asarray(v, float).tobytes()) for v in (point, normal))
        which.append(distinct.setdefault(key, (len(distinct), (point, normal)))[0])
    u, counts = _distinct_uncertainties(estimator, isosurface,
                                        [plane for _, plane in distinct.values()], spacing)
    which = np.asarray(which, dtype=np.int64)
    return u[which], counts[which]


def _distinct_uncertainties(estimator, isosurface, planes, spacing):
    """:func:`plane_uncertainties` of planes, each cut and measured, at the given spacing."""
    points, lengths, counts = [], [], np.zeros(len(planes), dtype=np.int64)
    for i, (point, normal) in enumerate(planes):
        p, w = plane_cut(isosurface.vertices, isosurface.faces, point, normal, spacing,
                         return_lengths=True)
        points.append(p)
        lengths.append(w)
        counts[i] = p.shape[0]
    if counts.sum() == 0:
        return np.full(len(planes), np.nan), counts
    points = np.concatenate(points)
    _, std = _predict(estimator, points, True)
    return _weighted_means(std, np.concatenate(lengths), counts), counts


def plane_uncertainty(estimator, isosurface, plane_point, plane_normal, spacing=None):
    """Uncertainty ``u`` of a plane: mean posterior std along the plane's cut of the isosurface.

    The points of the plane on the isosurface (paper 3.4) are the isosurface mesh cut by the plane,
    sampled about ``spacing`` apart (:func:`plane_cut`); the std is predicted at those points, and
    ``u`` is their mean weighted by the arc length each point stands for (the plain mean when the
    samples are evenly spaced), i.e. the average std along the cut curve.

    Parameters
    ----------
    estimator : object
        Has ``predict(X, return_std=True)``.
    isosurface : Isosurface
    plane_point : array-like, shape (3,)
    plane_normal : array-like, shape (3,)
        Unit normal.
    spacing : float, optional
        Sample spacing along the cut (m); default as :func:`plane_uncertainties`'.

    Returns
    -------
    u : float
        ``nan`` when the plane does not cut the isosurface (or the isosurface is empty): the
        estimate puts no surface on that plane, so ``u`` is undefined there, neither low nor high.
        Callers must not compare NaN with ``<`` / ``>``: the active strategy ranks such planes
        after every plane of finite ``u`` (e.g. sort on ``np.nan_to_num(u, nan=-np.inf)``), and a
        NaN is not "below the stopping threshold".
    """
    u, _ = plane_uncertainties(estimator, isosurface, [(plane_point, plane_normal)], spacing)
    return float(u[0])
