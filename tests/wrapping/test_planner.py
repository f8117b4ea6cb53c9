import igl
import numpy as np
import pytest

from posecom.robot.kinematics import backbone
from posecom.wrapping import planner
from posecom.wrapping.planes import wrapping_planes
from posecom.wrapping.planner import plan_wrap

OBJECTS = ["bottle", "apple", "sphere", "bunny", "pentagon", "vase"]


@pytest.fixture(scope="module")
def all_wraps(scene_objects, default_spec):
    cache = {}

    def get(name):
        if name not in cache:
            obj = scene_objects(name)
            cache[name] = (obj, [plan_wrap(obj.distance, default_spec, p)
                                 for p in wrapping_planes(default_spec)])
        return cache[name]

    return get


def independent_distance(obj, points):
    """Unsigned distance by libigl's own point-mesh query, not the planner's engine."""
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(points),
                                               np.ascontiguousarray(obj.vertices),
                                               np.ascontiguousarray(obj.faces))
    return np.sqrt(d2)


@pytest.mark.parametrize("name", OBJECTS)
def test_at_least_ten_of_twelve_wraps_complete(all_wraps, name):
    _, results = all_wraps(name)
    statuses = [r.status for r in results]
    assert statuses.count("complete") >= 10, [(r.plane.name, r.reason) for r in results
                                             if not r.complete]


@pytest.mark.parametrize("name", OBJECTS)
def test_every_stored_configuration_is_admissible(all_wraps, default_spec, name):
    obj, results = all_wraps(name)
    r, tol, h = default_spec.radius, default_spec.contact_tolerance, default_spec.taxel_spacing
    # Between two taxels h apart that both keep r - tol, a sharp edge can come at most this
    # close to the backbone (the chord's midpoint): the planner's guarantee off the taxels.
    between = np.sqrt((r - tol) ** 2 - (h / 2) ** 2)
    for result in results:
        for config in result.trajectory:
            assert np.all(config[:, 0] >= default_spec.s_min - 1e-12)
            assert np.all(config[:, 0] <= default_spec.s_max + 1e-12)
            assert np.all(config[:, 1] <= default_spec.kappa_max + 1e-9)
            length = config[:, 0].sum()
            taxels = np.append(np.arange(0, length - 0.25 * h, h), length)
            fine = np.linspace(0, length, int(length / 0.0005) + 2)
            pts_taxel, _, _ = backbone(config, taxels, default_spec.base)
            pts_fine, _, _ = backbone(config, fine, default_spec.base)
            assert independent_distance(obj, pts_taxel).min() >= r - tol - 1e-9
            assert independent_distance(obj, pts_fine).min() >= between - 1e-9
            assert pts_fine[:, 2].min() >= -1e-6  # nothing below the table


@pytest.mark.parametrize("name", ["sphere", "pentagon"])
def test_wrap_outputs_are_consistent(all_wraps, default_spec, name):
    obj, results = all_wraps(name)
    for result in results:
        np.testing.assert_allclose(result.trajectory[0], result.initial_config)
        np.testing.assert_allclose(result.trajectory[-1], result.final_config)
        np.testing.assert_allclose(result.initial_config,
                                   result.plane.initial_config(default_spec))
        c = result.contacts
        if len(c):
            # Contacts are on the surface, their normals unit and tangents in the plane.
            assert independent_distance(obj, c.point).max() < 1e-9
            np.testing.assert_allclose(np.linalg.norm(c.normal, axis=1), 1, atol=1e-12)
            np.testing.assert_allclose(c.tangent @ result.plane.normal, 0, atol=1e-9)
            # The taxel that made each contact, in the configuration it was made in, is within
            # radius + tolerance of it (taxels sit every spacing from the base, plus the tip).
            h = default_spec.taxel_spacing
            for step in np.unique(c.step):
                config = result.trajectory[step]
                length = config[:, 0].sum()
                mine = c.step == step
                sigma = np.append(np.arange(0, length - 0.25 * h, h), length)[c.taxel[mine]]
                taxel_pts, _, _ = backbone(config, sigma, default_spec.base)
                gap = np.linalg.norm(taxel_pts - c.point[mine], axis=1)
                assert np.all(gap <= default_spec.radius + default_spec.contact_tolerance + 1e-9)
            # All final contacts kept; every earlier one half a taxel spacing from the others.
            last = len(result.trajectory) - 1
            assert c.step.max() <= last and np.all(np.diff(c.step) >= 0)
            pairwise = np.linalg.norm(c.point[:, None] - c.point[None], axis=2)
            np.fill_diagonal(pairwise, np.inf)
            early = c.step < last
            if early.any():
                assert pairwise[early].min() >= 0.5 * h
        # Arm points lie on the final backbone, in the wrapping plane.
        np.testing.assert_allclose(result.arm_points @ result.plane.normal, 0, atol=1e-12)
        assert result.time_ms > 0 and result.queries > 0


