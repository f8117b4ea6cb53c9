"""Refusing objects that block the arm's initial configurations."""

import pytest
import trimesh

from posecom.errors import MeshError
from posecom.scene.objects import SceneObject, builtin_object, place_on_table
from posecom.wrapping.clearance import CLEARANCE_MARGIN, check_initial_clearance
from posecom.wrapping.planes import planes_for_region, wrapping_planes

WORKSPACE = [[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]]


def scene_object(mesh, name="thing"):
    return SceneObject(name, "test", mesh, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                            [0, 0, 0, 1]])


def box(y_lo, width=0.1, height=0.1):
    """A box ``width`` wide and deep on the table, footprint y from ``y_lo``, x from 0.03.

    x starts clear of the ``cw`` risers (they curl up within x < 1.2 cm of the base).
    """
    mesh = trimesh.creation.box(extents=(width, width, height))
    return scene_object(mesh.apply_translation([0.03 + width / 2, y_lo + width / 2, height / 2]))


@pytest.mark.parametrize("planes", ["default", "workspace"])
def test_clear_objects_pass(default_spec, planes):
    planes = (wrapping_planes(default_spec) if planes == "default"
              else planes_for_region(default_spec, WORKSPACE))
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    small = scene_object(sphere.apply_translation([0.05, 0.05, 0.03]), "small sphere")
    assert check_initial_clearance(small, default_spec, planes) > 0.01
    for name in ("bottle", "sphere"):
        assert check_initial_clearance(builtin_object(name), default_spec, planes) > 0.01
    can = trimesh.creation.cylinder(radius=0.05, height=0.25, sections=64)
    can.apply_transform(place_on_table(can.vertices))  # 10 cm wide: 2 cm from both axes
    assert check_initial_clearance(scene_object(can, "can"), default_spec, planes) > 0.01


def test_a_box_over_the_base_axis_is_refused(default_spec):
    planes = wrapping_planes(default_spec)
    with pytest.raises(MeshError) as info:
        check_initial_clearance(box(-0.01), default_spec, planes)
    message = str(info.value)
    assert "\n" not in message
    assert message == ("the object blocks the arm's initial configuration on plane 0 ccw (it "
                       "intersects the arm): move it away from the base axis (default placement "
                       "keeps 2 cm), scale it down, or use a robot whose initial configuration "
                       "clears it (its kappa_max and sections set where the arm starts)")


def test_a_box_grazing_the_arm_is_refused_with_its_distance(default_spec):
    planes = planes_for_region(default_spec, WORKSPACE)
    y_lo = default_spec.radius + 0.0004  # the arm surface 0.4 mm from the box
    with pytest.raises(MeshError, match=r"on plane 0 ccw \(0\.4 mm from the arm\): move it away"):
        check_initial_clearance(box(y_lo), default_spec, planes)
    gap = check_initial_clearance(box(y_lo + CLEARANCE_MARGIN), default_spec, planes)
    assert gap == pytest.approx(CLEARANCE_MARGIN + 0.0004, abs=1e-9)


def test_an_object_enclosing_the_base_is_refused(default_spec):
    big = scene_object(trimesh.creation.box(extents=(0.5, 0.5, 0.5)))
    with pytest.raises(MeshError, match="intersects the arm"):
        check_initial_clearance(big, default_spec, wrapping_planes(default_spec))
