import numpy as np
import pytest

from posecom.robot.ik import arc_through, planar_section_ik, section_ik
from posecom.robot.kinematics import (
    arc_displacement,
    backbone,
    forward_kinematics,
    sample_backbone,
    section_transform,
)


def random_config(rng, n=3, kappa_max=40.0):
    s = rng.uniform(0.02, 0.15, n)
    kappa = rng.uniform(0, kappa_max, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([s, kappa, phi])


def test_quarter_circle_closed_form():
    r = 0.05
    T = section_transform(np.pi / 2 * r, 1 / r, 0.0)
    # Bends toward +x: a quarter circle of radius r ends at (r, 0, r) heading along +x.
    np.testing.assert_allclose(T[:3, 3], [r, 0, r], atol=1e-15)
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-15)


def test_phi_rotates_bending_plane():
    r, phi = 0.04, 0.7
    T = section_transform(np.pi * r, 1 / r, phi)  # half circle: ends 2r away laterally
    np.testing.assert_allclose(T[:3, 3], [2 * r * np.cos(phi), 2 * r * np.sin(phi), 0], atol=1e-15)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-15)


def test_rotation_is_orthonormal():
    rng = np.random.default_rng(0)
    for s, k, p in random_config(rng, 20):
        R = section_transform(s, k, p)[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-13)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_straight_limit_is_continuous():
    s = 0.1
    straight = section_transform(s, 0.0, 0.3)
    np.testing.assert_allclose(straight[:3, 3], [0, 0, s], atol=0)
    for kappa in (1e-12, 1e-9, 1e-6):
        T = section_transform(s, kappa, 0.3)
        # Lateral offset is s^2 kappa / 2 to first order: no lost digits near 0.
        lateral = np.hypot(*T[:2, 3])
        assert lateral == pytest.approx(s * s * kappa / 2, rel=1e-6)
        np.testing.assert_allclose(T[:3, 3], straight[:3, 3], atol=1e-6 * s)


def test_arc_displacement_matches_textbook():
    rng = np.random.default_rng(1)
    s = rng.uniform(0.01, 0.2, 50)
    k = rng.uniform(-50, 50, 50)
    a, b = arc_displacement(s, k)
    np.testing.assert_allclose(a, np.sin(k * s) / k, rtol=1e-12)
    np.testing.assert_allclose(b, (1 - np.cos(k * s)) / k, rtol=1e-9, atol=1e-15)


def test_forward_kinematics_shape_and_base():
    config = random_config(np.random.default_rng(2), 4)
    base = np.eye(4)
    base[:3, 3] = [1, 2, 3]
    frames = forward_kinematics(config, base)
    assert frames.shape == (5, 4, 4)
    np.testing.assert_allclose(frames[0], base)
    for i in range(4):
        np.testing.assert_allclose(frames[i + 1], frames[i] @ section_transform(*config[i]))


def test_arc_length_preserved():
    config = random_config(np.random.default_rng(3), 3)
    sigma = np.linspace(0, config[:, 0].sum(), 20001)
    points, tangents, _ = backbone(config, sigma)
    length = np.linalg.norm(np.diff(points, axis=0), axis=1).sum()
    assert length == pytest.approx(config[:, 0].sum(), rel=1e-7)
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), 1.0, atol=1e-12)
    # Tangent equals the derivative of position (central differences).
    d = np.gradient(points, sigma, axis=0)[1:-1]
    # (a curvature jump at section joints gives a first-order error h * dkappa there)
    np.testing.assert_allclose(d, tangents[1:-1], atol=5e-4)


def test_backbone_ends_at_section_frames():
    config = random_config(np.random.default_rng(4), 3)
    frames = forward_kinematics(config)
    ends = np.cumsum(config[:, 0])
    points, tangents, section = backbone(config, np.concatenate([[0], ends]))
    np.testing.assert_allclose(points, frames[:, :3, 3], atol=1e-14)
    np.testing.assert_allclose(tangents, frames[:, :3, 2], atol=1e-14)
    assert section.tolist() == [0, 1, 2, 2]


