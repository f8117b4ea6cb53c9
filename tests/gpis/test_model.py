"""Tests of the GPIS estimator against scikit-learn's GaussianProcessRegressor and by itself."""

import warnings

import numpy as np
import pytest

from posecom.gpis.likelihood import LogMarginalLikelihood
from posecom.gpis.model import DEFAULT_BOUNDS, GPIS, NotFittedError

sklearn_gp = pytest.importorskip("sklearn.gaussian_process")
kernels = pytest.importorskip("sklearn.gaussian_process.kernels")
threadpoolctl = pytest.importorskip("threadpoolctl")

CENTRE = np.array([0.05, 0.05, 0.04])
RADIUS = 0.03
OFFSET = 0.005


def _unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def sphere_set(n=40, n_shell=30, seed=0):
    """Implicit-surface training set: y = 0 on a sphere, +1 at +d n and on a shell, -1 at -d n."""
    rng = np.random.default_rng(seed)
    u, s = _unit(rng, n), _unit(rng, n_shell)
    X = np.vstack([CENTRE + RADIUS * u, CENTRE + (RADIUS + OFFSET) * u,
                   CENTRE + (RADIUS - OFFSET) * u, CENTRE + 1.5 * RADIUS * s])
    y = np.concatenate([np.zeros(n), np.ones(n), -np.ones(n), np.ones(n_shell)])
    return X, y


@pytest.fixture(scope="module")
def data():
    return sphere_set()


@pytest.fixture(scope="module")
def fitted(data):
    return GPIS().fit(*data)


def sklearn_gpr(sigma_f, length_scale, sigma_n, white=True, **kwargs):
    """GaussianProcessRegressor with ConstantKernel * RBF (+ WhiteKernel) and our bounds."""
    (f_lo, f_hi), (l_lo, l_hi), (n_lo, n_hi) = DEFAULT_BOUNDS
    kernel = (kernels.ConstantKernel(sigma_f**2, (f_lo**2, f_hi**2))
              * kernels.RBF(length_scale, (l_lo, l_hi)))
    if white:
        kernel = kernel + kernels.WhiteKernel(sigma_n**2, (n_lo**2, n_hi**2))
        kwargs.setdefault("alpha", 0.0)
    else:
        kwargs.setdefault("alpha", sigma_n**2)
    return sklearn_gp.GaussianProcessRegressor(kernel, normalize_y=False, **kwargs)


