"""The separable grid mean against the pointwise kernel sum and each model's ``predict``."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from test_local import HYPER, ellipsoid_set

from posecom.gpis.gridsum import cell_ranges, check_axes, grid_kernel_sum, grid_point_array
from posecom.gpis.local import LocalGPIS
from posecom.gpis.model import GPIS
from posecom.gpis.surface import extract_isosurface, grid_axes, grid_points

REGION = np.array([[0.0, 0.1], [0.01, 0.09], [0.0, 0.08]])


def naive_sum(points, X, w, sf2, scale):
    """The reference: the kernel at every (point, centre) pair, then the weighted sum."""
    return sf2 * np.exp(scale * cdist(points, X, "sqeuclidean")) @ w


@pytest.mark.parametrize("block_bytes", [1.0, 64e6])  # one y row per product, and all at once
def test_grid_kernel_sum_is_the_pointwise_sum(monkeypatch, block_bytes):
    import posecom.gpis.gridsum as gridsum

    monkeypatch.setattr(gridsum, "BLOCK_BYTES", block_bytes)
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 0.1, (57, 3))
    w = rng.normal(size=57)
    axes = [np.linspace(0, 0.1, 7), np.linspace(0.02, 0.05, 4), np.linspace(-0.01, 0.1, 11)]
    got = grid_kernel_sum(axes, X, w, 0.7, -0.5 / 0.02 ** 2)
    want = naive_sum(grid_point_array(axes), X, w, 0.7, -0.5 / 0.02 ** 2).reshape(7, 4, 11)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_grid_point_array_is_grid_points_order():
    points, shape = grid_points(REGION, 0.013)
    np.testing.assert_array_equal(grid_point_array(grid_axes(REGION, 0.013)), points)
    assert shape == tuple(a.size for a in grid_axes(REGION, 0.013))


def test_no_centres_sum_to_zero_and_bad_axes_are_refused():
    axes = [np.zeros(2), np.zeros(3), np.zeros(1)]
    assert grid_kernel_sum(axes, np.zeros((0, 3)), np.zeros(0), 1.0, -1.0).shape == (2, 3, 1)
    with pytest.raises(ValueError, match="three grid axes"):
        check_axes(axes[:2])
    with pytest.raises(ValueError, match="finite 1-D y axis"):
        check_axes([np.zeros(2), np.array([np.nan]), np.zeros(1)])


def test_cell_ranges_partition_the_axis_as_floor_does():
    axis = np.linspace(-0.031, 0.05, 40)
    runs = cell_ranges(axis, 0.01)
    index = np.concatenate([np.full(s.stop - s.start, i) for i, s in runs])
    np.testing.assert_array_equal(index, np.floor(axis / 0.01).astype(int))
    assert [s.start for _, s in runs][0] == 0 and runs[-1][1].stop == axis.size


def _tolerance(model, alphas):
    # rounding of k*^T alpha: a few ulps of sigma_f^2 sum |alpha| (alpha can be large)
    return 1e-13 * model.sigma_f_ ** 2 * max(float(np.abs(a).sum()) for a in alphas) + 1e-12


def test_gpis_grid_mean_is_its_predict():
    X, y = ellipsoid_set(300)
    model = GPIS(optimize=False, prior="ellipsoid").fit(X, y, warm_start=HYPER)
    axes = grid_axes(REGION, 0.006)
    got = model.predict_grid(axes)
    want = model.predict(grid_point_array(axes)).reshape(got.shape)
    np.testing.assert_allclose(got, want, rtol=0, atol=_tolerance(model, [model.alpha_]))


def test_local_grid_mean_is_its_predict_cell_by_cell():
    X, y = ellipsoid_set(600)
    model = LocalGPIS(optimize=False, cell=0.02, max_expert_rows=400).fit(
        X, y, warm_start=HYPER)
    assert model.n_experts_ > 4  # boxes of several cells, some without an expert
    axes = grid_axes(np.array([[-0.02, 0.12], [0.0, 0.1], [0.0, 0.09]]), 0.005)
    got = model.predict_grid(axes)
    want = model.predict(grid_point_array(axes)).reshape(got.shape)
    alphas = [e.alpha for e in model.experts_.values()]
    np.testing.assert_allclose(got, want, rtol=0, atol=_tolerance(model, alphas))


class PointsOnly:
    """An estimator with ``predict`` alone (no grid method): the isosurface must still work."""

    def __init__(self, model):
        self.model = model

    def predict(self, X, return_std=False):
        return self.model.predict(X, return_std=return_std)


def test_isosurface_from_the_grid_method_equals_the_pointwise_one():
    X, y = ellipsoid_set(300)
    model = GPIS(optimize=False, prior="ellipsoid").fit(X, y, warm_start=HYPER)
    fast = extract_isosurface(model, REGION, 0.004)
    slow = extract_isosurface(PointsOnly(model), REGION, 0.004)
    assert len(fast.vertices) > 500
    np.testing.assert_allclose(fast.grid_mean, slow.grid_mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.vertices, slow.vertices, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.faces, slow.faces)


def test_a_bad_grid_method_is_refused():
    class Broken(PointsOnly):
        def predict_grid(self, axes):
            return np.full((2, 2, 2), np.nan)

    X, y = ellipsoid_set(50)
    with pytest.raises(ValueError, match="finite grid mean of shape"):
        extract_isosurface(Broken(GPIS(optimize=False).fit(X, y, warm_start=HYPER)), REGION)


def test_grid_prior_in_slabs_is_the_prior_at_every_point(monkeypatch):
    """The prior on a grid, slab by slab of x, equals it evaluated at all grid points at once
    (here the hull prior, whose cube bounds depend on the points of each call)."""
    from posecom.gpis import gridsum
    from posecom.gpis.prior import HullMean

    X, y = ellipsoid_set(200)
    prior = HullMean().fit(X, y)
    axes = [np.linspace(0.0, 0.1, 26), np.linspace(0.0, 0.1, 21), np.linspace(0.0, 0.08, 17)]
    whole = prior(grid_point_array(axes)).reshape(26, 21, 17)
    monkeypatch.setattr(gridsum, "PRIOR_POINTS", 3 * 21 * 17)  # slabs of 3 x-planes
    np.testing.assert_array_equal(gridsum.grid_prior(prior, axes), whole)
    assert np.count_nonzero(np.abs(whole) < 1) > 0 and np.count_nonzero(whole == 1) > 0
