"""The third initial configuration, ``cw-low``: aimed at the side that faces the base."""

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from posecom.region import PAPER_REGION
from posecom.robot.kinematics import backbone
from posecom.scene import testset
from posecom.scene.objects import SceneObject
from posecom.simulator.session import planes_for
from posecom.wrapping.clearance import check_initial_clearance
from posecom.wrapping.planes import ALL_DIRECTIONS, DIRECTIONS, planes_for_region
from posecom.wrapping.planner import plan_wrap

WORKSPACE = np.array([[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]])


def scene_object(mesh, name="thing"):
    return SceneObject(name, "test", mesh, np.eye(4))


def taxel_distances(obj, spec, config):
    """Unsigned distance of every taxel of ``config`` to ``obj`` (libigl through trimesh's
    own closest-point query would need rtree; the scene's engine is libigl's AABB tree)."""
    length = config[:, 0].sum()
    h = spec.taxel_spacing
    taxels = np.append(np.arange(0, length - 0.25 * h, h), length)
    return obj.distance.query(backbone(config, taxels, spec.base)[0])[0]


def test_the_riser_turns_45_degrees_and_only_it_must_clear(default_spec):
    spec = default_spec
    plane = planes_for_region(spec, WORKSPACE, directions=["cw-low"])[3]
    s, k = plane.initial_planar(spec)
    np.testing.assert_allclose(s, spec.s_min)
    assert k[0] * s[0] == pytest.approx(math.radians(45.0)) and not k[1:].any()
    assert plane.wrap_sign == -1.0
    np.testing.assert_array_equal(plane.rigid_start(spec), plane.initial_config(spec)[:1])
    cw = planes_for_region(spec, WORKSPACE, directions=["cw"])[3]
    assert len(cw.rigid_start(spec)) == spec.n_sections


def test_the_default_wrap_set_has_three_directions_off_the_paper_region(default_spec):
    assert len(planes_for(default_spec, WORKSPACE)) == 48
    assert {p.direction for p in planes_for(default_spec, WORKSPACE)} == set(ALL_DIRECTIONS)
    paper = planes_for(default_spec, PAPER_REGION)
    assert len(paper) == 12 and {p.direction for p in paper} == set(DIRECTIONS)


@pytest.fixture(scope="module")
def cone_wraps(default_spec):
    obj = testset.testset_object("cone")
    planes = [p for p in planes_for(default_spec, WORKSPACE) if p.index in (0, 2, 4)]
    return obj, {(p.index, p.direction): plan_wrap(obj.distance, default_spec, p)
                 for p in planes}


def test_cw_low_touches_the_base_facing_side_the_paper_wraps_leave(cone_wraps, default_spec):
    # The blind spot of docs/results.md: on the lower planes of the cone the ccw and cw wraps
    # leave the quarter facing the base untouched; cw-low touches it.
    obj, wraps = cone_wraps
    base = default_spec.base[:3, 3]
    for index in (0, 2, 4):
        paper = np.concatenate([wraps[index, d].contacts.point for d in DIRECTIONS])
        low = wraps[index, "cw-low"].contacts
        assert len(low.point), index
        new = cKDTree(paper).query(low.point)[0] > 0.005
        facing = np.sum(low.normal * (base - low.point), axis=1) > 0
        assert np.count_nonzero(new & facing) >= 4, index
        # contacts on the surface, normals outward (the cone's axis is vertical)
        np.testing.assert_allclose(obj.distance.query(low.point)[0], 0.0, atol=1e-9)


def test_every_cw_low_configuration_is_admissible(cone_wraps, default_spec):
    obj, wraps = cone_wraps
    clear = default_spec.radius - default_spec.contact_tolerance
    for (_, direction), wrap in wraps.items():
        if direction == "cw-low":
            for config in wrap.trajectory:
                assert taxel_distances(obj, default_spec, config).min() >= clear - 1e-9


def test_a_straight_arc_into_the_object_gives_way_at_the_start(default_spec):
    # A box 2 cm from the base axis (default placement) and 3 cm along it: the cw-low arm
    # past its riser points into it, so the initial configuration as planned penetrates; the
    # wrap starts relaxed. (Over the riser's own 2 cm, nothing could give way.)
    spec = default_spec
    mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).apply_translation([0.08, 0.07, 0.05])
    obj = scene_object(mesh, "box")
    plane = planes_for_region(spec, WORKSPACE, directions=["cw-low"])[4]
    clear = spec.radius - spec.contact_tolerance
    assert taxel_distances(obj, spec, plane.initial_config(spec)).min() < clear
    check_initial_clearance(obj, spec, [plane])  # the riser clears it: not refused
    wrap = plan_wrap(obj.distance, spec, plane)
    assert taxel_distances(obj, spec, wrap.trajectory[0]).min() >= clear - 1e-9
    assert len(wrap.contacts.point) > 0
    np.testing.assert_array_equal(wrap.initial_config, wrap.trajectory[0])


def test_a_start_that_cannot_give_way_reports_no_contact(default_spec):
    # A ball on the riser itself: nothing before the free arc can move, so the wrap is given
    # up at its start, and the taxels in the ball report nothing (they would be contacts
    # with the inside of the object).
    spec = default_spec
    plane = planes_for_region(spec, WORKSPACE, directions=["cw-low"])[8]
    s, k = plane.initial_planar(spec)
    theta = k[0] * s[0]
    middle = plane.to_world(np.array([[math.sin(theta / 2), 1 - math.cos(theta / 2)]]) / k[0])
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.004).apply_translation(middle[0])
    wrap = plan_wrap(scene_object(ball, "ball").distance, spec, plane)
    assert wrap.status == "partial" and "initial configuration penetrates" in wrap.reason
    assert len(wrap.contacts.point) == 0
    assert wrap.swept_points.shape == (0, 3)  # the rejected start swept no free space
