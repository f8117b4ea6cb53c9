"""The lattice of cells of :class:`posecom.gpis.local.LocalGPIS`: merged rows, each cell's
expert rows, and the choice of merge voxel and cell side.

Cells are cubes on a lattice anchored at the origin; an expert holds the (merged) rows within a
margin h of its cell. The plan (:func:`plan_experts`) takes the finest merging whose largest
expert fits a row budget, and the cell side of least cost.
"""

import dataclasses

import numpy as np
from scipy.linalg import cho_solve, cholesky
from scipy.spatial.distance import cdist

from posecom.gpis.data import voxel_groups

#: Query points a steering step makes per merged row (std on cuts and vertices, grid mean near
#: the data), for the cell choice's cost.
QUERIES_PER_ROW = 2.0
#: A plan fits when its experts' Cholesky factors take at most this many bytes (8 n_e^2 each;
#: many overlapping small experts cost more memory than a few large ones).
MAX_EXPERT_BYTES = 2e9
#: First and largest merge voxel, in length scales (0 rows merged below the first).
MERGE_START = 0.125
MERGE_MAX = 0.25


def merge_rows(X, y, voxel):
    """Rows of equal y in one voxel of side ``voxel`` (m) merged at their centroid.

    Returns
    -------
    X : ndarray (k, 3)
    y : ndarray (k,)
    count : ndarray of int (k,)
        Rows merged into each, in the order of :func:`posecom.gpis.data.voxel_groups`.
    """
    Xm, first, count = voxel_groups(X, np.unique(y, return_inverse=True)[1], voxel)
    return Xm, y[first], count


def cell_keys(index):
    """One int64 per integer cell index (k, 3), order-free and collision-free for |i| < 2^20."""
    i = index.astype(np.int64) + (1 << 20)
    return (i[:, 0] << 42) | (i[:, 1] << 21) | i[:, 2]


def expert_rows(X, cell, margin):
    """The rows of each expert: {cell key: row indices of X within ``margin`` of the cell}.

    A row at x belongs to the cells i with i c - h <= x < (i + 1) c + h on every axis.
    """
    lo = np.floor((X - margin) / cell).astype(np.int64)
    hi = np.floor((X + margin) / cell).astype(np.int64)
    span = hi - lo + 1
    rows, keys = [], []
    for dx in range(int(span[:, 0].max())):
        for dy in range(int(span[:, 1].max())):
            for dz in range(int(span[:, 2].max())):
                d = np.array([dx, dy, dz])
                ok = np.all(d < span, axis=1)
                rows.append(np.flatnonzero(ok))
                keys.append(cell_keys(lo[ok] + d))
    rows, keys = np.concatenate(rows), np.concatenate(keys)
    order = np.lexsort((rows, keys))  # by cell, then by row: an expert's rows keep T's order
    rows, keys = rows[order], keys[order]
    cut = np.flatnonzero(np.diff(keys)) + 1
    return dict(zip(keys[np.r_[0, cut]].tolist(), np.split(rows, cut), strict=True))


def plan_experts(X, y, length_scale, margin, max_rows, merge=True, cells=None,
                 max_voxel=np.inf):
    """The merge voxel and cell side of the cheapest experts that hold at most ``max_rows``.

    Voxels 0 (no merging), then :data:`MERGE_START` l doubling up to :data:`MERGE_MAX` l and
    ``max_voxel`` (m) (only 0 if not ``merge``); for each, cell sides h, 2 h, 4 h, ... (or
    ``cells``) until one cell holds all rows. The first voxel with a cell whose largest
    expert fits ``max_rows`` (and all factors :data:`MAX_EXPERT_BYTES`) is taken, with its
    cell of least cost; if none fits, the coarsest voxel and its cheapest cell. The cost is
    sum(n_e^3 / 3) to factorise plus :data:`QUERIES_PER_ROW` queries per row at n_e^2 each in
    the row's own cell.

    Returns
    -------
    voxel, cell : float
        Metres (voxel 0: nothing merged).
    merged : tuple
        ``merge_rows(X, y, voxel)``.
    groups : dict
        ``expert_rows`` of the merged rows.
    """
    voxels = [0.0]
    if merge:
        v = MERGE_START * length_scale
        while v <= min(MERGE_MAX * length_scale, max_voxel) * (1 + 1e-9):
            voxels.append(v)
            v *= 2.0
    best = None
    for voxel in voxels:
        merged = merge_rows(X, y, voxel)
        for cell in (cells or _cell_sides(merged[0], margin)):
            groups = expert_rows(merged[0], cell, margin)
            sizes = np.array([len(g) for g in groups.values()], dtype=np.float64)
            cost = _cost(merged[0], groups, cell)
            fits = sizes.max() <= max_rows and 8.0 * np.sum(sizes ** 2) <= MAX_EXPERT_BYTES
            if best is None or (fits, -cost) > (best[0], -best[1]):
                best = (fits, cost, voxel, cell, merged, groups)
        if best[0]:
            break
    return best[2], best[3], best[4], best[5]


