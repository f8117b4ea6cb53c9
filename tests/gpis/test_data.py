import numpy as np
import pytest

from posecom.errors import DataError
from posecom.gpis.data import WrapObservation, training_set


def observation(k=5, a=4, complete=True, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return WrapObservation(0, "ccw", np.zeros(3), np.array([0.0, 0.0, 1.0]),
                           rng.uniform(0, 0.1, (k, 3)), n, rng.uniform(0, 0.1, (a, 3)), complete)


def test_training_set_labels_and_offsets():
    obs = observation()
    T = training_set([obs, observation(3, 2, seed=1)], offset=0.004)
    assert T.counts() == {"contact": 8, "arm": 6, "above": 8, "below": 8}
    first = T.wrap == 0
    c = T.X[first & (T.kind == "contact")]
    np.testing.assert_allclose(T.X[first & (T.kind == "above")], c + 0.004 * obs.contact_normals)
    np.testing.assert_allclose(T.X[first & (T.kind == "below")], c - 0.004 * obs.contact_normals)
    assert np.all(T.y[T.kind == "contact"] == 0) and np.all(T.y[T.kind == "below"] == -1)
    assert np.all(T.y[(T.kind == "arm") | (T.kind == "above")] == 1)
    assert set(T.wrap.tolist()) == {0, 1}


def test_arm_points_only_from_complete_wraps_and_ablation():
    T = training_set([observation(complete=False)])
    assert T.counts()["arm"] == 0
    T = training_set([observation()], use_arm_points=False)
    assert T.counts()["arm"] == 0 and T.counts()["contact"] == 5


def test_bad_normals_and_offset():
    obs = observation()
    obs.contact_normals = obs.contact_normals * 2
    with pytest.raises(DataError, match="unit"):
        training_set([obs])
    with pytest.raises(DataError, match="positive"):
        training_set([observation()], offset=0.0)
