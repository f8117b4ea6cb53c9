import math

import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.robot.kinematics import backbone
from posecom.wrapping.planar import planar_backbone, section_starts
from posecom.wrapping.planes import wrapping_planes


def test_default_set_is_twelve_wraps(default_spec):
    planes = wrapping_planes(default_spec)
    assert len(planes) == 12
    assert [p.direction for p in planes[:2]] == ["ccw", "cw"]
    tilts = sorted({p.tilt for p in planes})
    assert len(tilts) == 6
    assert tilts[0] == pytest.approx(math.radians(10)) and tilts[-1] == pytest.approx(
        math.radians(50))


def test_planes_contain_the_base_axis_and_stay_above_the_table(default_spec):
    for p in wrapping_planes(default_spec, 5, (0.0, math.pi / 2)):
        assert np.linalg.norm(p.normal) == pytest.approx(1.0)
        assert p.normal @ p.u_axis == pytest.approx(0.0, abs=1e-15)
        assert p.normal @ p.w_axis == pytest.approx(0.0, abs=1e-15)
        np.testing.assert_allclose(p.u_axis, [1, 0, 0])
        # w points up and away from the table edge: in-plane points with w >= 0 have z >= 0.
        assert p.w_axis[2] >= 0 and p.w_axis[1] >= -1e-15
        assert p.w_axis[2] == pytest.approx(math.sin(p.tilt))


def test_planar_kinematics_matches_3d_forward_kinematics(default_spec):
    rng = np.random.default_rng(0)
    for p in wrapping_planes(default_spec):
        s = rng.uniform(0.02, 0.15, 4)
        k = rng.uniform(-60, 60, 4)
        sigma = np.linspace(0, s.sum(), 97)
        uw, heading, _ = planar_backbone(s, k, sigma)
        points, tangents, _ = backbone(p.to_config(s, k), sigma, default_spec.base)
        np.testing.assert_allclose(points, p.to_world(uw), atol=1e-12)
        expected = np.cos(heading)[:, None] * p.u_axis + np.sin(heading)[:, None] * p.w_axis
        np.testing.assert_allclose(tangents, expected, atol=1e-12)
        # Every point of a planar configuration lies in its plane.
        np.testing.assert_allclose(points @ p.normal, 0.0, atol=1e-12)
        starts, _ = section_starts(s, k)
        np.testing.assert_allclose(starts[-1], uw[-1], atol=1e-12)


def test_config_round_trip(default_spec):
    p = wrapping_planes(default_spec)[3]
    s, k = np.array([0.05, 0.03, 0.1]), np.array([10.0, -20.0, 0.0])
    config = p.to_config(s, k)
    assert np.all(config[:, 1] >= 0) and np.all(np.abs(config[:, 2]) <= math.pi)
    s2, k2 = p.from_config(config)
    np.testing.assert_allclose(s2, s)
    np.testing.assert_allclose(k2, k)


def test_initial_configurations_differ_by_direction(default_spec):
    ccw, cw = wrapping_planes(default_spec)[:2]
    s, k = ccw.initial_planar(default_spec)
    assert np.all(k == 0) and np.all(s == default_spec.s_min)
    s, k = cw.initial_planar(default_spec)
    assert k[0] > 0 and np.all(k[1:] == 0)
    assert k[0] <= default_spec.kappa_max


@pytest.mark.parametrize("kwargs", [{"count": 0}, {"tilt_range": (0.5, 0.2)},
                                    {"tilt_range": (0.0, 2.0)}, {"directions": ("up",)}])
def test_bad_plane_sets_raise(default_spec, kwargs):
    with pytest.raises(ConfigError):
        wrapping_planes(default_spec, **kwargs)