def _cost(X, groups, cell):
    """Flops of factorising the experts and of the queries near their rows (a proxy)."""
    keys, home = np.unique(cell_keys(np.floor(X / cell)), return_counts=True)
    homes = dict(zip(keys.tolist(), home.tolist(), strict=True))
    return sum(len(g) ** 3 / 3.0 + QUERIES_PER_ROW * homes.get(k, 0) * len(g) ** 2
               for k, g in groups.items())


def _cell_sides(X, margin):
    """h, 2 h, 4 h, ... up to the first side whose cells number one (at most 2^10 h)."""
    sides = []
    for k in range(11):
        cell = margin * 2.0 ** k
        sides.append(cell)
        index = np.floor(X / cell)
        if np.all(index == index[0]):
            break
    return sides


@dataclasses.dataclass
class Expert:
    """One local exact GP: its rows, their noise variances, Cholesky factor and K^-1 r."""

    X: np.ndarray
    noise: np.ndarray
    L: np.ndarray
    alpha: np.ndarray = None


def p99(values):
    """99th percentile of |values| (0 for none)."""
    return float(np.percentile(np.abs(values), 99)) if len(values) else 0.0


def exact_mean(X, r, noise, Q, sf2, scale):
    """k(Q, X) (K + diag(noise))^-1 r: an exact GP's mean (residual part) at Q."""
    L = cholesky(noisy_kernel(X, noise, sf2, scale), lower=True, check_finite=False)
    return kernel(Q, X, sf2, scale) @ cho_solve((L, True), r, check_finite=False)


def kernel(A, B, sf2, scale):
    """sigma_f^2 exp(-|a - b|^2 / 2 l^2), (len(A), len(B)); ``scale`` = -1 / (2 l^2)."""
    K = cdist(A, B, "sqeuclidean")
    K *= scale
    np.exp(K, out=K)
    K *= sf2
    return K


def noisy_kernel(X, noise, sf2, scale):
    """K(X, X) + diag(noise), the noise added on the diagonal in place (``np.diag`` would
    build a second (n, n) array: a quarter of the local experts' factorisation time)."""
    K = kernel(X, X, sf2, scale)
    K.flat[::len(X) + 1] += noise
    return K


def merge_error(X, y, Xm, ym, voxel, prior, hyper, probes=3, rows=1000):
    """99th percentile of |mean merged - mean unmerged| at the contacts near ``probes``
    places (units of y).

    Around each place (contacts evenly spaced in lexicographic order): the ``rows`` rows of T
    nearest, and the merged rows (``Xm``, ``ym``, merged at ``voxel``) within the same ball, each
    an exact GP at ``hyper`` = (sigma_f, l, sigma_n) on the residual from ``prior``; the means
    are compared at the raw contacts in the inner half of the ball.
    """
    from scipy.spatial import cKDTree

    from posecom.gpis.model import subsample_rows

    contacts = np.flatnonzero(y == 0.0)
    if len(contacts) == 0:
        return 0.0
    sf, ell, sn = hyper
    sf2, scale = sf ** 2, -0.5 / ell ** 2
    noise = sn ** 2 / merge_rows(X, y, voxel)[2]
    tree, tree_m = cKDTree(X), cKDTree(Xm)
    worst = 0.0
    for c in X[contacts[subsample_rows(X[contacts], min(probes, len(contacts)))]]:
        d, raw = tree.query(c, k=min(rows, len(X)))
        radius = float(np.max(d))
        merged = np.asarray(tree_m.query_ball_point(c, radius), dtype=np.int64)
        inner = raw[(d <= radius / 2) & (y[raw] == 0.0)]
        if not len(inner) or not len(merged):
            continue
        a = exact_mean(X[raw], y[raw] - prior(X[raw]), np.full(len(raw), sn ** 2), X[inner],
                       sf2, scale)
        b = exact_mean(Xm[merged], ym[merged] - prior(Xm[merged]), noise[merged], X[inner],
                       sf2, scale)
        worst = max(worst, p99(a - b))
    return worst