def test_complete_wraps_touch_around_the_cross_section(all_wraps):
    _, results = all_wraps("sphere")
    for result in results:
        if result.complete:
            n = result.contacts.normal
            uw = -np.stack([n @ result.plane.u_axis, n @ result.plane.w_axis], axis=1)
            # Independent of positively_spans: the origin is inside the inward normals' hull.
            from scipy.spatial import ConvexHull

            hull = ConvexHull(uw / np.linalg.norm(uw, axis=1, keepdims=True))
            assert np.all(hull.equations[:, 2] < 0)


def test_paper_preset_cannot_close_wraps(scene_objects, paper_spec):
    # With kappa <= 10 1/m the tightest bend has a 10 cm radius: no wrap closes on the sphere.
    obj = scene_objects("sphere")
    results = [plan_wrap(obj.distance, paper_spec, p) for p in wrapping_planes(paper_spec)]
    assert sum(r.complete for r in results) <= 2
    assert all(r.reason for r in results)


def test_wrap_is_deterministic(scene_objects, default_spec):
    obj = scene_objects("apple")
    plane = wrapping_planes(default_spec)[5]
    a, b = plan_wrap(obj.distance, default_spec, plane), plan_wrap(obj.distance, default_spec,
                                                                  plane)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    np.testing.assert_array_equal(a.contacts.point, b.contacts.point)


def test_culling_does_not_change_the_wrap(scene_objects, default_spec, monkeypatch):
    # Lipschitz culling only saves queries: with every taxel bounded at -inf (so always queried)
    # and the sweep refreshing its bounds after every sample, the wraps are the same.
    obj = scene_objects("pentagon")
    planes = wrapping_planes(default_spec)[4:8]
    culled = [plan_wrap(obj.distance, default_spec, p) for p in planes]
    monkeypatch.setattr(planner, "SWEEP_CHUNK", 1)
    monkeypatch.setattr(planner._Wrap, "bound", lambda self, first, world: np.full(len(world),
                                                                                   -np.inf))
    for plane, a in zip(planes, culled, strict=True):
        b = plan_wrap(obj.distance, default_spec, plane)
        assert b.queries > a.queries
        assert a.status == b.status
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_a_wrap_record_reads_back_to_the_bit(all_wraps):
    """``WrapResult.from_dict`` of ``to_dict`` through JSON gives every field back exactly."""
    import dataclasses
    import json

    from posecom.wrapping.result import WrapResult

    _, wraps = all_wraps("bunny")
    for w in wraps:
        back = WrapResult.from_dict(json.loads(json.dumps(w.to_dict())), w.plane)
        for field in dataclasses.fields(WrapResult):
            a, b = getattr(w, field.name), getattr(back, field.name)
            if field.name == "contacts":
                for f in dataclasses.fields(a):
                    np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
                    assert getattr(a, f.name).dtype.kind == getattr(b, f.name).dtype.kind
            elif isinstance(a, np.ndarray):
                assert a.shape == b.shape and np.array_equal(a, b), field.name
            else:
                assert a == b, field.name


