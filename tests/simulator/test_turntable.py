"""The turntable: (angle, plane) candidates in the object frame and wraps mapped back."""

import json
import math

import numpy as np
import pytest
import trimesh

from posecom.errors import ConfigError, MeshError
from posecom.region import resolve_region
from posecom.robot.kinematics import backbone
from posecom.scene.objects import SceneObject
from posecom.simulator.session import candidate_planes, planes_for
from posecom.simulator.turntable import (
    Turntable,
    TurntableScene,
    footprint_centre,
    parse_turntable,
    plane_count,
    turn_matrix,
    turned_object,
    turntable_candidates,
)
from posecom.wrapping.planner import plan_wrap

QUARTER = (0.0, math.pi / 2, math.pi, 1.5 * math.pi)


@pytest.fixture(scope="module")
def planes(default_spec):
    return planes_for(default_spec, resolve_region("paper"))


def _box(centre, extents):
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation((centre[0], centre[1], extents[2] / 2))
    return SceneObject("box", "test", mesh, np.eye(4))


def _apply(T, points):
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def test_turn_matrix_turns_about_the_axis_and_is_exact_at_zero():
    assert np.array_equal(turn_matrix(0.0, (0.03, 0.07)), np.eye(4))
    T = turn_matrix(math.pi / 2, (0.05, 0.05))
    assert _apply(T, [[0.05, 0.05, 0.02]])[0] == pytest.approx([0.05, 0.05, 0.02])
    assert _apply(T, [[0.06, 0.05, 0.0]])[0] == pytest.approx([0.05, 0.06, 0.0])  # ccw, above
    assert T @ turn_matrix(-math.pi / 2, (0.05, 0.05)) == pytest.approx(np.eye(4))


@pytest.mark.parametrize("angles, axis, message", [
    ((0.0, math.nan), (0.05, 0.05), "finite"),
    ((), (0.05, 0.05), "at least one"),
    ((0.0, 2 * math.pi), (0.05, 0.05), "0 and 360 deg are the same table position"),
    ((0.0, 1.0), (0.05, math.inf), "two finite numbers"),
])
def test_turntable_refuses_bad_values_in_one_line(angles, axis, message):
    with pytest.raises(ConfigError, match=message) as err:
        Turntable(axis, angles)
    assert "\n" not in str(err.value)


def test_axis_outside_the_region_is_refused():
    with pytest.raises(ConfigError, match=r"outside the query region's floor.*--turntable-axis"):
        Turntable((0.25, 0.05), (0.0,)).check_region([[0, 0.2], [0, 0.2], [0, 0.3]])


def test_command_line_angles_are_degrees_converted_once():
    table = parse_turntable("0,90,180,270", None, default_axis=(0.05, 0.06))
    assert table.angles == pytest.approx(QUARTER)
    assert table.axis == (0.05, 0.06)
    assert parse_turntable("0,45", "0.1,0.08").axis == (0.1, 0.08)
    assert parse_turntable(None) is None
    with pytest.raises(ConfigError, match="needs --turntable"):
        parse_turntable(None, "0.1,0.1")
    with pytest.raises(ConfigError, match="comma-separated angles in degrees"):
        parse_turntable("0;90", None, default_axis=(0.05, 0.05))
    assert Turntable.from_dict(table.to_dict()) == table


def test_angle_zero_gives_exactly_the_robots_candidates(planes):
    table = Turntable((0.04, 0.06), QUARTER)
    turned = turntable_candidates(planes, table)
    n = plane_count(planes)
    assert n == 6 and len(turned) == 4 * len(planes)
    assert len({c.key for c in turned}) == len(turned)  # keys unique
    for c, p in zip(turned[:len(planes)], candidate_planes(planes), strict=True):
        assert (c.key, c.tilt, c.turn) == (p.key, p.tilt, 0.0)
        assert np.array_equal(c.point, p.point) and np.array_equal(c.normal, p.normal)
    c = turned[2 * len(planes) + 3]  # table at 180 deg, robot plane 1 cw
    assert (c.index, c.direction, c.robot_index, c.turn) == (2 * 6 + 1, "cw", 1, math.pi)
    robot = planes[3]
    assert c.normal == pytest.approx(-robot.normal * [1, 1, -1])  # 180 deg: x, y flip
    assert c.point == pytest.approx([0.08, 0.12, 0.0])  # the base point turned about (4, 6) cm
    assert c.to_dict()["turn_deg"] == 180.0


def test_the_wrap_at_angle_zero_is_the_robots_wrap(scene_objects, default_spec, planes):
    obj = scene_objects("apple")
    scene = TurntableScene(obj, default_spec, planes, Turntable(footprint_centre(obj), QUARTER))
    assert scene.turned(0) is obj and turned_object(obj, 0.0, (0, 0)) is obj
    for c in scene.candidates[:3]:
        mine, robot = scene.wrap(c).to_dict(), plan_wrap(obj.distance, default_spec,
                                                        planes[scene.candidates.index(c)])
        robot = robot.to_dict()
        turn = mine["plane"].pop("turn")
        assert turn == {"angle": 0.0, "axis": list(footprint_centre(obj)),
                        "robot_index": planes[scene.candidates.index(c)].index}
        mine.pop("time_ms"), robot.pop("time_ms")
        assert mine == robot


