"""The staged log marginal likelihood: value, gradient and Hessian against independent formulas."""

import numpy as np
import pytest

from posecom.gpis.likelihood import LogMarginalLikelihood

HYPERS = [(1.0, 0.03, 0.01), (0.3, 0.01, 0.1), (2.0, 0.05, 0.02), (0.1, 0.005, 0.5),
          (5.0, 0.02, 0.003)]


@pytest.fixture(scope="module")
def data():
    """50 points on and around a sphere with y in {-1, 0, +1}, as a GPIS training set."""
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c = np.array([0.05, 0.05, 0.04])
    X = np.vstack([c + 0.03 * u, c + 0.035 * u, c + 0.025 * u[:10]])
    y = np.concatenate([np.zeros(20), np.ones(20), -np.ones(10)])
    return X, y


def dense_reference(X, y, theta):
    """LML, gradient and Hessian from explicit matrices: K_i, K_ij, inv(K) (R&W eqs. 5.8-5.9)."""
    sf2, l2, sn2 = np.exp(2.0 * np.asarray(theta))
    D2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
    E = np.exp(-D2 / (2.0 * l2))
    m = len(y)
    K = sf2 * E + sn2 * np.eye(m)
    W = np.linalg.inv(K)
    a = W @ y
    lml = -0.5 * y @ a - 0.5 * np.linalg.slogdet(K)[1] - 0.5 * m * np.log(2 * np.pi)
    Kd = [2 * sf2 * E, sf2 * E * D2 / l2, 2 * sn2 * np.eye(m)]
    Kdd = np.zeros((3, 3, m, m))
    Kdd[0, 0] = 4 * sf2 * E
    Kdd[0, 1] = Kdd[1, 0] = 2 * sf2 * E * D2 / l2
    Kdd[1, 1] = sf2 * E * (D2 / l2) ** 2 - 2 * sf2 * E * D2 / l2
    Kdd[2, 2] = 4 * sn2 * np.eye(m)
    grad = np.array([0.5 * a @ Ki @ a - 0.5 * np.trace(W @ Ki) for Ki in Kd])
    H = np.array([[-a @ Kd[i] @ W @ Kd[j] @ a + 0.5 * a @ Kdd[i, j] @ a
                   + 0.5 * np.trace(W @ Kd[i] @ W @ Kd[j]) - 0.5 * np.trace(W @ Kdd[i, j])
                   for j in range(3)] for i in range(3)])
    return lml, grad, H


@pytest.mark.parametrize("hyper", HYPERS)
def test_value_gradient_hessian_match_the_dense_reference(data, hyper):
    theta = np.log(hyper)
    lik = LogMarginalLikelihood(*data)
    lml, grad, H = lik.value(theta), lik.gradient(), lik.hessian()
    ref_lml, ref_grad, ref_H = dense_reference(*data, theta)
    assert lml == pytest.approx(ref_lml, rel=1e-9)
    np.testing.assert_allclose(grad, ref_grad, rtol=1e-7, atol=1e-8 * np.abs(ref_grad).max())
    np.testing.assert_allclose(H, ref_H, rtol=1e-7, atol=1e-8 * np.abs(ref_H).max())