def test_a_plane_clear_of_the_object_gives_the_same_wraps(scene_objects, default_spec,
                                                          monkeypatch):
    """On the workspace's steepest planes above the apple (5.5-17 mm clear of it) the wraps
    are made without a query of the mesh, and are the same wraps, to the bit."""
    import dataclasses

    from posecom.region import WORKSPACE_REGION
    from posecom.simulator.session import planes_for
    from posecom.wrapping import touch
    from posecom.wrapping.result import WrapResult

    obj = scene_objects("apple")
    touch_at = default_spec.radius + default_spec.contact_tolerance
    planes = [p for p in planes_for(default_spec, WORKSPACE_REGION) if p.index >= 10]
    clear = [isinstance(touch.PlaneGap.around(obj.distance, p, touch_at), touch.PlaneGap)
             for p in planes]
    assert [p.index for p, c in zip(planes, clear, strict=True) if c] == \
        [i for i in range(12, 16) for _ in range(3)]  # planes 10 and 11 come within touch
    fast = [plan_wrap(obj.distance, default_spec, p) for p in planes]
    monkeypatch.setattr(touch.PlaneGap, "around", classmethod(lambda cls, s, plane, t: s))
    for plane, a, c in zip(planes, fast, clear, strict=True):
        b = plan_wrap(obj.distance, default_spec, plane)
        for field in dataclasses.fields(WrapResult):
            x, y = getattr(a, field.name), getattr(b, field.name)
            if field.name == "contacts":
                assert len(x) == len(y) == (len(x) if not c else 0)
                for f in dataclasses.fields(x):
                    np.testing.assert_array_equal(getattr(x, f.name), getattr(y, f.name))
            elif isinstance(x, np.ndarray):
                assert x.shape == y.shape and np.array_equal(x, y), field.name
            elif field.name not in ("queries", "time_ms"):
                assert x == y, field.name


def test_the_plane_gap_is_a_lower_bound_of_the_distance(default_spec):
    import trimesh

    from posecom.scene.geometry import SurfaceDistance
    from posecom.wrapping.touch import PlaneGap

    plane = wrapping_planes(default_spec)[2]
    frame = np.eye(4)
    frame[:3, :3] = np.column_stack([plane.u_axis, plane.w_axis, plane.normal])

    def box_at(offset):  # a 4 cm cube 10 cm out along w, its centre ``offset`` off the plane
        box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
        frame[:3, 3] = plane.origin + 0.1 * plane.w_axis + offset * plane.normal
        box.apply_transform(frame)
        return SurfaceDistance(box.vertices, box.faces)

    clear = box_at(0.03)  # its near face 1 cm from the plane
    gap = PlaneGap.around(clear, plane, 0.005)
    assert isinstance(gap, PlaneGap) and gap.gap == pytest.approx(0.01, abs=1e-12)
    rng = np.random.default_rng(0)
    uw = rng.uniform(-0.1, 0.2, size=(2000, 2))
    off = rng.uniform(-0.004, 0.004, size=(2000, 1))
    points = plane.to_world(uw) + off * plane.normal
    bound, _, _ = gap.query(points)
    exact, _, _ = clear.query(points)
    assert np.all(bound <= exact + 1e-15) and np.all(bound > 0.005)
    assert np.min(exact - bound) < 1e-3  # and tight where the cube comes nearest
    near = points.copy()
    near[0] = plane.origin + 0.1 * plane.w_axis + 0.008 * plane.normal  # 2 mm from the cube
    np.testing.assert_array_equal(gap.query(near)[0], clear.query(near)[0])  # answered exactly
    assert PlaneGap.around(clear, plane, 0.0101) is clear  # not clear by more than touch
    cut = box_at(0.0)  # straddles the plane
    assert PlaneGap.around(cut, plane, 0.001) is cut