def test_a_quarter_turn_of_a_symmetric_box_gives_the_turned_wrap(default_spec, planes):
    axis = (0.06, 0.06)
    box = _box(axis, (0.04, 0.04, 0.05))
    scene = TurntableScene(box, default_spec, planes, Turntable(axis, QUARTER))
    n, back = plane_count(planes), turn_matrix(-math.pi / 2, axis)
    for k in (1, 4, 9):
        at0, at90 = scene.candidates[k], scene.candidates[len(planes) + k]
        assert at90.index == n + at0.index
        w0, w90 = scene.wrap(at0), scene.wrap(at90)
        assert w0.status == w90.status == "complete"
        assert len(w90.contacts) == len(w0.contacts) > 0
        np.testing.assert_allclose(w90.contacts.point, _apply(back, w0.contacts.point),
                                   atol=1e-9)
        np.testing.assert_allclose(w90.contacts.normal, w0.contacts.normal @ back[:3, :3].T,
                                   atol=1e-9)
        np.testing.assert_allclose(w90.arm_points, _apply(back, w0.arm_points), atol=1e-9)
        np.testing.assert_allclose(w90.plane.normal, back[:3, :3] @ w0.plane.normal,
                                   atol=1e-12)
        np.testing.assert_allclose(w90.plane.origin, _apply(back, w0.plane.origin), atol=1e-12)
        np.testing.assert_allclose(w90.final_config, w0.final_config, atol=1e-9)


def test_contacts_mapped_back_lie_on_the_object_and_the_arm_never_enters_it(
        scene_objects, default_spec, planes):
    obj = scene_objects("bottle")
    # An axis off the object's centre: the turned copies stand elsewhere on the table.
    table = Turntable((0.055, 0.06), (0.0, math.radians(90), math.radians(200)))
    scene = TurntableScene(obj, default_spec, planes, table)
    r, tol = default_spec.radius, default_spec.contact_tolerance
    touched = 0
    for c in scene.candidates[len(planes):][::3]:
        w = scene.wrap(c)
        assert w.turn["angle"] == c.turn != 0.0
        assert np.all(obj.distance.distance(w.contacts.point) < 1e-9)  # on the true mesh
        assert np.linalg.norm(w.contacts.normal, axis=1) == pytest.approx(1.0)
        length = w.final_config[:, 0].sum()
        pts, _, _ = backbone(w.final_config, np.linspace(0, length, 400), w.plane.base)
        assert obj.distance.distance(pts).min() >= r - tol - 2e-4  # between-taxel sag
        assert np.abs((w.arm_points - c.point) @ c.normal).max() < 1e-9  # in the plane
        assert len(w.swept_points) and np.abs((w.swept_points - c.point) @ c.normal).max() < 1e-9
        # the swept space, mapped too: clear of the object (a voxel centroid sags < 0.6 mm)
        assert obj.distance.distance(w.swept_points).min() >= r - tol - 6e-4
        touched += len(w.contacts)
    assert touched > 20


def test_an_object_that_blocks_the_arm_at_one_angle_is_refused_naming_it(default_spec, planes):
    # A bar 9.6 cm long along x, 4 cm from the base axis at angle 0: turned by 90 deg about
    # its centre, its end comes within 2 mm of the axis, where the arm starts.
    bar = _box((0.07, 0.05), (0.096, 0.02, 0.03))
    table = Turntable((0.07, 0.05), (0.0, math.pi / 2))
    scene = TurntableScene(bar, default_spec, planes, table)
    scene.turntable = Turntable((0.07, 0.05), (0.0,))
    scene.check([[0, 0.2], [0, 0.2], [0, 0.1]])  # clear at angle 0
    scene.turntable = table
    with pytest.raises(MeshError, match=r"^with the turntable at 90 deg: the object blocks the "
                                        r"arm's initial configuration") as err:
        scene.check([[0, 0.2], [0, 0.2], [0, 0.1]])
    assert "\n" not in str(err.value)


