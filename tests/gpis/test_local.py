"""Tests of the local-expert GPIS against the exact GPIS (the reference) and by itself."""

import numpy as np
import pytest
from scipy.linalg import cholesky

from posecom.errors import ConfigError
from posecom.evaluation.metrics import mesh_f_score
from posecom.gpis.cells import expert_rows, merge_rows
from posecom.gpis.data import KINDS, TrainingSet, thin, voxel_groups
from posecom.gpis.local import LocalGPIS
from posecom.gpis.model import GPIS, NotFittedError
from posecom.gpis.schedule import REOPTIMISE_GROWTH
from posecom.gpis.surface import extract_isosurface
from posecom.session.settings import EXACT_MAX_ROWS, SessionSettings

CENTRE = np.array([0.05, 0.05, 0.04])
SEMI = np.array([0.03, 0.025, 0.02])
D = 0.005
HYPER = (0.5, 0.01, 0.05)


def ellipsoid_set(n, seed=0):
    """(X, y) of an implicit-surface T: n contacts on an ellipsoid, their +-d points."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    p = CENTRE + SEMI * u
    normal = (p - CENTRE) / SEMI ** 2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    X = np.vstack([p, p + D * normal, p - D * normal])
    return X, np.concatenate([np.zeros(n), np.ones(n), -np.ones(n)])


def surface_queries(n=400, seed=1):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return CENTRE + SEMI * u + rng.normal(0, 0.002, (n, 3))


# -- voxel groups, thinning, expert rows -------------------------------------------------------

def test_voxel_groups_are_centroids_of_one_label_in_one_voxel():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 0.02, (2000, 3))
    labels = rng.integers(0, 3, 2000)
    voxel = 0.004
    C, first, count = voxel_groups(X, labels, voxel)
    assert count.sum() == len(X)
    assert np.all(np.diff(first) > 0)  # in order of the first rows
    # brute force: every row's group is the (voxel, label) of its first row
    key = [tuple(np.floor(x / voxel).astype(int)) + (int(lab),)
           for x, lab in zip(X, labels, strict=True)]
    for g, (f, c) in enumerate(zip(first, count, strict=True)):
        members = [i for i, k in enumerate(key) if k == key[f]]
        assert len(members) == c
        np.testing.assert_allclose(C[g], X[members].mean(axis=0), atol=1e-15)


def test_voxel_groups_zero_voxel_is_the_identity():
    X = np.random.default_rng(1).uniform(size=(50, 3))
    C, first, count = voxel_groups(X, np.zeros(50, int), 0.0)
    assert C is X and np.array_equal(first, np.arange(50)) and np.all(count == 1)


def test_merge_rows_never_merges_different_targets():
    X = np.zeros((4, 3)) + 1e-4  # four rows in one voxel
    y = np.array([0.0, 1.0, 0.0, -1.0])
    Xm, ym, count = merge_rows(X, y, 0.01)
    assert sorted(ym.tolist()) == [-1.0, 0.0, 1.0]
    assert count[ym == 0.0][0] == 2


def test_thin_leaves_a_2_mm_skin_whole_and_merges_a_0_2_mm_one():
    t = np.linspace(0, 0.1, 51)  # 2 mm apart along a line
    coarse = np.column_stack([t, np.full(51, 0.0305), np.full(51, 0.0305)])
    fine_t = np.arange(0, 0.1, 0.0002)
    fine = np.column_stack([fine_t, np.full_like(fine_t, 0.0305), np.full_like(fine_t, 0.0305)])
    for X, expected in ((coarse, 51), (fine, 100)):
        T = TrainingSet(X, np.zeros(len(X)), np.full(len(X), "contact"), np.zeros(len(X), int))
        thinned = thin(T, 0.001)
        assert len(thinned) == expected
        assert set(thinned.kind) <= set(KINDS)


def test_expert_rows_match_brute_force():
    rng = np.random.default_rng(2)
    X = rng.uniform(-0.03, 0.05, (500, 3))
    cell, margin = 0.02, 0.012
    groups = expert_rows(X, cell, margin)
    lo = np.floor((X.min(0) - margin) / cell).astype(int)
    hi = np.floor((X.max(0) + margin) / cell).astype(int)
    found = 0
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            for k in range(lo[2], hi[2] + 1):
                c = np.array([i, j, k]) * cell
                inside = np.all((c - margin <= X) & (c + cell + margin > X), axis=1)
                rows = np.flatnonzero(inside)
                key = [g for g in groups.values() if np.array_equal(g, rows)]
                assert (len(rows) == 0) or key, (i, j, k)
                found += len(rows) > 0
    assert found == len(groups)


# -- against the exact GPIS -------------------------------------------------------------------

def test_one_expert_unmerged_is_the_exact_gpis():
    X, y = ellipsoid_set(300)
    exact = GPIS(optimize=False).fit(X, y, warm_start=HYPER)
    local = LocalGPIS(optimize=False, merge=False, cell=1.0).fit(X, y, warm_start=HYPER)
    Q = surface_queries()
    m_e, s_e = exact.predict(Q, return_std=True)
    m_l, s_l = local.predict(Q, return_std=True)
    np.testing.assert_allclose(m_l, m_e, atol=1e-8)
    np.testing.assert_allclose(s_l, s_e, atol=1e-8)


def test_shares_the_exact_hyperparameter_fit():
    X, y = ellipsoid_set(500)
    kw = dict(n_restarts=2, restart_subsample=300, fit_subsample=600)
    exact = GPIS(**kw).fit(X, y)
    local = LocalGPIS(**kw).fit(X, y)
    np.testing.assert_array_equal(local.theta_, exact.theta_)


def test_small_cells_and_merging_stay_close_to_the_exact_estimate():
    X, y = ellipsoid_set(1500)
    exact = GPIS(optimize=False).fit(X, y, warm_start=HYPER)
    # cells of one length scale, 3 l margins and rows merged: every approximation at work
    local = LocalGPIS(optimize=False, cell=0.01, max_expert_rows=300).fit(X, y, warm_start=HYPER)
    assert local.voxel_ > 0 and local.n_experts_ > 20
    Q = surface_queries()
    diff = np.abs(local.predict(Q) - exact.predict(Q))
    assert np.percentile(diff, 99) < 0.05, np.percentile(diff, 99)
    region = np.array([[0.01, 0.09], [0.01, 0.09], [0.01, 0.07]])
    iso_e = extract_isosurface(exact, region, 0.003)
    iso_l = extract_isosurface(local, region, 0.003)
    f = mesh_f_score(iso_l.vertices, iso_l.faces, iso_e.vertices, iso_e.faces, thresholds=0.002)
    assert f.f[0] > 0.99, f.f


def test_queries_far_from_the_data_get_the_prior():
    X, y = ellipsoid_set(200)
    local = LocalGPIS(optimize=False).fit(X, y, warm_start=HYPER)
    far = np.array([[1.0, 1.0, 1.0], [-0.5, 0.2, 0.3]])
    mean, std = local.predict(far, return_std=True)
    np.testing.assert_array_equal(mean, local.prior_(far))
    np.testing.assert_array_equal(std, [local.sigma_f_] * 2)


# -- incremental updates ----------------------------------------------------------------------

def test_update_extends_the_factor_and_equals_a_cold_fit():
    X, y = ellipsoid_set(400)
    k = 1000  # the first 1000 rows, then the last 200 added (a wrap's worth)
    kw = dict(optimize=False, merge=False, cell=1.0)
    before = LocalGPIS(**kw).fit(X[:k], y[:k], warm_start=HYPER)
    updated = LocalGPIS(**kw).fit(X, y, warm_start=before)
    cold = LocalGPIS(**kw).fit(X, y, warm_start=HYPER)
    assert updated.n_extended_ >= 1 and updated.n_factorised_ < cold.n_factorised_
    key = max(cold.experts_, key=lambda c: len(cold.experts_[c].X))
    np.testing.assert_allclose(updated.experts_[key].L, cold.experts_[key].L, atol=1e-10)
    e = cold.experts_[key]
    sf2, ell = HYPER[0] ** 2, HYPER[1]
    d2 = ((e.X[:, None] - e.X[None]) ** 2).sum(-1)
    K = sf2 * np.exp(-d2 / (2 * ell * ell)) + np.diag(e.noise)
    np.testing.assert_allclose(e.L, cholesky(K, lower=True), atol=1e-10)
    Q = surface_queries()
    np.testing.assert_allclose(updated.predict(Q, return_std=True),
                               cold.predict(Q, return_std=True), atol=1e-9)


def test_update_reoptimises_on_its_schedule():
    X, y = ellipsoid_set(600)
    first = LocalGPIS(fit_subsample=400).fit(X[:1200], y[:1200])
    small = LocalGPIS(fit_subsample=400).fit(X[:1300], y[:1300], warm_start=first)
    assert REOPTIMISE_GROWTH * 1200 > 1300
    assert small.n_fev_ == 0 and np.array_equal(small.theta_, first.theta_)
    assert small.n_reused_ + small.n_extended_ > 0
    grown = LocalGPIS(fit_subsample=400).fit(X, y, warm_start=first)
    assert grown.n_fev_ > 0 and grown.optimised_at_ == len(X)


# -- API and settings -------------------------------------------------------------------------

def test_not_fitted_and_bad_parameters():
    with pytest.raises(NotFittedError):
        LocalGPIS().predict(np.zeros((1, 3)))
    X, y = ellipsoid_set(50)
    for bad in ({"overlap": 0.0}, {"cell": -1.0}, {"max_expert_rows": 1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            LocalGPIS(**bad).fit(X, y)
    assert LocalGPIS().set_params(overlap=4.0).get_params()["overlap"] == 4.0
    with pytest.raises(ValueError, match="parameter"):
        LocalGPIS().set_params(nope=1)


def test_settings_choose_the_model_by_size():
    s = SessionSettings()
    assert s.gpis_model(EXACT_MAX_ROWS) is GPIS
    assert s.gpis_model(EXACT_MAX_ROWS + 1) is LocalGPIS
    assert SessionSettings(gpis="local").gpis_model(10) is LocalGPIS
    assert SessionSettings(gpis="exact").gpis_model(10 ** 6) is GPIS
    with pytest.raises(ConfigError, match="gpis must be one of"):
        SessionSettings(gpis="inducing")
    with pytest.raises(ConfigError, match="thin must be"):
        SessionSettings(thin=0.01)


def test_predict_mean_is_predict_to_atol():
    X, y = ellipsoid_set(300)
    local = LocalGPIS(optimize=False, prior="sphere").fit(X, y, warm_start=HYPER)
    rng = np.random.default_rng(3)
    Q = np.vstack([surface_queries(), rng.uniform(-0.1, 0.2, (2000, 3))])
    full = local.predict(Q)
    fast = local.predict_mean(Q, atol=1e-4)
    assert np.abs(fast - full).max() <= 1e-4
    assert np.any(fast == local.prior_(Q))  # some rows were skipped


def test_with_no_tolerance_the_experts_become_the_exact_gpis(monkeypatch):
    import posecom.gpis.local as local_module

    X, y = ellipsoid_set(600)
    calm = LocalGPIS(optimize=False, cell=0.01, max_expert_rows=300).fit(X, y, warm_start=HYPER)
    assert calm.disagreement_ <= local_module.AGREEMENT
    assert calm.merge_error_ <= local_module.AGREEMENT and calm.voxel_ > 0
    # no error allowed: merging goes to none, the margins grow until the experts agree exactly
    # (every one holds all rows), and the model is the exact GPIS
    monkeypatch.setattr(local_module, "AGREEMENT", 0.0)
    strict = LocalGPIS(optimize=False, cell=0.01, max_expert_rows=300).fit(X, y, warm_start=HYPER)
    assert strict.voxel_ == 0.0 and strict.disagreement_ == 0.0
    exact = GPIS(optimize=False).fit(X, y, warm_start=HYPER)
    Q = surface_queries()
    np.testing.assert_allclose(strict.predict(Q, return_std=True),
                               exact.predict(Q, return_std=True), atol=1e-8)
    # and where the margin may grow once only, it says so
    monkeypatch.setattr(local_module, "MAX_OVERLAP", 2 * local_module.OVERLAP)
    with pytest.warns(UserWarning, match="when its experts' margins doubled"):
        LocalGPIS(optimize=False, cell=0.01, max_expert_rows=300).fit(X, y, warm_start=HYPER)


def test_the_margin_check_bounds_the_error_against_the_exact_gpis():
    X, y = ellipsoid_set(600)
    exact = GPIS(optimize=False).fit(X, y, warm_start=HYPER)
    local = LocalGPIS(optimize=False, cell=0.01, merge=False, overlap=1.0).fit(
        X, y, warm_start=HYPER)
    assert local.overlap_ < 8.0  # locality kept: not every expert holds every row
    assert min(len(e.X) for e in local.experts_.values()) < len(X)
    P = local._probes(local.X_train_)
    error = np.percentile(np.abs(local.predict(P) - exact.predict(P)), 99)
    # what doubling the margin would add is of the size of what the margin leaves out
    assert error <= 2 * max(local.disagreement_, 0.01), (error, local.disagreement_)


def test_noisy_kernel_adds_the_noise_on_the_diagonal_only():
    from posecom.gpis.cells import kernel, noisy_kernel

    X = np.random.default_rng(0).uniform(0, 0.05, (40, 3))
    noise = np.linspace(1e-4, 1e-2, 40)
    np.testing.assert_array_equal(noisy_kernel(X, noise, 0.3, -0.5 / 0.01 ** 2),
                                  kernel(X, X, 0.3, -0.5 / 0.01 ** 2) + np.diag(noise))


def test_a_margin_that_holds_every_row_is_not_doubled(monkeypatch):
    # at l = 0.2 m every expert holds all rows: doubling the margin cannot move the mean, so
    # the check is skipped, with the same model as the check would have kept and one
    # factorisation fewer
    X, y = ellipsoid_set(300)
    long = (0.5, 0.2, 0.05)
    calls = {"n": 0}
    factor = LocalGPIS._factor

    def counted(self, *args):
        calls["n"] += 1
        return factor(self, *args)

    monkeypatch.setattr(LocalGPIS, "_factor", counted)
    quick = LocalGPIS(optimize=False, merge=False).fit(X, y, warm_start=long)
    quick_calls = calls["n"]
    monkeypatch.setattr(LocalGPIS, "_whole", lambda self: False)
    checked = LocalGPIS(optimize=False, merge=False).fit(X, y, warm_start=long)
    assert calls["n"] - quick_calls > quick_calls  # the check factorised the doubled level
    assert quick.overlap_ == checked.overlap_ and quick.disagreement_ == 0.0
    assert all(len(e.X) == len(X) for e in quick.experts_.values())
    Q = surface_queries()
    np.testing.assert_array_equal(quick.predict(Q, return_std=True),
                                  checked.predict(Q, return_std=True))
    exact = GPIS(optimize=False).fit(X, y, warm_start=long)
    np.testing.assert_allclose(quick.predict(Q), exact.predict(Q), atol=1e-6)