def test_sample_backbone_spacing():
    config = random_config(np.random.default_rng(5), 3)
    points, _, _, sigma = sample_backbone(config, 0.01)
    assert sigma[-1] == pytest.approx(config[:, 0].sum())
    assert np.all(np.diff(sigma) <= 0.01 + 1e-12)


def test_planar_config_stays_in_plane():
    # Later sections bend in the first section's plane when phi_i is phi_1 or phi_1 + pi.
    phi = 0.6
    config = np.array([[0.05, 20, phi], [0.05, 30, phi - np.pi], [0.04, 10, phi]])
    points, _, _ = backbone(config, np.linspace(0, 0.14, 200))
    normal = np.array([-np.sin(phi), np.cos(phi), 0])
    np.testing.assert_allclose(points @ normal, 0, atol=1e-14)


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), [[0.1, -1, 0]], [[0.0, 1, 0]],
                                 [[np.nan, 1, 0]]])
def test_bad_config_raises(bad):
    with pytest.raises(ValueError, match="Expected"):
        forward_kinematics(bad)


def test_ik_fk_round_trip_3d():
    rng = np.random.default_rng(6)
    for _ in range(200):
        start = forward_kinematics(random_config(rng, 2))[-1]
        s = rng.uniform(0.02, 0.15)
        kappa = rng.uniform(0, min(40.0, 1.9 * np.pi / s))
        phi = rng.uniform(-np.pi, np.pi)
        target = (start @ section_transform(s, kappa, phi))[:3, 3]
        solved, exact = section_ik(start, target, (0.02, 0.15), 100.0)
        assert exact
        assert solved[0] == pytest.approx(s, rel=1e-9)
        assert solved[1] == pytest.approx(kappa, rel=1e-7, abs=1e-9)
        reached = (start @ section_transform(*solved))[:3, 3]
        np.testing.assert_allclose(reached, target, atol=1e-12)


def test_arc_through_straight_target():
    s, k = arc_through(0.1, 0.0)
    assert (s, k) == (pytest.approx(0.1), 0.0)


def test_constrained_ik_respects_bounds_and_is_optimal():
    rng = np.random.default_rng(7)
    s_min, s_max, k_max = 0.02, 0.15, 30.0
    grid_s, grid_k = np.meshgrid(np.linspace(s_min, s_max, 400), np.linspace(-k_max, k_max, 400))
    ga, gb = arc_displacement(grid_s, grid_k)
    for _ in range(40):
        a, b = rng.uniform(-0.2, 0.25, 2)
        s, k, _ = planar_section_ik(a, b, s_min, s_max, k_max)
        assert s_min <= s <= s_max and abs(k) <= k_max
        pa, pb = arc_displacement(s, k)
        ours = np.hypot(pa - a, pb - b)
        brute = np.min(np.hypot(ga - a, gb - b))
        # Never worse than a dense brute-force search of the box (its grid error ~ 1e-4 m).
        assert ours <= brute + 1e-9


def test_section_samples_of_many_configurations_are_their_backbones():
    """The batched chain gives backbone() of each configuration at the same arc lengths."""
    from posecom.robot.kinematics import section_samples

    rng = np.random.default_rng(3)
    configs = np.stack([np.column_stack([rng.uniform(0.02, 0.1, 3), rng.uniform(0, 20, 3),
                                         rng.uniform(-np.pi, np.pi, 3)]) for _ in range(5)])
    base = np.eye(4)
    base[:3, 3] = [0.1, -0.2, 0.05]
    P = section_samples(configs, 4, base)
    assert P.shape == (5, 3, 4, 3)
    for config, points in zip(configs, P, strict=True):
        starts = np.concatenate([[0.0], np.cumsum(config[:-1, 0])])
        arc = (starts[:, None] + config[:, :1] * np.arange(1, 5) / 4).ravel()
        np.testing.assert_allclose(points.reshape(-1, 3), backbone(config, arc, base)[0],
                                   rtol=0, atol=1e-14)