def test_run_with_a_turntable_then_estimate_on_its_wraps(run, tmp_path):
    from posecom.evaluation.metrics import mesh_chamfer
    from posecom.report.estimate import read_estimate_ply

    out, est = tmp_path / "run", tmp_path / "est"
    result = run("run", "--object", "apple", "--turntable", "0,90,180,270", "--max-wraps", 6,
                 "--no-figures", "--out", out)
    assert result.exit_code == 0, result.output
    wraps = json.loads((out / "wraps.json").read_text())
    assert wraps["turntable"]["angles"] == pytest.approx(QUARTER)
    session = json.loads((out / "session.json").read_text())
    turns = {it["plane"]["turn_deg"] for it in session["iterations"]}
    assert turns - {0.0}, "some wrap at a turned table"
    assert len(session["iterations"][0]["uncertainties"]) == 4 * 48 - 1
    for w in wraps["wraps"]:
        assert w["plane"]["index"] // 16 == QUARTER.index(w["plane"]["turn"]["angle"])
    result = run("estimate", "--data", out / "wraps.json", "--no-figures", "--out", est)
    assert result.exit_code == 0, result.output
    a, b = read_estimate_ply(out / "estimate.ply"), read_estimate_ply(est / "estimate.ply")
    assert mesh_chamfer(a[0], a[1], b[0], b[1]) <= 1e-3
    ran = session["iterations"][-1]
    redone = json.loads((est / "session.json").read_text())["iterations"][-1]
    assert ran["hyperparameters"] == pytest.approx(redone["hyperparameters"], rel=1e-6)
    # a turntable's wraps left in the robot's frame (not turned back by R(-angle)): the
    # warning says how to map them, not to give other --planes
    axis = np.array([*wraps["turntable"]["axis"], 0.0])
    for w in wraps["wraps"]:
        c, s_ = math.cos(w["plane"]["turn"]["angle"]), math.sin(w["plane"]["turn"]["angle"])
        R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
        w["plane"]["normal"] = (R @ w["plane"]["normal"]).tolist()
        w["plane"]["point"] = (R @ (np.asarray(w["plane"]["point"]) - axis) + axis).tolist()
        for contact in w["contacts"]:
            contact["point"] = (R @ (np.asarray(contact["point"]) - axis) + axis).tolist()
            contact["normal"] = (R @ contact["normal"]).tolist()
            contact.pop("tangent", None)
        for key in ("arm_points", "swept_points"):
            w[key] = ((np.asarray(w[key]).reshape(-1, 3) - axis) @ R.T + axis).tolist()
    (tmp_path / "robot_frame.json").write_text(json.dumps(wraps))
    result = run("estimate", "--data", tmp_path / "robot_frame.json", "--no-figures", "--out",
                 tmp_path / "est2")
    assert "map each wrap into the table's angle-0 frame" in result.output, result.output


def test_placed_for_the_turntable_the_bar_is_clear_at_every_angle(default_spec, planes):
    from posecom.simulator.turntable import footprint_centre, place_for_turntable
    from posecom.wrapping.planes import AXIS_CLEARANCE

    bar = _box((0.07, 0.05), (0.096, 0.02, 0.03))  # refused at 90 deg where it stands
    placed = place_for_turntable(bar)
    centre = np.array(footprint_centre(placed))
    radius = np.max(np.hypot(*(placed.vertices[:, :2] - centre).T))
    assert radius == pytest.approx(np.hypot(0.048, 0.01))
    # Moved out only where needed: y from 5 cm to just clear, x (7 cm) already was.
    np.testing.assert_allclose(centre, [0.07, radius + AXIS_CLEARANCE])
    np.testing.assert_allclose(placed.vertices[:, 2], bar.vertices[:, 2])  # not lifted
    table = Turntable(tuple(centre), (0.0, math.pi / 2, math.pi, 1.5 * math.pi))
    TurntableScene(placed, default_spec, planes, table).check([[0, 0.2], [0, 0.2], [0, 0.1]])
    small = _box((0.05, 0.05), (0.02, 0.02, 0.03))
    assert place_for_turntable(small) is small  # already clear: as it is


def test_a_files_turntable_in_degrees_or_millimetres_is_refused(default_spec):
    """wraps.json's turntable is in radians and metres (the command line's angles are
    degrees): 180 or an axis at (100, 100) is a wrong unit, said so, not 78 candidates."""
    from posecom.errors import ConfigError, DataError
    from posecom.region import WORKSPACE_REGION
    from posecom.simulator.session import wrap_set_candidates
    from posecom.simulator.turntable import Turntable
    from posecom.wrapping.planes import planes_for_region

    with pytest.raises(ConfigError, match=r"angle 180 is beyond 2 pi: the angles are in "
                                          r"radians \(180 deg is 3.142 rad\)"):
        Turntable.from_dict({"axis": [0.1, 0.1], "angles": [0, 180]})
    assert Turntable.from_dict({"axis": [0.1, 0.1], "angles": [0, 3.14159]}).angles[1] > 3
    planes = planes_for_region(default_spec, WORKSPACE_REGION)
    doc = {"turntable": {"axis": [100.0, 100.0], "angles": [0.0, 3.14159]}}
    with pytest.raises(DataError, match=r"wraps.json: turntable.axis: .* outside the query "
                                        r"region's floor .* \(is it in metres\?\)"):
        wrap_set_candidates(doc, planes, region=WORKSPACE_REGION)
    assert len(wrap_set_candidates(dict(doc, turntable={"axis": [0.1, 0.1], "angles": [0, 3]}),
                                   planes, region=WORKSPACE_REGION)) == 2 * len(planes)
