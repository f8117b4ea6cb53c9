import math

import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.robot.kinematics import backbone
from posecom.scene.objects import place_on_table
from posecom.wrapping.planar import planar_backbone, section_starts
from posecom.wrapping.planes import (
    AXIS_CLEARANCE,
    LOW_PLANE_HEIGHT,
    PLANE_SPACING,
    planes_for_region,
    wrapping_planes,
)

PAPER_REGION = [[0.0, 0.1], [0.0, 0.1], [0.0, 0.08]]
WORKSPACE = [[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]]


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


def tilts_of(planes):
    return np.array(sorted({p.tilt for p in planes}))


def cylinder_surface(radius=0.035, height=0.25, n_angle=90, n_height=101, n_radius=12):
    """Points (k, 3) on a cylinder (trimesh's: axis z, centred at 0) placed by place_on_table."""
    import trimesh

    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=n_angle)
    theta = np.linspace(0, 2 * np.pi, n_angle, endpoint=False)
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    side = [np.column_stack([radius * ring, np.full(n_angle, z)])
            for z in np.linspace(-height / 2, height / 2, n_height)]
    caps = [np.column_stack([r * ring, np.full(n_angle, z)])
            for r in np.linspace(0, radius, n_radius) for z in (-height / 2, height / 2)]
    return np.concatenate(side + caps) + place_on_table(mesh.vertices)[:3, 3]


def test_paper_region_gives_the_papers_six_tilts(default_spec):
    planes = planes_for_region(default_spec, PAPER_REGION)
    tilts = tilts_of(planes)
    assert len(tilts) == 6 and len(planes) == 12
    assert [p.direction for p in planes[:2]] == ["ccw", "cw"]
    assert [p.index for p in planes] == sorted(p.index for p in planes)
    np.testing.assert_allclose(np.degrees(tilts[[0, -1]]), [5.7106, 75.9638], atol=1e-4)


def test_workspace_planes_follow_the_formula(default_spec):
    planes = planes_for_region(default_spec, WORKSPACE)
    tilts = tilts_of(planes)
    assert tilts[0] == pytest.approx(math.atan(LOW_PLANE_HEIGHT / 0.2))
    assert tilts[-1] == pytest.approx(math.radians(85))  # atan(0.3 / 0.02) = 86.2 deg, capped
    rho_max = math.hypot(0.2, 0.3)
    n = math.ceil((tilts[-1] - tilts[0]) * rho_max / PLANE_SPACING) + 1
    assert len(tilts) == n == 16
    assert np.diff(tilts).max() * rho_max <= PLANE_SPACING + 1e-12
    # The top edge rule with a near edge beyond AXIS_CLEARANCE.
    region = [[0.0, 0.1], [0.04, 0.1], [0.0, 0.08]]
    assert tilts_of(planes_for_region(default_spec, region))[-1] == pytest.approx(
        math.atan(0.08 / 0.04))
    assert AXIS_CLEARANCE == 0.02


def test_workspace_planes_cover_a_tall_cylinder(default_spec):
    points = cylinder_surface()
    assert points[:, 2].max() == pytest.approx(0.25)
    # Footprint centre max(0.05, 0.035 + 0.02); trimesh's 90-gon is not exactly round.
    np.testing.assert_allclose(points[:, :2].mean(axis=0), [0.055, 0.055], atol=1e-4)
    planes = planes_for_region(default_spec, WORKSPACE)
    normals = np.array([p.normal for p in planes])
    origins = np.array([p.origin for p in planes])
    gap = np.abs(np.einsum("kpi,pi->kp", points[:, None, :] - origins, normals)).min(axis=1)
    assert gap.max() <= PLANE_SPACING / 2 + 1e-9


@pytest.mark.parametrize(("region", "spacing", "message"), [
    ([[0.0, 0.1], [-0.1, -0.02], [0.0, 0.08]], PLANE_SPACING, "wrapping side"),
    ([[0.0, 0.1], [0.02, 0.2], [0.0, 0.0005]], PLANE_SPACING, "too low"),
    (PAPER_REGION, 0.0, "spacing"),
])
def test_bad_regions_raise(default_spec, region, spacing, message):
    with pytest.raises(ConfigError, match=message):
        planes_for_region(default_spec, region, spacing)


def test_a_plane_of_another_robot_or_an_unknown_direction_is_refused(default_spec):
    """A plane made for one base pose and planned with another would put the arm points (in
    the spec's frame) centimetres from the contacts (in the plane's): refused, as is a plane
    of an unknown direction or tilt."""
    import math

    from posecom.errors import ConfigError
    from posecom.scene import builtin_object
    from posecom.wrapping import WrapPlane, plan_wrap, wrapping_planes

    sphere = builtin_object("sphere")
    plane = wrapping_planes(default_spec)[4]
    turned = default_spec.replace(base_tangent=(0.0, 1.0, 0.0))
    with pytest.raises(ConfigError, match="of a robot with another base pose"):
        plan_wrap(sphere.distance, turned, plane)
    assert plan_wrap(sphere.distance, default_spec, plane).status == "complete"
    with pytest.raises(ValueError, match="Expected a direction among"):
        WrapPlane(0, 0.5, "up", default_spec.base)
    with pytest.raises(ValueError, match="Expected a tilt from the table in radians"):
        WrapPlane(0, math.nan, "ccw", default_spec.base)
