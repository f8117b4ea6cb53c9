"""The LML maximisers on functions with known maxima, through the likelihood's staged interface."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from posecom.gpis.optimize import maximize_lbfgsb, maximize_newton

BOX = np.array([[-2.0, 2.0]] * 3)


class Concave:
    """f(t) = c0 - (t - c)^T A (t - c) / 2 with the likelihood's value/gradient/hessian stages."""

    m = 100

    def __init__(self, A, c, c0=10.0):
        self.A, self.c, self.c0 = np.asarray(A, float), np.asarray(c, float), c0

    def value(self, theta):
        self.theta = np.asarray(theta, float).copy()
        d = self.theta - self.c
        return self.c0 - 0.5 * d @ self.A @ d

    def gradient(self):
        return -self.A @ (self.theta - self.c)

    def hessian(self):
        return -self.A

    def __call__(self, theta, eval_gradient=False):
        v = self.value(theta)
        return (v, self.gradient()) if eval_gradient else v


class Rosenbrock(Concave):
    """Minus the 3-D Rosenbrock function (not concave), maximum 0 at (1, 1, 1)."""

    def __init__(self):
        pass

    def value(self, theta):
        self.theta = t = np.asarray(theta, float).copy()
        return -float(np.sum(100.0 * (t[1:] - t[:-1] ** 2) ** 2 + (1.0 - t[:-1]) ** 2))

    def gradient(self):
        t = self.theta
        g = np.zeros(3)
        g[:-1] += -400.0 * t[:-1] * (t[1:] - t[:-1] ** 2) - 2.0 * (1.0 - t[:-1])
        g[1:] += 200.0 * (t[1:] - t[:-1] ** 2)
        return -g

    def hessian(self):
        t = self.theta
        H = np.zeros((3, 3))
        for i in range(2):
            H[i, i] += 1200.0 * t[i] ** 2 - 400.0 * t[i + 1] + 2.0
            H[i + 1, i + 1] += 200.0
            H[i, i + 1] = H[i + 1, i] = -400.0 * t[i]
        return -H


A_CORRELATED = np.array([[4.0, 3.0, 0.5], [3.0, 4.0, 0.0], [0.5, 0.0, 1.0]])


def test_newton_takes_one_step_to_an_interior_maximum():
    f = Concave(A_CORRELATED, [0.3, -0.7, 0.9])  # within the largest step, _MAX_STEP
    theta, lml, counts = maximize_newton(f, np.zeros(3), BOX)
    np.testing.assert_allclose(theta, f.c, atol=1e-12)
    assert lml == pytest.approx(10.0, abs=1e-12)
    assert counts["n_iter"] == 1 and counts["n_hev"] == 1


@pytest.mark.parametrize("c", [[3.0, -0.5, 0.2], [2.5, 2.5, -4.0], [-5.0, 1.0, 0.0]])
@pytest.mark.parametrize("maximize, atol", [(maximize_newton, 1e-9), (maximize_lbfgsb, 1e-3)])
def test_maximum_outside_the_box_matches_bounded_least_squares(c, maximize, atol):
    f = Concave(A_CORRELATED, c)
    R = np.linalg.cholesky(A_CORRELATED).T  # (t - c)^T A (t - c) = |R t - R c|^2
    ref = lsq_linear(R, R @ np.asarray(c), bounds=(BOX[:, 0], BOX[:, 1]), tol=1e-12).x
    theta, lml, _ = maximize(f, np.zeros(3), BOX)
    np.testing.assert_allclose(theta, ref, atol=atol)  # L-BFGS-B stops at |g| ~ 1e-3 m / scale
    assert lml == pytest.approx(f.value(ref), abs=max(atol**2 * 10, 1e-12))
    assert np.all(theta >= BOX[:, 0]) and np.all(theta <= BOX[:, 1])


def test_newton_climbs_a_non_concave_function():
    f = Rosenbrock()
    theta, lml, counts = maximize_newton(f, np.array([-1.2, 1.0, -0.5]), BOX)
    np.testing.assert_allclose(theta, np.ones(3), atol=1e-5)
    assert lml > -1e-9 and counts["n_iter"] < 100


def test_newton_backs_off_where_the_value_is_minus_inf():
    class Walled(Concave):  # maximum at t2 = -1, beyond a wall at t2 = 0
        def value(self, theta):
            v = super().value(theta)
            return -np.inf if self.theta[2] < 0.0 else v

    f = Walled(np.eye(3), [0.5, 0.5, -1.0])
    theta0 = np.array([0.0, 0.0, 1.0])
    theta, lml, _ = maximize_newton(f, theta0, BOX)
    # the wall is not a bound, so the search stops at it, having backtracked from beyond
    assert np.isfinite(lml) and lml > f.value(theta0) and theta[2] == 0.0
    start = maximize_newton(f, np.array([0.0, 0.0, -0.5]), BOX)  # infeasible start: returned
    assert start[1] == -np.inf and start[2]["n_fev"] == 1
