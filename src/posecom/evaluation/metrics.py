"""Geometric accuracy of a shape estimate and the paper's wrap-configuration distance (Table 2).

Pure functions on numpy arrays; every length in and out is in metres (callers convert to mm).
Chamfer and F-score work on point samples (:func:`chamfer_distance`, :func:`f_score`, scipy's
``cKDTree``) or on meshes (:func:`mesh_chamfer`, :func:`mesh_f_score`: exact point-to-mesh
distances of :func:`sample_surface` samples). A GT mask (samples) or GT region (a predicate, for
meshes) restricts a surface metric to a part of the object, e.g. the reachable part
(:func:`reachable_mask`): completeness uses the GT samples in the part, accuracy the estimate
samples whose closest GT point is in it. Definitions and empty-input rules: ``docs/metrics.md``.
"""

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from posecom.region import DEFAULT_REGION, check_region
from posecom.scene.geometry import SurfaceDistance
from posecom.validation import check_array, check_points

__all__ = ["DEFAULT_REACH_RADIUS", "DEFAULT_THRESHOLDS", "FScore", "chamfer_distance",
           "config_distance", "f_score", "mean_config_distance", "mesh_chamfer", "mesh_f_score",
           "nearest_distance", "normalized_config", "reachable_mask", "sample_surface",
           "scores_from_distances", "voxel_centres", "inside", "iou_of_masks",
           "surface_distances", "volumetric_iou"]

#: F-score distance thresholds (m): 2, 5 and 10 mm.
DEFAULT_THRESHOLDS = (0.002, 0.005, 0.010)

#: Default radius (m) around the robot's contacts that counts as the reachable part.
DEFAULT_REACH_RADIUS = 0.005

#: Largest voxel grid of :func:`volumetric_iou` (cells).
MAX_VOXELS = 5_000_000


class FScore(NamedTuple):
    """Precision, recall and F-score per threshold; every field has shape (k,)."""

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    f: np.ndarray


def _mesh(vertices, faces, name):
    v = check_points(vertices, f"{name} vertices")
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return v, f


def sample_surface(vertices, faces, count, rng, return_faces=False):
    """Uniform random points on a triangle mesh (exact area-weighted barycentric sampling).

    Raises ValueError if the mesh has no area or ``count`` is not an integer >= 0.

    Parameters
    ----------
    vertices : array-like, shape (V, 3)
        Vertex positions (m).
    faces : array-like of int, shape (F, 3)
        Triangle vertex indices.
    count : int
        Number of samples m >= 0.
    rng : numpy.random.Generator or int
        Generator (or seed) drawing the samples.
    return_faces : bool
        Also return the triangle of each sample.

    Returns
    -------
    points : ndarray, shape (m, 3)
        Samples; the density is uniform in surface area.
    face : ndarray of int64, shape (m,)
        Triangle of each sample (only with ``return_faces``).
    """
    v, f = _mesh(vertices, faces, "mesh")
    rng = np.random.default_rng(rng)
    if int(count) != count or count < 0:
        raise ValueError(f"Expected an integer count >= 0, got {count}")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = area.sum()
    if not total > 0:
        raise ValueError("Expected a mesh with positive surface area, got 0")
    cdf = np.cumsum(area) / total
    face = np.minimum(np.searchsorted(cdf, rng.random(int(count)), side="right"), len(f) - 1)
    u, w = rng.random((2, int(count)))
    flip = u + w > 1.0  # reflect the far half of the unit square onto the triangle
    u, w = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - w, w)
    points = a[face] + u[:, None] * (b - a)[face] + w[:, None] * (c - a)[face]
    return (points, face) if return_faces else points


def nearest_distance(points, reference):
    """Distance from each point (m, 3) to the nearest of ``reference`` (r, 3), shape (m,).

    Also returns the index of that nearest reference point (-1 and ``inf`` when r = 0).
    """
    p, ref = check_points(points), check_points(reference, "reference")
    if len(ref) == 0:
        return np.full(len(p), np.inf), np.full(len(p), -1, dtype=np.int64)
    if len(p) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    d, i = cKDTree(ref).query(p)
    return d, i.astype(np.int64)


def _sample_errors(est_samples, gt_samples, gt_mask):
    """Accuracy distances (estimate samples attributed to the masked GT part) and completeness
    distances (masked GT samples), by nearest neighbours."""
    gt = check_points(gt_samples, "gt_samples")
    mask = np.ones(len(gt), bool) if gt_mask is None else np.asarray(gt_mask, dtype=bool)
    if mask.shape != (len(gt),):
        raise ValueError(f"Expected a boolean GT mask of shape ({len(gt)},), got {mask.shape}")
    d_est, nearest = nearest_distance(est_samples, gt)
    d_gt, _ = nearest_distance(gt[mask], est_samples)
    return d_est[mask[nearest]] if len(gt) else d_est, d_gt


