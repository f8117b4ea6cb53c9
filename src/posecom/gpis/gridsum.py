"""Kernel sums on a regular grid, by the separability of the squared-exponential kernel.

The posterior mean on the isosurface grid is sum_i w_i sigma_f^2 exp(-|g - x_i|^2 / 2 l^2) at
every grid point g (w = alpha, R&W eq. 2.25). The kernel factors over the axes,

    exp(-|g - x|^2 / 2 l^2) = exp(-(g_x - x_x)^2 / 2 l^2) exp(-(g_y - x_y)^2 / 2 l^2) ...,

so on a grid with axes (gx, gy, gz) the sum is one matrix product of the (nx, m) factor of x,
scaled by w, with the (ny nz, m) row-wise (Khatri-Rao) product of the y and z factors: exp is
taken (nx + ny + nz) m times instead of nx ny nz m, and the rest is BLAS-3. The same values as
the pointwise sum (tested to 1e-12), 10-100x faster on the session grids (benchmarks/bench_grid.py).
"""

import numpy as np

#: Bytes of the (b nz, m) Khatri-Rao block per matrix product: large enough for BLAS-3, small
#: enough to stay in memory beside T's factor.
BLOCK_BYTES = 64e6

#: Grid points per call of a prior mean in :func:`grid_prior`: a hull prior's work arrays grow
#: with the points of one call (3.8 GB for the 1.7 M points of a 109,110-row bench grid at once,
#: 0.4 GB in slabs of this many).
PRIOR_POINTS = 200_000


def check_axes(axes):
    """Three 1-D, finite, increasing grid axes (m), as float arrays."""
    if len(axes) != 3:
        raise ValueError(f"Expected three grid axes (x, y, z), got {len(axes)}")
    out = []
    for name, a in zip("xyz", axes, strict=True):
        a = np.asarray(a, dtype=np.float64)
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError(f"Expected a non-empty finite 1-D {name} axis, got shape {a.shape}")
        out.append(a)
    return out


def axis_factors(axis, coordinate, scale):
    """exp(scale (a_i - c_j)^2), shape (len(axis), len(coordinate)); scale = -1 / (2 l^2)."""
    d = axis[:, None] - coordinate[None, :]
    d *= d
    d *= scale
    return np.exp(d, out=d)


def grid_kernel_sum(axes, X, weights, sf2, scale):
    """sum_i weights_i sf2 exp(scale |g - X_i|^2) at every point g of the grid ``axes``.

    Parameters
    ----------
    axes : sequence of three ndarray, shapes (nx,), (ny,), (nz,)
        Grid coordinates (m) per axis.
    X : ndarray, shape (m, 3)
        Kernel centres (m).
    weights : ndarray, shape (m,)
    sf2 : float
        Signal variance sigma_f^2.
    scale : float
        -1 / (2 l^2), 1/m^2.

    Returns
    -------
    ndarray, shape (nx, ny, nz)
        The sums, in the grid's C order (as :func:`posecom.gpis.surface.grid_points`).
    """
    ax, ay, az = check_axes(axes)
    X = np.asarray(X, dtype=np.float64)
    out = np.zeros((ax.size, ay.size, az.size))
    if X.shape[0] == 0:
        return out
    A = axis_factors(ax, X[:, 0], scale)
    A *= sf2 * np.asarray(weights, dtype=np.float64)[None, :]
    Ey = axis_factors(ay, X[:, 1], scale)
    Ez = axis_factors(az, X[:, 2], scale)
    m = X.shape[0]
    rows = max(1, int(BLOCK_BYTES // (8 * az.size * m)))
    for start in range(0, ay.size, rows):
        stop = min(start + rows, ay.size)
        B = (Ey[start:stop, None, :] * Ez[None, :, :]).reshape(-1, m)  # (b nz, m)
        out[:, start:stop, :] = (A @ B.T).reshape(ax.size, stop - start, az.size)
    return out


def grid_point_array(axes):
    """The points of the grid ``axes`` as rows (nx ny nz, 3), in C order."""
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def grid_prior(prior, axes):
    """A prior mean on the grid ``axes``, shape (nx, ny, nz), evaluated in slabs of x of at
    most about :data:`PRIOR_POINTS` points (the same values as at all of them at once)."""
    shape = tuple(a.size for a in axes)
    out = np.empty(shape)
    step = max(1, PRIOR_POINTS // (shape[1] * shape[2]))
    for i in range(0, shape[0], step):
        slab = (axes[0][i:i + step], axes[1], axes[2])
        out[i:i + step] = prior(grid_point_array(slab)).reshape(out[i:i + step].shape)
    return out


def cell_ranges(axis, side):
    """The runs of an increasing axis in cells of ``side`` (m): [(cell index, slice), ...].

    A coordinate a lies in cell floor(a / side), as the cells of
    :class:`posecom.gpis.local.LocalGPIS`; on an increasing axis each cell is one run.
    """
    index = np.floor(np.asarray(axis) / side).astype(np.int64)
    cut = np.flatnonzero(np.diff(index)) + 1
    starts, stops = np.r_[0, cut], np.r_[cut, index.size]
    return [(int(index[a]), slice(int(a), int(b))) for a, b in zip(starts, stops, strict=True)]
