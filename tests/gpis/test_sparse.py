"""Tests of the sparse (inducing-point) GPIS against the exact GPIS (the reference) and by
itself."""

import numpy as np
import pytest
from test_local import CENTRE, HYPER, SEMI, ellipsoid_set, surface_queries

from posecom import budget
from posecom.errors import PosecomWarning
from posecom.evaluation.metrics import mesh_f_score
from posecom.gpis.gridsum import grid_point_array
from posecom.gpis.local import LocalGPIS
from posecom.gpis.model import GPIS, NotFittedError
from posecom.gpis.schedule import REOPTIMISE_GROWTH
from posecom.gpis.sparse import (
    SparseGPIS,
    dense_sigma,
    lattice_nodes,
    lattice_projection,
    lattice_sigma,
)
from posecom.gpis.surface import extract_isosurface
from posecom.session.settings import EXACT_MAX_ROWS, LOCAL_MAX_ROWS, SessionSettings

BOX = np.column_stack([CENTRE - SEMI - 0.015, CENTRE + SEMI + 0.015])


def _fixed(model_class, X, y, hyper=HYPER, **kw):
    return model_class(optimize=False, prior="sphere", **kw).fit(X, y, warm_start=hyper)


def test_inducing_points_at_the_training_points_are_the_exact_gpis():
    X, y = ellipsoid_set(40)  # 120 rows, K well conditioned: u = X makes DTC exact
    Q = surface_queries()
    exact = _fixed(GPIS, X, y)
    sparse = _fixed(SparseGPIS, X, y, inducing=X, jitter=0.0)
    m0, s0 = exact.predict(Q, return_std=True)
    m1, s1 = sparse.predict(Q, return_std=True)
    np.testing.assert_allclose(m1, m0, atol=1e-8)
    np.testing.assert_allclose(s1, s0, atol=1e-8)
    assert np.isnan(sparse.spacing_) and sparse.n_inducing_ == len(X)


def test_a_lattice_of_half_a_length_scale_is_the_exact_gpis_near_the_data():
    X, y = ellipsoid_set(200)
    Q = surface_queries()
    m0, s0 = _fixed(GPIS, X, y).predict(Q, return_std=True)
    sparse = _fixed(SparseGPIS, X, y, spacing=0.5)
    m1, s1 = sparse.predict(Q, return_std=True)
    assert np.max(np.abs(m1 - m0)) < 1e-5  # measured 5e-7
    assert np.max(np.abs(s1 - s0)) < 1e-5  # measured 1e-7 (std 0.018-0.099)


def test_the_default_lattice_stays_close_to_the_exact_estimate():
    X, y = ellipsoid_set(200)
    Q = surface_queries()
    exact = _fixed(GPIS, X, y)
    sparse = _fixed(SparseGPIS, X, y)
    m0, s0 = exact.predict(Q, return_std=True)
    m1, s1 = sparse.predict(Q, return_std=True)
    assert np.percentile(np.abs(m1 - m0), 99) < 0.01  # measured 2e-4 at 0.65 l
    assert np.percentile(np.abs(s1 - s0), 99) < 0.01 * exact.sigma_f_
    a = extract_isosurface(exact, BOX, 0.002)
    b = extract_isosurface(sparse, BOX, 0.002)
    f = mesh_f_score(b.vertices, b.faces, a.vertices, a.faces, thresholds=0.002)
    assert f.f[0] > 0.99


def test_the_lattice_sigma_is_the_dense_one():
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 0.03, (300, 3))
    w, v = rng.uniform(0.5, 2.0, 300), rng.normal(size=300)
    side, ell, sf2 = 0.006, 0.01, 0.7
    index = lattice_nodes(X, side, 2 * ell)
    Kuu, P = lattice_sigma(index, side, X, w, sf2, ell)
    Kd, Pd, bd = dense_sigma(index * side, X, w, v, sf2, ell)
    np.testing.assert_allclose(Kuu, Kd, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(P, Pd, rtol=1e-10, atol=1e-12 * np.abs(Pd).max())
    b = lattice_projection(index, side, X, v, sf2, ell)
    np.testing.assert_allclose(b, bd, rtol=1e-10, atol=1e-12 * np.abs(bd).max())


def test_lattice_nodes_are_those_within_reach():
    rng = np.random.default_rng(4)
    X = rng.uniform(-0.02, 0.02, (50, 3))
    side, reach = 0.004, 0.011
    index = lattice_nodes(X, side, reach)
    lo, hi = np.floor((X.min(0) - 2 * reach) / side), np.ceil((X.max(0) + 2 * reach) / side)
    grid = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)],
                                indexing="ij"), -1).reshape(-1, 3)
    d = np.linalg.norm(grid[:, None, :] * side - X[None], axis=2).min(axis=1)
    expected = grid[d <= reach]
    assert {tuple(i) for i in index.tolist()} == {tuple(i) for i in expected.astype(int).tolist()}


def test_predict_grid_is_predict_at_the_grid_points():
    X, y = ellipsoid_set(100)
    sparse = _fixed(SparseGPIS, X, y)
    axes = [np.linspace(0.0, 0.1, 11), np.linspace(0.01, 0.09, 9), np.linspace(0.0, 0.08, 7)]
    grid = sparse.predict_grid(axes)
    np.testing.assert_allclose(grid.ravel(), sparse.predict(grid_point_array(axes)),
                               atol=1e-12)
    np.testing.assert_array_equal(sparse.predict_mean(grid_point_array(axes)),
                                  sparse.predict(grid_point_array(axes)))