def _chamfer(d_est, d_gt):
    if len(d_gt) == 0:
        return float("nan")  # nothing of the GT to evaluate
    if len(d_est) == 0:
        return float("inf")  # no estimate (in the evaluated part)
    return 0.5 * (float(d_est.mean()) + float(d_gt.mean()))


def _f_score(d_est, d_gt, thresholds):
    t = check_array(np.atleast_1d(thresholds), (None,), "thresholds")
    if np.any(t <= 0):
        raise ValueError(f"Expected thresholds > 0 (m), got {t.tolist()}")
    p = (d_est[None, :] <= t[:, None]).mean(1) if len(d_est) else np.zeros(len(t))
    r = (d_gt[None, :] <= t[:, None]).mean(1) if len(d_gt) else np.full(len(t), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(p + r > 0, 2.0 * p * r / (p + r), 0.0)
    f[np.isnan(r)] = np.nan
    return FScore(t, p, r, f)


def scores_from_distances(d_est, d_gt, thresholds=DEFAULT_THRESHOLDS):
    """Chamfer distance and F-scores from the two directions' distances, computed once.

    Parameters
    ----------
    d_est, d_gt : ndarray, shapes (m,), (k,)
        Accuracy and completeness distances (m), e.g. from :func:`surface_distances`.
    thresholds : sequence of float

    Returns
    -------
    chamfer : float
        As :func:`mesh_chamfer` (m).
    fscore : FScore
        As :func:`mesh_f_score`.
    """
    d_est, d_gt = np.asarray(d_est, float), np.asarray(d_gt, float)
    return _chamfer(d_est, d_gt), _f_score(d_est, d_gt, thresholds)


def chamfer_distance(points_a, points_b, mask_b=None):
    """Symmetric Chamfer distance (m): the mean of the two mean nearest-neighbour distances.

    ``CD(A, B) = (mean_{a in A} min_b |a - b| + mean_{b in B} min_a |b - a|) / 2`` (distances,
    not squared). With ``mask_b``, only the masked part of B is evaluated: the b -> A term over
    the masked b, the a -> B term over the a whose nearest b is masked.

    Parameters
    ----------
    points_a, points_b : array-like, shapes (m, 3), (k, 3)
    mask_b : array-like of bool, shape (k,), optional

    Returns
    -------
    float
        The distance (m); ``inf`` if A (or the part of A attributed to the masked B) is empty,
        ``nan`` if B (or its masked part) is empty.
    """
    return _chamfer(*_sample_errors(points_a, points_b, mask_b))


def f_score(est_samples, gt_samples, thresholds=DEFAULT_THRESHOLDS, gt_mask=None):
    """Precision, recall and F-score of surface samples at distance thresholds.

    Precision(t) = fraction of estimate samples within t of the GT samples, recall(t) = fraction
    of GT samples within t of the estimate samples (``<=``), F = 2PR / (P + R) (0 if P = R = 0).
    ``gt_mask`` restricts both to a part of the GT as in :func:`chamfer_distance`.

    Parameters
    ----------
    est_samples, gt_samples : array-like, shapes (m, 3), (k, 3)
    thresholds : float or array-like, shape (t,)
        Thresholds (m).
    gt_mask : array-like of bool, shape (k,), optional

    Returns
    -------
    FScore
        Arrays of shape (t,). No estimate samples give P = 0; no GT samples give R = F = nan.
    """
    return _f_score(*_sample_errors(est_samples, gt_samples, gt_mask), thresholds)


def surface_distances(est_vertices, est_faces, gt_vertices, gt_faces, count=20000, rng=0,
                      gt_region=None):
    """Exact point-to-mesh distances (libigl AABB tree) of ``count`` samples on each mesh.

    Parameters
    ----------
    est_vertices, est_faces : array-like, shapes (V, 3), (F, 3)
        The estimate; F = 0 (an empty estimate) is allowed.
    gt_vertices, gt_faces : array-like, shapes (V', 3), (F', 3)
        The true mesh; sampled on its outer surface (:func:`outer_surface_samples`).
    count : int
        Samples per mesh.
    rng : numpy.random.Generator or int
        Generator or seed (the default seed 0: the same samples on every call).
    gt_region : callable, optional
        ``gt_region(points (k, 3)) -> bool (k,)`` on GT surface points, e.g.
        ``lambda p: reachable_mask(p, contacts)``; restricts the GT samples, and the estimate
        samples to those whose closest GT point is in the region.

    Returns
    -------
    d_est : ndarray, shape (m,)
        Accuracy: distance (m) of each (kept) estimate sample to the GT mesh.
    d_gt : ndarray, shape (k,)
        Completeness: distance (m) of each (kept) GT sample to the estimate (``inf`` if empty).
    """
    ev, ef = _mesh(est_vertices, est_faces, "estimate")
    gv, gf = _mesh(gt_vertices, gt_faces, "ground-truth")
    rng = np.random.default_rng(rng)
    gt_samples = outer_surface_samples(gv, gf, count, rng)
    if len(ef) == 0:
        d_est, closest = np.zeros(0), np.zeros((0, 3))
        d_gt = np.full(len(gt_samples), np.inf)
    else:
        d_est, closest, _ = SurfaceDistance(gv, gf).query(sample_surface(ev, ef, count, rng))
        d_gt = SurfaceDistance(ev, ef).distance(gt_samples)
    if gt_region is not None:
        d_est = d_est[np.asarray(gt_region(closest), dtype=bool)]
        d_gt = d_gt[np.asarray(gt_region(gt_samples), dtype=bool)]
    return d_est, d_gt


def mesh_chamfer(est_vertices, est_faces, gt_vertices, gt_faces, count=20000, rng=0,
                 gt_region=None):
    """Symmetric Chamfer distance (m) between two meshes: ``(mean d_est + mean d_gt) / 2`` of
    :func:`surface_distances` (same arguments); ``inf`` for an empty estimate."""
    return _chamfer(*surface_distances(est_vertices, est_faces, gt_vertices, gt_faces, count,
                                       rng, gt_region))


def mesh_f_score(est_vertices, est_faces, gt_vertices, gt_faces, thresholds=DEFAULT_THRESHOLDS,
                 count=20000, rng=0, gt_region=None):
    """:func:`f_score` from the exact distances of :func:`surface_distances` (same arguments)."""
    return _f_score(*surface_distances(est_vertices, est_faces, gt_vertices, gt_faces, count,
                                       rng, gt_region), thresholds)


def _inside(vertices, faces, points):
    """Winding-number inside test; points outside the mesh's bounding box are outside."""
    inside = np.zeros(len(points), dtype=bool)
    if len(faces) == 0:
        return inside
    used = vertices[np.unique(faces)]
    box = np.all((points >= used.min(0)) & (points <= used.max(0)), axis=1)
    inside[box] = SurfaceDistance(vertices, faces).contains(points[box])
    return inside


#: Distance (m) on either side of a sample of a true mesh at which :func:`outer_surface_samples`
#: tests for inside: 1 mm, far above the winding number's rounding and below any wall a wrap
#: resolves.
OUTER_FACE_OFFSET = 1e-3


def outer_surface_samples(vertices, faces, count, rng):
    """Uniform samples of a mesh's outer surface: its faces that bound the solid.

    Meshes made of several overlapping closed parts (common in object sets: a teddy's head,
    body and limbs) have faces inside the solid, 46 % of the teddy's area; no touch reaches
    them and no estimate should have them, so a sample is dropped where both sides of it, at
    :data:`OUTER_FACE_OFFSET` along its face's normal, are inside the mesh (winding number
    > 1/2, :func:`inside`). Samples are drawn as :func:`sample_surface` does, ``count`` and
    then rounds of ``2 count`` until ``count`` remain, so a mesh without internal faces gets
    exactly :func:`sample_surface`'s samples.

    Returns
    -------
    points : ndarray, shape (count, 3)

    Raises
    ------
    ValueError
        If no sample lies on the outer surface (a mesh that is all inside itself).
    """
    v, f = _mesh(vertices, faces, "mesh")
    rng = np.random.default_rng(rng)
    kept, total = [], 0
    for round_ in range(8):
        P, face = sample_surface(v, f, int(count) * (1 if round_ == 0 else 2), rng,
                                 return_faces=True)
        n = np.cross(v[f[face, 1]] - v[f[face, 0]], v[f[face, 2]] - v[f[face, 0]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        internal = (_inside(v, f, P + OUTER_FACE_OFFSET * n)
                    & _inside(v, f, P - OUTER_FACE_OFFSET * n))
        kept.append(P[~internal])
        total += int(np.count_nonzero(~internal))
        if total >= count:
            return np.concatenate(kept)[:int(count)]
    raise ValueError("Expected a mesh with an outer surface, but every sample of it lies "
                     "inside the mesh itself")


def volumetric_iou(est_vertices, est_faces, gt_vertices, gt_faces, region=DEFAULT_REGION,
                   step=0.002):
    """Intersection over union of the two solids, on the voxel centres of a grid over ``region``.

    A voxel centre is inside a mesh when its generalised winding number exceeds 1/2
    (:meth:`SurfaceDistance.contains`). ``IoU = |E ∩ G| / |E ∪ G|`` counted in voxels.

    Parameters
    ----------
    est_vertices, est_faces, gt_vertices, gt_faces : array-like
        The two meshes as in :func:`surface_distances`; an empty estimate gives IoU 0.
    region : array-like, shape (3, 2)
        Rows (min, max) per axis (m); volume outside it is not counted.
    step : float
        Largest voxel edge (m); axis i has ``ceil(extent_i / step)`` voxels.

    Returns
    -------
    float
        IoU in [0, 1]; ``nan`` when neither solid has a voxel in the region.
    """
    centres = voxel_centres(region, step)
    est = inside(est_vertices, est_faces, centres)
    gt = inside(gt_vertices, gt_faces, centres)
    return iou_of_masks(est, gt)


def voxel_centres(region, step):
    """Centres (k, 3) of the voxels of :func:`volumetric_iou`: ``ceil(extent / step)`` per axis."""
    region = check_region(region)
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"Expected step > 0 (m), got {step}")
    counts = np.maximum(np.ceil((region[:, 1] - region[:, 0]) / step - 1e-9), 1).astype(int)
    if np.prod(counts) > MAX_VOXELS:
        raise ValueError(f"Expected at most {MAX_VOXELS} voxels, got {np.prod(counts)}; "
                         f"use a larger step than {step} m")
    axes = [lo + (np.arange(n) + 0.5) * (hi - lo) / n
            for (lo, hi), n in zip(region, counts, strict=True)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


def inside(vertices, faces, points):
    """Which points (k, 3) are inside a mesh (winding number > 1/2), as volumetric_iou."""
    return _inside(*_mesh(vertices, faces, "mesh"), np.asarray(points, float))


def iou_of_masks(est, gt):
    """``|E ∩ G| / |E ∪ G|`` of two boolean voxel masks; ``nan`` when both are empty."""
    union = np.count_nonzero(est | gt)
    return float(np.count_nonzero(est & gt) / union) if union else float("nan")


def reachable_mask(points, contacts, radius=DEFAULT_REACH_RADIUS):
    """Which points lie within ``radius`` of some contact point: the reachable part, (m,) bool.

    ``min_c |p - c| <= radius``; all False when there are no contacts.

    Parameters
    ----------
    points : array-like, shape (m, 3)
        GT surface points (m), e.g. samples of the true mesh.
    contacts : array-like, shape (k, 3)
        Contact points that all wraps of the set made on the original mesh.
    radius : float
        Reach radius (m).
    """
    if not radius >= 0:
        raise ValueError(f"Expected radius >= 0 (m), got {radius}")
    d, _ = nearest_distance(points, contacts)
    return d <= radius


def _wrap_angle(a):
    """Angle(s) wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def normalized_config(config, spec):
    """Normalised configuration C' of Table 2, shape (n, 3).

    Rows ``((s - s_min) / (s_max - s_min), kappa / kappa_max, wrap(phi) / pi)``: in [0, 1],
    [0, 1] and (-1, 1] for a configuration within the spec's bounds.

    Parameters
    ----------
    config : array-like, shape (n, 3)
        Rows (s, kappa, phi) in m, 1/m, rad.
    spec : RobotSpec
        Gives s_min, s_max, kappa_max.
    """
    c = check_array(config, (None, 3), "config")
    return np.column_stack([(c[:, 0] - spec.s_min) / (spec.s_max - spec.s_min),
                            c[:, 1] / spec.kappa_max, _wrap_angle(c[:, 2]) / np.pi])


def config_distance(config_r, config_o, spec, rms=True):
    """Distance between the normalised configurations of two wraps (paper Table 2).

    ``D = ||Delta|| / sqrt(3 n)`` with Delta (n, 3) the differences of the normalised s and kappa
    and ``wrap(phi_r - phi_o) / pi`` (the angle difference wrapped to (-pi, pi]); so D is the RMS
    component difference, in [0, 1] within the spec's bounds. ``rms=False`` gives the plain
    Euclidean norm ``||C_r' - C_o'||`` (in [0, sqrt(3 n)]).

    Parameters
    ----------
    config_r, config_o : array-like, shape (n, 3)
        Final configurations of the wrap on the reconstructed and on the original mesh.
    spec : RobotSpec
    rms : bool
        Divide by sqrt(3 n).
    """
    r, o = (check_array(c, (None, 3), "config") for c in (config_r, config_o))
    if r.shape != o.shape:
        raise ValueError(f"Expected configurations of equal shape, got {r.shape} and {o.shape}")
    delta = normalized_config(r, spec) - normalized_config(o, spec)
    delta[:, 2] = _wrap_angle(r[:, 2] - o[:, 2]) / np.pi
    norm = float(np.linalg.norm(delta))
    return norm / np.sqrt(delta.size) if rms and delta.size else norm


def mean_config_distance(pairs, spec, rms=True):
    """Mean :func:`config_distance` over ``(config_r, config_o)`` pairs (``nan`` if none)."""
    d = [config_distance(r, o, spec, rms) for r, o in pairs]
    return float(np.mean(d)) if d else float("nan")