@pytest.mark.parametrize("hyper", HYPERS)
def test_hessian_matches_finite_differences_of_the_gradient(data, hyper):
    theta = np.log(hyper)
    lik = LogMarginalLikelihood(*data)
    lik.value(theta)
    H = lik.hessian()  # computes the gradient on the way
    h = 1e-5
    fd = np.empty((3, 3))
    for j, e in enumerate(np.eye(3)):
        fd[:, j] = (lik(theta + h * e, True)[1] - lik(theta - h * e, True)[1]) / (2 * h)
    np.testing.assert_allclose(H, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
    np.testing.assert_array_equal(H, H.T)


def test_stages_refer_to_the_last_value_and_are_idempotent(data):
    lik = LogMarginalLikelihood(*data)
    a, b = np.log(HYPERS[0]), np.log(HYPERS[1])
    lml_a, grad_a = lik(a, eval_gradient=True)
    H_a = lik.hessian()
    np.testing.assert_array_equal(lik.gradient(), grad_a)  # still a's, not recomputed
    np.testing.assert_array_equal(lik.hessian(), H_a)
    lik.value(b)
    fresh = LogMarginalLikelihood(*data)
    fresh.value(b)
    np.testing.assert_allclose(lik.hessian(), fresh.hessian(), rtol=1e-12)  # no gradient() first
    assert lik.value(a) == lml_a


def test_not_positive_definite_gives_minus_inf_and_zero_derivatives(data, monkeypatch):
    lik = LogMarginalLikelihood(*data)
    monkeypatch.setattr(LogMarginalLikelihood, "_factor", lambda self, theta: None)
    assert lik.value(np.log(HYPERS[0])) == -np.inf
    np.testing.assert_array_equal(lik.gradient(), np.zeros(3))
    np.testing.assert_array_equal(lik.hessian(), np.zeros((3, 3)))


@pytest.mark.parametrize("hyper", HYPERS)
def test_cholesky_state_is_fitted_state_bit_for_bit(data, hyper):
    """The one-buffer factor of a fit equals the LML object's, and is a clean lower factor."""
    from posecom.gpis.likelihood import cholesky_state

    X, y = data
    theta = np.log(hyper)
    L, alpha, lml = cholesky_state(X, y, theta)
    L_ref, alpha_ref, lml_ref = LogMarginalLikelihood(X, y).fitted_state(theta)
    np.testing.assert_array_equal(L, L_ref)
    np.testing.assert_array_equal(alpha, alpha_ref)
    assert lml == lml_ref == pytest.approx(dense_reference(X, y, theta)[0], rel=1e-9)
    assert L.flags.f_contiguous and not np.triu(L, 1).any()


def test_cholesky_state_adds_jitter_to_a_singular_kernel(data, monkeypatch):
    """Repeated rows and no noise: the jitter sequence of the LML object makes K positive
    definite, the same values; beyond it, a clear error."""
    import types

    from posecom.errors import PosecomError
    from posecom.gpis import likelihood
    from posecom.gpis.likelihood import cholesky_state

    X, y = data
    X, y = np.vstack([X, X]), np.concatenate([y, y])
    theta = np.log([1.0, 0.03, 1e-12])
    L, alpha, _ = cholesky_state(X, y, theta)
    L_ref, alpha_ref, _ = LogMarginalLikelihood(X, y).fitted_state(theta)
    np.testing.assert_array_equal(L, L_ref)
    np.testing.assert_array_equal(alpha, alpha_ref)
    calls = []
    failing = types.SimpleNamespace(dpotrf=lambda a, **k: calls.append(1) or (a, 1))
    monkeypatch.setattr(likelihood, "lapack", failing)
    with pytest.raises(PosecomError, match="positive definite"):
        cholesky_state(X, y, theta)
    assert len(calls) == 1 + len(likelihood._JITTER)  # every jitter was tried


@pytest.mark.parametrize("m", [255, 256, 257, 600])
def test_cholesky_state_in_row_blocks_is_fitted_state_bit_for_bit(m):
    """The upper triangle of K filled block by block gives the factor of the full matrix."""
    from posecom.gpis.likelihood import cholesky_state

    rng = np.random.default_rng(m)
    X, y = rng.uniform(0.0, 0.1, (m, 3)), rng.normal(size=m)
    theta = np.log([0.8, 0.02, 0.05])
    L, alpha, lml = cholesky_state(X, y, theta)
    L_ref, alpha_ref, lml_ref = LogMarginalLikelihood(X, y).fitted_state(theta)
    np.testing.assert_array_equal(L, L_ref)
    np.testing.assert_array_equal(alpha, alpha_ref)
    assert lml == lml_ref