def test_queries_far_from_the_data_get_the_prior():
    X, y = ellipsoid_set(100)
    sparse = _fixed(SparseGPIS, X, y)
    far = CENTRE + np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.5]])
    mean, std = sparse.predict(far, return_std=True)
    np.testing.assert_allclose(mean, sparse.prior_(far), atol=1e-12)
    np.testing.assert_allclose(std, sparse.sigma_f_, rtol=1e-9)


def test_shares_the_exact_hyperparameter_fit():
    X, y = ellipsoid_set(150)
    kw = {"prior": "sphere", "n_restarts": 1, "fit_subsample": 1200}
    exact = GPIS(**kw).fit(X, y)
    sparse = SparseGPIS(**kw).fit(X, y)
    np.testing.assert_allclose(sparse.theta_, exact.theta_, atol=1e-12)
    assert sparse.log_marginal_likelihood_value_ == pytest.approx(
        exact.log_marginal_likelihood_value_, rel=1e-10)


def test_update_is_the_cold_fit_at_the_kept_hyperparameters():
    X, y = ellipsoid_set(300)
    first = np.arange(len(X)) % 300 < 250  # T without its last 50 contacts' rows
    kw = {"prior": "sphere", "n_restarts": 1}
    before = SparseGPIS(**kw).fit(X[first], y[first])
    after = SparseGPIS(**kw).fit(X, y, warm_start=before)
    assert after.n_fev_ == 0 and after.optimised_at_ == before.optimised_at_
    np.testing.assert_array_equal(after.theta_, before.theta_)
    cold = SparseGPIS(optimize=False, prior="sphere").fit(
        X, y, warm_start=(before.sigma_f_, before.length_scale_, before.sigma_n_))
    Q = surface_queries()
    for a, b in zip(after.predict(Q, return_std=True), cold.predict(Q, return_std=True),
                    strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    grown = int(np.ceil(REOPTIMISE_GROWTH * len(X)))
    X2, y2 = ellipsoid_set(grown // 3 + 1, seed=5)
    again = SparseGPIS(**kw).fit(np.vstack([X, X2]), np.r_[y, y2], warm_start=after)
    assert again.optimised_at_ == len(X) + len(X2) and again.n_fev_ > 0


def test_the_cap_on_inducing_points_coarsens_the_lattice_and_warns_past_it():
    X, y = ellipsoid_set(200)
    full = _fixed(SparseGPIS, X, y)
    capped = _fixed(SparseGPIS, X, y, max_inducing=full.n_inducing_ // 2)
    assert capped.n_inducing_ <= full.n_inducing_ // 2
    assert capped.spacing_ > full.spacing_
    with pytest.warns(PosecomWarning, match="coarsened its lattice to 0.79"):
        coarse = _fixed(SparseGPIS, X, y, max_inducing=full.n_inducing_ // 4)
    assert coarse.spacing_ == pytest.approx(0.5 * 4 ** (1 / 3) * coarse.length_scale_)
    with pytest.warns(PosecomWarning, match="inducing points at its coarsest"):
        _fixed(SparseGPIS, X, y, max_inducing=5)


def test_not_fitted_and_bad_parameters():
    X, y = ellipsoid_set(30)
    with pytest.raises(NotFittedError):
        SparseGPIS().predict(X)
    for bad in ({"spacing": 0.0}, {"reach": -1.0}, {"max_inducing": 0}, {"jitter": -1e-9},
                {"jitter": np.nan}):
        with pytest.raises(ValueError):
            SparseGPIS(optimize=False, **bad).fit(X, y, warm_start=HYPER)
    assert "inducing points" in _fixed(SparseGPIS, X, y).summary()


def test_settings_choose_the_model_by_size():
    auto = SessionSettings()
    assert auto.gpis_model(EXACT_MAX_ROWS) is GPIS
    assert auto.gpis_model(EXACT_MAX_ROWS + 1) is LocalGPIS
    assert auto.gpis_model(LOCAL_MAX_ROWS) is LocalGPIS
    assert auto.gpis_model(LOCAL_MAX_ROWS + 1) is SparseGPIS
    assert SessionSettings(gpis="sparse").gpis_model(10) is SparseGPIS


def test_the_budget_takes_100k_rows_with_the_sparse_gpis_in_8_gb(monkeypatch):
    monkeypatch.setattr(budget, "machine_memory", lambda: 8e9)  # 4 GB for a run
    assert budget.fit_bytes(109_110) < 4e9
    budget.check_training_points(109_110, "fix")
    with pytest.raises(budget.ResourceError, match="local-expert GPIS needs"):
        budget.check_training_points(109_110, "fix", model="local")
    assert budget.max_training_points("sparse") > 109_110
    # the bench's grid at 109,110 rows (0.43 x 0.43 x 0.61 m at 4 mm: 1.7 M points, 9 s)
    budget.check_grid([[-0.2, 0.23], [-0.2, 0.23], [0.0, 0.61]], 0.004, 109_110)


def test_a_session_on_the_sparse_gpis_gives_the_exact_estimate(scene_objects, default_spec):
    from posecom.simulator.session import simulated_session

    obj = scene_objects("apple")
    sessions = {name: simulated_session(obj, default_spec, SessionSettings(
        max_wraps=4, region="paper", gpis=name))[0] for name in ("exact", "sparse")}
    exact, sparse = sessions["exact"], sessions["sparse"]
    assert isinstance(sparse.model_, SparseGPIS) and isinstance(exact.model_, GPIS)
    assert [o.key for o in sparse.observations] == [o.key for o in exact.observations]
    np.testing.assert_allclose(sparse.model_.theta_, exact.model_.theta_, atol=1e-9)
    a, b = exact.isosurfaces_[-1], sparse.isosurfaces_[-1]
    f = mesh_f_score(b.vertices, b.faces, a.vertices, a.faces, thresholds=0.002)
    assert f.f[0] > 0.99
