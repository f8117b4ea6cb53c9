"""The self-checks of the derivative GP of benchmarks/bench_normals.py, on synthetic data.

``benchmarks/`` is not a package: the module is loaded from its file.
"""

import numpy as np
import pytest

from benchmark_module import load_benchmark
from posecom.gpis.prior import HullMean, SphereMean, ZeroMean


@pytest.fixture()
def dgp():
    return load_benchmark("_derivative_gp")


@pytest.mark.parametrize("prior", [ZeroMean, SphereMean, lambda: HullMean(table=0.0)])
def test_mean_gradient_matches_finite_differences(dgp, prior):
    assert dgp.check_mean_gradient(prior=prior()) < 1e-4


def test_without_gradient_rows_equals_gpis(dgp):
    assert dgp.check_equals_gpis() <= 1e-8


def test_grid_mean_equals_predict_with_gradient_rows(dgp):
    assert dgp.check_grid_equals_predict() <= 1e-10


def test_gradient_check_fails_without_the_prior_gradient(dgp, monkeypatch):
    monkeypatch.setattr(dgp, "prior_gradient", lambda prior, X, h=None: np.zeros((len(X), 3)))
    with pytest.raises(AssertionError):
        dgp.check_mean_gradient(prior=SphereMean())


def test_gpis_check_fails_on_a_kernel_off_by_1e_6(dgp, monkeypatch):
    kernel = dgp.se_kernel
    monkeypatch.setattr(dgp, "se_kernel", lambda A, B, sf, ell: kernel(A, B, sf, ell) * (1 + 1e-6))
    with pytest.raises(AssertionError):
        dgp.check_equals_gpis()