def sk_fit(gpr, X, y):
    # sklearn's many small LAPACK calls are slow with OpenBLAS threads on a busy 2-core box
    with threadpoolctl.threadpool_limits(1, "blas"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at the bounds
        return gpr.fit(X, y)


HYPERS = [(1.0, 0.03, 0.01), (0.3, 0.01, 0.1), (2.0, 0.05, 0.02), (0.1, 0.005, 0.5)]


# -- agreement with scikit-learn -------------------------------------------------------------


@pytest.mark.parametrize("hyper", HYPERS)
def test_lml_and_gradient_match_sklearn(data, hyper):
    X, y = data
    ours = GPIS(*hyper, optimize=False).fit(X, y)
    lml, grad = ours.log_marginal_likelihood(np.log(hyper), eval_gradient=True)
    ref = sk_fit(sklearn_gpr(*hyper, optimizer=None), X, y)
    ref_lml, ref_grad = ref.log_marginal_likelihood(ref.kernel_.theta, eval_gradient=True)
    # sklearn's theta is (log sf^2, log l, log sn^2): d/dlog sf = 2 d/dlog sf^2
    ref_grad = ref_grad * np.array([2.0, 1.0, 2.0])
    assert lml == pytest.approx(ref_lml, rel=1e-8)
    assert ours.log_marginal_likelihood_value_ == pytest.approx(ref_lml, rel=1e-8)
    np.testing.assert_allclose(grad, ref_grad, rtol=1e-8, atol=1e-8 * np.abs(ref_grad).max())


@pytest.mark.parametrize("hyper", HYPERS[:2])
def test_predict_matches_sklearn(data, hyper):
    X, y = data
    rng = np.random.default_rng(3)
    Q = np.vstack([rng.uniform(0.0, 0.1, size=(200, 3)), X[:20] + 1e-3])
    mean, std = GPIS(*hyper, optimize=False).fit(X, y).predict(Q, return_std=True)
    sigma_n = hyper[2]
    # With a WhiteKernel, sklearn's predictive std includes the noise: std_sk^2 = std^2 + sn^2
    white = sk_fit(sklearn_gpr(*hyper, optimizer=None), X, y)
    m_w, s_w = white.predict(Q, return_std=True)
    atol = 1e-10 * np.abs(m_w).max()  # for the means that are ~0
    np.testing.assert_allclose(mean, m_w, rtol=1e-8, atol=atol)
    np.testing.assert_allclose(np.sqrt(std**2 + sigma_n**2), s_w, rtol=1e-8)
    # With the noise as alpha instead, sklearn's std is that of the latent f, like ours
    latent = sk_fit(sklearn_gpr(*hyper, white=False, optimizer=None), X, y)
    m_l, s_l = latent.predict(Q, return_std=True)
    np.testing.assert_allclose(mean, m_l, rtol=1e-8, atol=atol)
    np.testing.assert_allclose(std, s_l, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("optimizer", ["newton", "L-BFGS-B"])
def test_optimum_at_least_as_good_as_sklearn(data, optimizer):
    X, y = data
    fitted = GPIS(optimizer=optimizer).fit(X, y)
    g = GPIS()
    ref = sk_fit(sklearn_gpr(g.sigma_f, g.length_scale, g.sigma_n, n_restarts_optimizer=3,
                             random_state=0), X, y)
    assert fitted.log_marginal_likelihood_value_ >= ref.log_marginal_likelihood_value_ - 1e-6
    # and the reported value is the LML at the reported hyperparameters
    assert fitted.log_marginal_likelihood(fitted.theta_) == pytest.approx(
        fitted.log_marginal_likelihood_value_, rel=1e-12)


# -- the optimisation ----------------------------------------------------------------------


@pytest.mark.parametrize("hyper", HYPERS + [(5.0, 0.02, 0.003)])
def test_gradient_matches_finite_differences(fitted, hyper):
    theta = np.log(hyper)
    _, grad = fitted.log_marginal_likelihood(theta, eval_gradient=True)
    h = 1e-5
    fd = np.array([(fitted.log_marginal_likelihood(theta + h * e)
                    - fitted.log_marginal_likelihood(theta - h * e)) / (2 * h)
                   for e in np.eye(3)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


@pytest.mark.parametrize("optimizer", ["newton", "L-BFGS-B"])
def test_optimum_is_stationary_or_at_a_bound(data, optimizer):
    fitted = GPIS(optimizer=optimizer).fit(*data)
    _, grad = fitted.log_marginal_likelihood(fitted.theta_, eval_gradient=True)
    log_b = np.log(DEFAULT_BOUNDS)
    at_lo = np.isclose(fitted.theta_, log_b[:, 0]) & (grad <= 0)
    at_hi = np.isclose(fitted.theta_, log_b[:, 1]) & (grad >= 0)
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(grad[free]) < 1e-2)
    assert np.all(fitted.theta_ >= log_b[:, 0]) and np.all(fitted.theta_ <= log_b[:, 1])


@pytest.mark.parametrize("optimizer", ["newton", "L-BFGS-B"])
def test_warm_start_reaches_the_same_optimum_faster(optimizer):
    X, y = sphere_set(n=60, n_shell=40, seed=1)
    keep = np.random.default_rng(2).permutation(len(y))[: int(0.9 * len(y))]
    previous = GPIS(optimizer=optimizer).fit(X[keep], y[keep])
    cold = GPIS(n_restarts=0, optimizer=optimizer).fit(X, y)
    warm = GPIS(optimizer=optimizer).fit(X, y, warm_start=previous)
    assert warm.log_marginal_likelihood_value_ == pytest.approx(
        cold.log_marginal_likelihood_value_, rel=1e-8)
    np.testing.assert_allclose(warm.theta_, cold.theta_, atol=1e-3)
    assert warm.n_fev_ < cold.n_fev_
    # a tuple of hyperparameters is the same start as the fitted GPIS
    tup = GPIS(optimizer=optimizer).fit(X, y, warm_start=(
        previous.sigma_f_, previous.length_scale_, previous.sigma_n_))
    assert tup.theta_ == pytest.approx(warm.theta_)
    assert tup.n_fev_ == warm.n_fev_


def test_newton_and_lbfgsb_agree_and_newton_needs_fewer_evaluations():
    X, y = sphere_set(n=80, n_shell=50, seed=3)
    newton = GPIS(optimizer="newton").fit(X, y)
    lbfgsb = GPIS(optimizer="L-BFGS-B").fit(X, y)
    # within the LML's rounding (cond(K) ~ 1e10 here, sigma_f at its upper bound)
    lml = lbfgsb.log_marginal_likelihood_value_
    assert newton.log_marginal_likelihood_value_ >= lml - 1e-9 * abs(lml)
    np.testing.assert_allclose(newton.theta_, lbfgsb.theta_, atol=1e-3)
    assert newton.n_fev_ < lbfgsb.n_fev_
    assert newton.n_hev_ >= 1 and lbfgsb.n_hev_ == 0


def test_restarts_are_seeded(data):
    a = GPIS(n_restarts=2, random_state=5).fit(*data)
    b = GPIS(n_restarts=2, random_state=5).fit(*data)
    assert np.array_equal(a.theta_, b.theta_)
    assert a.n_fev_ == b.n_fev_
    single = GPIS(n_restarts=0).fit(*data)
    assert a.n_fev_ > single.n_fev_
    assert a.log_marginal_likelihood_value_ >= single.log_marginal_likelihood_value_ - 1e-9


def test_without_optimize_uses_given_hyperparameters(data):
    g = GPIS(0.5, 0.02, 0.05, optimize=False).fit(*data)
    assert (g.sigma_f_, g.length_scale_, g.sigma_n_) == pytest.approx((0.5, 0.02, 0.05))
    assert g.n_iter_ == 0 and g.n_fev_ == 0
    # ... also outside the default bounds, which only constrain the optimisation
    assert GPIS(50.0, 1.0, 1e-4, optimize=False).fit(*data).sigma_f_ == pytest.approx(50.0)


def test_initial_guess_outside_bounds_is_clipped(data):
    g = GPIS(sigma_f=100.0, length_scale=1e-5, n_restarts=0).fit(*data)
    log_b = np.log(DEFAULT_BOUNDS)
    assert np.all(g.theta_ >= log_b[:, 0] - 1e-12) and np.all(g.theta_ <= log_b[:, 1] + 1e-12)


def test_zero_targets_fit_and_predict_zero(data):
    X, _ = data
    g = GPIS().fit(X, np.zeros(len(X)))
    mean, std = g.predict(X[:10] + 0.001, return_std=True)
    np.testing.assert_array_equal(mean, 0.0)
    assert np.all(np.isfinite(std))
    assert np.isfinite(g.log_marginal_likelihood_value_)


def test_duplicate_points_and_tiny_noise_do_not_crash():
    X, y = sphere_set(n=10, n_shell=5)
    X, y = np.vstack([X, X]), np.concatenate([y, y])  # K is singular without noise
    g = GPIS(sigma_n=1e-12, optimize=False).fit(X, y)
    assert np.isfinite(g.predict(X[:3])).all()
    lml = g.log_marginal_likelihood(np.log([1.0, 0.03, 1e-12]))
    assert np.isfinite(lml) or lml == -np.inf
    bounds = ((0.05, 10.0), (0.003, 0.2), (1e-9, 1.0))
    g = GPIS(bounds=bounds, n_restarts=1).fit(X, y)
    assert np.isfinite(g.log_marginal_likelihood_value_)


def test_optimizer_backs_off_where_cholesky_fails(data, monkeypatch):
    """Where K is not positive definite the LML is -inf with a finite gradient; no crash."""
    factor = LogMarginalLikelihood._factor
    limit = np.log(0.005)
    monkeypatch.setattr(LogMarginalLikelihood, "_factor",
                        lambda self, theta: None if theta[2] < limit else factor(self, theta))
    for optimizer in ("newton", "L-BFGS-B"):
        g = GPIS(optimizer=optimizer).fit(*data)
        assert g.sigma_n_ >= 0.005 and np.isfinite(g.log_marginal_likelihood_value_)
    lml, grad = g.log_marginal_likelihood(np.log([1.0, 0.03, 0.001]), eval_gradient=True)
    assert lml == -np.inf and np.all(np.isfinite(grad))


# -- prediction ------------------------------------------------------------------------------


def test_end_to_end_sphere():
    fitted = GPIS().fit(*sphere_set(n=60, n_shell=40))
    u = _unit(np.random.default_rng(7), 200)
    on_surface = fitted.predict(CENTRE + RADIUS * u)
    outside = fitted.predict(CENTRE + 1.4 * RADIUS * u)
    assert fitted.predict(CENTRE[None])[0] < 0
    assert np.all(outside > 0)
    assert np.max(np.abs(on_surface)) < 0.1
    assert np.mean(np.abs(on_surface)) < 0.02


def test_std_small_at_data_and_sigma_f_far_away(fitted, data):
    X, _ = data
    _, std_near = fitted.predict(X, return_std=True)
    _, std_far = fitted.predict(CENTRE[None] + 1.0, return_std=True)
    assert np.all(std_near >= 0) and np.all(std_near < 0.05 * fitted.sigma_f_)
    assert std_far[0] == pytest.approx(fitted.sigma_f_, rel=1e-9)


def test_predict_in_chunks_equals_one_by_one(fitted):
    Q = np.random.default_rng(4).uniform(0.0, 0.1, size=(4096 + 7, 3))
    mean, std = fitted.predict(Q, return_std=True)
    idx = [0, 4095, 4096, 4102]
    m1, s1 = fitted.predict(Q[idx], return_std=True)
    np.testing.assert_allclose(mean[idx], m1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(std[idx], s1, rtol=1e-10, atol=1e-12)
    assert fitted.predict(Q[:0]).shape == (0,)


# -- estimator conventions and validation ------------------------------------------------------


def test_fit_returns_self_and_sets_fitted_attributes(data):
    g = GPIS()
    before = set(vars(g))
    assert g.fit(*data) is g
    new = set(vars(g)) - before
    assert {"X_train_", "y_train_", "sigma_f_", "length_scale_", "sigma_n_", "theta_",
            "log_marginal_likelihood_value_", "L_", "alpha_", "n_iter_", "n_fev_", "n_hev_"} <= new
    assert all(name.endswith("_") for name in new)
    m = len(data[1])
    assert g.L_.shape == (m, m) and np.allclose(g.L_, np.tril(g.L_))
    assert g.alpha_.shape == (m,)
    assert g.get_params() == GPIS().get_params()
    assert "GPIS(" in repr(g)


def test_fitted_state_is_consistent(fitted):
    X, y = fitted.X_train_, fitted.y_train_
    K = fitted.L_ @ fitted.L_.T
    np.testing.assert_allclose(K @ fitted.alpha_, y, atol=1e-6)
    np.testing.assert_allclose(np.diag(K), fitted.sigma_f_**2 + fitted.sigma_n_**2, rtol=1e-12)
    assert fitted.log_marginal_likelihood() == fitted.log_marginal_likelihood_value_
    assert X.shape == (len(y), 3)


def test_use_before_fit_raises_clear_error():
    g = GPIS()
    with pytest.raises(NotFittedError, match="fit"):
        g.predict(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="Expected a fitted GPIS"):
        g.log_marginal_likelihood()
    with pytest.raises(ValueError, match="Expected a fitted GPIS"):
        GPIS().fit(np.random.default_rng(0).random((5, 3)), np.zeros(5), warm_start=GPIS())


X_OK = np.random.default_rng(0).random((6, 3))
Y_OK = np.arange(6.0)


@pytest.mark.parametrize("X, y", [
    (np.where(np.eye(6, 3) > 0, np.nan, X_OK), Y_OK),   # NaN in X
    (X_OK, np.where(Y_OK > 4, np.nan, Y_OK)),            # NaN in y
    (X_OK[:, :2], Y_OK),                                 # wrong dimension
    (X_OK, Y_OK[:5]),                                    # length mismatch
    (X_OK, Y_OK[:, None]),                               # y not 1-D
    (X_OK[:1], Y_OK[:1]),                                # m < 2
])
def test_bad_training_data_raises(X, y):
    with pytest.raises(ValueError, match="Expected"):
        GPIS().fit(X, y)


@pytest.mark.parametrize("params", [
    {"bounds": ((10.0, 0.05), (0.003, 0.2), (1e-3, 1.0))},   # reversed
    {"bounds": ((0.0, 1.0), (0.003, 0.2), (1e-3, 1.0))},     # not positive
    {"bounds": ((0.05, 10.0), (0.003, 0.2))},                # two pairs
    {"sigma_f": -1.0},
    {"length_scale": np.nan},
    {"sigma_n": 0.0, "optimize": False},
    {"n_restarts": -1},
    {"n_restarts": 1.5},
    {"optimizer": "bfgs"},
])
def test_bad_parameters_raise_in_fit(params):
    g = GPIS(**params)  # __init__ only stores
    with pytest.raises(ValueError, match="Expected"):
        g.fit(X_OK, Y_OK)


def test_bad_warm_start_and_queries_raise(fitted):
    with pytest.raises(ValueError, match="Expected"):
        GPIS().fit(X_OK, Y_OK, warm_start=(1.0, -0.03, 0.01))
    with pytest.raises(ValueError, match="Expected"):
        GPIS().fit(X_OK, Y_OK, warm_start=(1.0, 0.03))
    with pytest.raises(ValueError, match="Expected"):
        fitted.predict(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="Expected"):
        fitted.log_marginal_likelihood(None, eval_gradient=True)
    with pytest.raises(ValueError, match="Expected"):
        fitted.log_marginal_likelihood(np.zeros(2))
    with pytest.raises(ValueError, match="Expected"):
        GPIS().set_params(sigma=1.0)


def test_round_trip_theta_is_a_fixed_point_of_log_exp():
    from posecom.gpis.optimize import round_trip

    theta = np.random.default_rng(0).uniform(-7.0, 2.5, 20000)
    assert np.any(np.log(np.exp(theta)) != theta)  # the case it is for
    snapped = round_trip(theta)
    np.testing.assert_array_equal(np.log(np.exp(snapped)), snapped)
    assert np.max(np.abs(snapped - theta)) <= 4 * np.finfo(float).eps * np.max(np.abs(theta))


def test_round_trip_values_that_do_not_settle_take_a_neighbouring_fixed_point(monkeypatch):
    import posecom.gpis.optimize as model

    # No step of log(exp(.)): every value that is not a fixed point goes to the neighbour
    # search (how many steps the others need depends on the CPU's exp and log: 1-6 measured).
    monkeypatch.setattr(model, "_ROUND_TRIP_STEPS", 0)
    theta = np.random.default_rng(3).uniform(-7.0, 2.5, 5000)
    assert np.count_nonzero(np.log(np.exp(theta)) != theta) > 100
    snapped = model.round_trip(theta)
    assert np.mean(np.log(np.exp(snapped)) == snapped) > 0.999
    assert np.max(np.abs(snapped - theta)) <= 4 * np.finfo(float).eps * np.max(np.abs(theta))


def test_a_refit_at_the_recorded_hyperparameters_is_the_same_model(data, monkeypatch):
    """A session records (sigma_f_, length_scale_, sigma_n_) and a resumed one refits there
    without optimising: the same factor and weights, bit for bit, also where the optimum the
    optimiser found is not a fixed point of log(exp(.))."""
    X, y = data
    rng = np.random.default_rng(1)
    optimum = next(t for t in (np.log([0.8, 0.02, 0.05]) + rng.normal(0, 0.01, 3)
                               for _ in range(1000)) if np.any(np.log(np.exp(t)) != t))
    monkeypatch.setattr(GPIS, "_best_of", lambda self, lik, starts, bounds: optimum.copy())
    fitted = GPIS(n_restarts=0).fit(X, y)
    again = GPIS(optimize=False).fit(X, y, warm_start=(fitted.sigma_f_, fitted.length_scale_,
                                                       fitted.sigma_n_))
    np.testing.assert_array_equal(again.theta_, fitted.theta_)
    np.testing.assert_array_equal(again.L_, fitted.L_)
    np.testing.assert_array_equal(again.alpha_, fitted.alpha_)


# -- the factor of all rows in single precision ------------------------------------------


def test_single_precision_predicts_as_sklearn_within_its_rounding(data):
    """float32 K with cond(K) = 120: the mean and the latent std within 2e-6 (about cond(K)
    6e-8 sigma_f) of scikit-learn's, and not equal to them: single, not double in disguise."""
    X, y = data
    hyper = HYPERS[1]
    rng = np.random.default_rng(3)
    Q = np.vstack([rng.uniform(0.0, 0.1, size=(200, 3)), X[:20] + 1e-3])
    g = GPIS(*hyper, optimize=False, precision="single").fit(X, y)
    assert g.L_.dtype == np.float32 and not np.triu(g.L_, 1).any()
    mean, std = g.predict(Q, return_std=True)
    latent = sk_fit(sklearn_gpr(*hyper, white=False, optimizer=None), X, y)
    m_l, s_l = latent.predict(Q, return_std=True)
    assert 0 < np.abs(mean - m_l).max() < 2e-6 and np.abs(std - s_l).max() < 2e-6
    assert g.log_marginal_likelihood_value_ == pytest.approx(latent.log_marginal_likelihood(),
                                                             rel=1e-6)


def test_single_precision_falls_back_to_double_where_its_solve_is_off():
    """cond(K) = 6e5 (sigma_n 0.01): in float32 the mean would be 0.016 off; the residual check
    on sampled rows sees it and the fit is double, the same bits."""
    from posecom.gpis.likelihood import SINGLE_RESIDUAL

    X, y = sphere_set()
    hyper = HYPERS[0]
    single = GPIS(*hyper, optimize=False, precision="single").fit(X, y)
    double = GPIS(*hyper, optimize=False).fit(X, y)
    assert single.L_.dtype == np.float64 and SINGLE_RESIDUAL == 1e-4
    np.testing.assert_array_equal(single.alpha_, double.alpha_)


def test_single_precision_falls_back_to_double_where_k_is_singular_in_float32(monkeypatch):
    from posecom.gpis import likelihood

    X, y = sphere_set(n=10, n_shell=5)
    X, y = np.vstack([X, X]), np.concatenate([y, y])  # repeated rows, tiny noise
    infos = []
    spotrf = likelihood.lapack.spotrf

    def spy(*args, **kwargs):
        out = spotrf(*args, **kwargs)
        infos.append(out[1])
        return out

    monkeypatch.setattr(likelihood.lapack, "spotrf", spy)
    single = GPIS(sigma_n=1e-5, optimize=False, precision="single").fit(X, y)
    assert len(infos) == 1 and infos[0] > 0  # float32 found K not positive definite
    double = GPIS(sigma_n=1e-5, optimize=False).fit(X, y)
    assert single.L_.dtype == np.float64
    np.testing.assert_array_equal(single.alpha_, double.alpha_)


def test_single_precision_is_the_factor_of_all_rows_only(data):
    """An optimisation on all rows is always double; one on a subsample factorises all rows
    once, in the precision asked; an unknown precision is refused."""
    X, y = data
    assert GPIS(precision="single").fit(X, y).L_.dtype == np.float64
    sub = GPIS(precision="single", fit_subsample=30).fit(X, y)
    ref = GPIS(fit_subsample=30).fit(X, y)
    assert sub.L_.dtype == np.float32
    np.testing.assert_array_equal(sub.theta_, ref.theta_)  # the same optimisation
    with pytest.raises(ValueError, match="precision"):
        GPIS(precision="half").fit(X, y)
