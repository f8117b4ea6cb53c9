import numpy as np
import pytest

from posecom.gpis.data import WrapObservation
from posecom.sensing.noise import perturb_contacts, perturb_observation

N = 20_000


def contacts(k, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.standard_normal((k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p = np.array([0.05, 0.05, 0.03]) + 0.03 * n
    return p, n


def angles(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


def test_zero_noise_is_identity():
    p, n = contacts(50)
    q, m = perturb_contacts(p, n, 0.0, 0.0, np.random.default_rng(1))
    assert np.array_equal(q, p) and np.array_equal(m, n)
    assert q is not p and m is not n


def test_position_std_is_matched():
    p, n = contacts(N)
    std = 0.002
    q, m = perturb_contacts(p, n, std, 0.0, np.random.default_rng(2))
    d = q - p
    assert np.allclose(d.mean(axis=0), 0.0, atol=4 * std / np.sqrt(N))
    assert np.all(np.abs(d.std(axis=0) / std - 1.0) < 0.03)  # each axis
    assert np.array_equal(m, n)  # normals untouched


@pytest.mark.parametrize("std", [0.02, 0.1])
def test_normals_unit_and_rayleigh_mean_angle(std):
    p, n = contacts(N)
    q, m = perturb_contacts(p, n, 0.0, std, np.random.default_rng(3))
    assert np.array_equal(q, p)
    assert np.allclose(np.linalg.norm(m, axis=1), 1.0, atol=1e-12)
    a = angles(n, m)
    assert abs(a.mean() / (std * np.sqrt(np.pi / 2)) - 1.0) < 0.05
    assert abs(np.sqrt(np.mean(a ** 2)) / (std * np.sqrt(2)) - 1.0) < 0.05
    # The rotation axis is uniform about the normal: the tangential shift has no mean direction.
    assert np.linalg.norm((m - n).mean(axis=0)) < 0.1 * a.mean()


def test_seeded_reproducibility_and_independence_of_draws():
    p, n = contacts(100)
    a = perturb_contacts(p, n, 0.001, 0.05, np.random.default_rng(7))
    b = perturb_contacts(p, n, 0.001, 0.05, 7)
    c = perturb_contacts(p, n, 0.001, 0.05, np.random.default_rng(8))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    # Switching the position noise off leaves the normal noise's samples as they were.
    d = perturb_contacts(p, n, 0.0, 0.05, np.random.default_rng(7))
    assert np.array_equal(a[1], d[1])


def test_perturb_observation_returns_a_new_observation():
    p, n = contacts(20)
    arm = np.zeros((3, 3))
    obs = WrapObservation(2, "cw", np.zeros(3), np.array([0.0, 0.0, 1.0]), p, n, arm, True, 0.3)
    noisy = perturb_observation(obs, 0.001, 0.05, np.random.default_rng(0))
    assert noisy is not obs
    assert np.array_equal(obs.contact_points, p)  # the original is untouched
    assert not np.allclose(noisy.contact_points, p)
    assert np.allclose(np.linalg.norm(noisy.contact_normals, axis=1), 1.0)
    assert noisy.arm_points is arm and noisy.complete and noisy.key == "2cw"
    same = perturb_observation(obs, 0.0, 0.0, 0)
    assert np.array_equal(same.contact_points, p) and np.array_equal(same.contact_normals, n)


def test_bad_input_is_rejected():
    p, n = contacts(5)
    with pytest.raises(ValueError, match="position_std"):
        perturb_contacts(p, n, -1.0, 0.0)
    with pytest.raises(ValueError, match="unit normals"):
        perturb_contacts(p, 2 * n, 0.0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        perturb_contacts(p, n[:3], 0.0, 0.0)
    q, m = perturb_contacts(np.zeros((0, 3)), np.zeros((0, 3)), 0.01, 0.01, 0)
    assert q.shape == (0, 3) and m.shape == (0, 3)
