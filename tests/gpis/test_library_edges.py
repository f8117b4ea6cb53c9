"""The estimators used as a library: a refit forgets the old data, a warm start on other data
is a new fit, coordinates in millimetres are said so, and bad shapes are one clear error."""

import warnings

import numpy as np
import pytest

from posecom.errors import DataError, PosecomWarning, ResourceError
from posecom.gpis import (
    GPIS,
    HullMean,
    LocalGPIS,
    SparseGPIS,
    SphereMean,
    WrapObservation,
    extract_isosurface,
    training_set,
)

RNG = np.random.default_rng(1)


def _ball(centre, radius, n=300, half=0.05):
    X = RNG.uniform(-half, half, (n, 3)) + centre
    return X, np.sign(np.linalg.norm(X - centre, axis=1) - radius)


def test_predict_mean_after_a_refit_is_of_the_new_data():
    """Before: the KD-tree of the first data stayed, and near the new data the mean was the
    prior's (0)."""
    XA, yA = _ball(np.full(3, 0.05), 0.03, 150)
    XB, yB = _ball(np.full(3, 0.5), 0.03, 150)
    model = GPIS(optimize=False).fit(XA, yA)
    model.predict_mean(XA[:3])
    model.fit(XB, yB)
    np.testing.assert_allclose(model.predict_mean(XB[:20]), model.predict(XB[:20]), atol=1e-6)
    assert np.abs(model.predict(XB[:20])).max() > 0.5


@pytest.mark.parametrize("cls", [LocalGPIS, SparseGPIS])
def test_a_warm_start_on_other_data_is_a_new_fit(cls):
    """Kept hyperparameters only for the previous rows and more (an incremental update): on
    other data the fit optimises, as the GPIS does, and its LML is of its own rows."""
    warnings.simplefilter("ignore", PosecomWarning)
    XA, yA = _ball(np.full(3, 0.05), 0.03)
    XB, yB = _ball(np.full(3, 0.05), 0.009, half=0.015)
    first = cls().fit(XA, yA)
    warm, cold = cls().fit(XB, yB, warm_start=first), cls().fit(XB, yB)
    assert warm.n_fev_ > 0 and warm.length_scale_ == pytest.approx(cold.length_scale_, rel=1e-3)
    assert warm.log_marginal_likelihood_value_ == pytest.approx(
        cold.log_marginal_likelihood_value_, rel=1e-6)
    grown = np.vstack([XA, XA[:20] + 1e-3]), np.concatenate([yA, yA[:20]])
    kept = cls().fit(*grown, warm_start=first)  # the same rows and a few more: kept
    assert kept.n_fev_ == 0 and kept.theta_.tolist() == first.theta_.tolist()
    assert kept.log_marginal_likelihood_value_ != first.log_marginal_likelihood_value_


def test_a_local_gpis_whose_experts_hold_every_row_does_not_warn():
    X, y = _ball(np.full(3, 0.05), 0.03, 120)
    hyper = dict(sigma_f=0.7, length_scale=0.02, sigma_n=0.05, optimize=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PosecomWarning)
        local = LocalGPIS(merge=False, cell=1.0, **hyper).fit(X, y)
    Q = RNG.uniform(-0.05, 0.15, (500, 3))
    np.testing.assert_allclose(local.predict(Q), GPIS(**hyper).fit(X, y).predict(Q), atol=1e-9)


def test_coordinates_in_millimetres_are_said_so():
    X, y = _ball(np.full(3, 0.05), 0.03, 200)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PosecomWarning)
        GPIS().fit(X, y)  # metres: no warning
    with pytest.warns(PosecomWarning, match=r"X spans \d+\.\d m, \d{3} times the largest "
                                            r"length scale 0.2 m: are the coordinates in mill"):
        GPIS().fit(X * 1000, y)
    with (pytest.raises(ResourceError, match="a lattice of .* cells .* in millimetres"),
          warnings.catch_warnings()):
        warnings.simplefilter("ignore", PosecomWarning)
        SparseGPIS().fit(X * 1000, y)


def test_a_wrap_of_wrongly_shaped_arrays_is_refused_by_the_training_set():
    n = RNG.normal(size=(20, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = np.array([0.05, 0.05, 0.04])
    P = c + 0.03 * n
    up, none = np.array([0, 0, 1.0]), np.zeros((0, 3))
    with pytest.raises(DataError, match=r"contact_points has shape \(3, 20\)"):
        training_set([WrapObservation(0, "ccw", c, up, P.T, n, none, False)])
    with pytest.raises(DataError, match="20 contact points but 19 contact normals"):
        training_set([WrapObservation(0, "ccw", c, up, P, n[:19], none, False)])
    assert len(training_set([WrapObservation(0, "ccw", c, up, P, n, none, False)])) == 60


def test_priors_and_the_isosurface_refuse_bad_shapes_in_one_line():
    X, y = _ball(np.full(3, 0.05), 0.03, 200)
    y[:10] = 0
    for prior in (SphereMean(), HullMean()):
        prior.fit(X, y)
        with pytest.raises(ValueError, match=r"shape \(m, 3\)|of shape"):
            prior(np.array([0.05, 0.05, 0.05]))
        with pytest.raises(ValueError, match=r"Expected y of shape \(200,\)"):
            type(prior)().fit(X, y[:5])
    model = GPIS(prior="sphere").fit(X, y)
    with pytest.raises(ValueError, match="support"):
        extract_isosurface(model, [[0, .1], [0, .1], [0, .08]], support=[0.05, 0.05, 0.05])
    thin = extract_isosurface(model, [[0, .1], [0, .1], [.05, .05 + 1e-6]], 0.004)
    assert thin.grid_mean.shape[2] == 2 and np.all(np.isfinite(thin.spacing))
