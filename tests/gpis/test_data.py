import numpy as np
import pytest

from posecom.errors import DataError
from posecom.gpis.data import WrapObservation, region_points, training_set


def observation(k=5, a=4, complete=True, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return WrapObservation(0, "ccw", np.zeros(3), np.array([0.0, 0.0, 1.0]),
                           rng.uniform(0, 0.1, (k, 3)), n, rng.uniform(0, 0.1, (a, 3)), complete)


def test_training_set_labels_and_offsets():
    obs = observation()
    T = training_set([obs, observation(3, 2, seed=1)], offset=0.004)
    assert T.counts() == {"contact": 8, "arm": 6, "above": 8, "below": 8, "region": 0, "free": 0}
    first = T.wrap == 0
    c = T.X[first & (T.kind == "contact")]
    np.testing.assert_allclose(T.X[first & (T.kind == "above")], c + 0.004 * obs.contact_normals)
    np.testing.assert_allclose(T.X[first & (T.kind == "below")], c - 0.004 * obs.contact_normals)
    assert np.all(T.y[T.kind == "contact"] == 0) and np.all(T.y[T.kind == "below"] == -1)
    assert np.all(T.y[(T.kind == "arm") | (T.kind == "above")] == 1)
    assert set(T.wrap.tolist()) == {0, 1}


def test_below_points_left_out_leave_the_rest_of_t_unchanged():
    wraps = [observation(), observation(3, 2, seed=1)]
    full = training_set(wraps, offset=0.004)
    T = training_set(wraps, offset=0.004, below=False)
    assert T.counts() == {"contact": 8, "arm": 6, "above": 8, "below": 0, "region": 0, "free": 0}
    keep = full.kind != "below"
    np.testing.assert_array_equal(T.X, full.X[keep])
    np.testing.assert_array_equal(T.y, full.y[keep])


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


REGION = np.array([[0.0, 0.1], [0.0, 0.1], [0.0, 0.08]])


def test_region_points_cover_walls_and_ceiling_but_not_the_floor():
    P = region_points(REGION, spacing=0.02)
    # 6 x 6 x 5 grid nodes minus the 4 x 4 inner columns' 4 nodes below the ceiling
    assert P.shape == (6 * 6 * 5 - 4 * 4 * 4, 3)
    assert len(np.unique(P, axis=0)) == len(P)
    on_side = np.any(np.isclose(P[:, :2], 0.0) | np.isclose(P[:, :2], 0.1), axis=1)
    on_ceiling = np.isclose(P[:, 2], 0.08)
    assert np.all(on_side | on_ceiling)
    assert not np.any((P[:, 2] == 0.0) & ~on_side)  # none on the floor's interior
    # spacing is an upper bound: 0.03 gives 5 nodes over 0.1 (0.025 apart), 4 over 0.08
    Q = region_points(REGION, spacing=0.03)
    assert np.allclose(np.unique(Q[:, 0]), np.linspace(0.0, 0.1, 5))
    assert np.allclose(np.unique(Q[:, 2]), np.linspace(0.0, 0.08, 4))


def test_training_set_appends_region_points_last():
    obs = observation()
    T = training_set([obs], region=REGION)
    plain = training_set([obs])
    walls = region_points(REGION)
    assert T.counts()["region"] == len(walls) and len(T) == len(plain) + len(walls)
    np.testing.assert_array_equal(T.X[: len(plain)], plain.X)
    np.testing.assert_array_equal(T.X[len(plain):], walls)
    assert np.all(T.y[T.kind == "region"] == 1.0) and np.all(T.wrap[T.kind == "region"] == -1)
    assert len(training_set([], region=REGION)) == 0  # no wraps, no points


@pytest.mark.parametrize("spacing", [0.0, -0.01, np.nan])
def test_region_points_reject_a_bad_spacing(spacing):
    with pytest.raises(DataError, match="spacing"):
        region_points(REGION, spacing)


def _ring_observation(radius, z, n=64, tip=None):
    """Contacts on a horizontal circle with outward radial normals (a wrap of a cylinder)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    normals = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    points = np.array([0.1, 0.1, z]) + radius * normals
    return WrapObservation(0, "ccw", np.zeros(3), np.array([0.0, 0.0, 1.0]), points, normals,
                           np.zeros((0, 3)), False)


def test_consistent_offsets_keep_a_wide_wrap_and_drop_the_crossings_of_a_thin_one():
    from posecom.gpis.data import OFFSET_CONSISTENCY

    d = 0.005
    wide = training_set([_ring_observation(0.04, 0.05)], d, consistent=True)
    assert wide.counts()["below"] == 64 and wide.counts()["above"] == 64
    # A ring of radius 3 mm < d: each point below crosses the axis and lies within 2 mm of
    # the contact opposite, closer than 0.9 d; the points above stay.
    thin = training_set([_ring_observation(0.003, 0.05)], d, consistent=True)
    assert thin.counts()["below"] == 0 and thin.counts()["above"] == 64
    # The threshold itself: a ring whose opposite contact is just beyond 0.9 d of the point
    # below (distance 2 r - d) keeps it, one just within drops it.
    r_keep = (1.0 + OFFSET_CONSISTENCY) * d / 2 + 1e-5
    r_drop = (1.0 + OFFSET_CONSISTENCY) * d / 2 - 1e-5
    assert training_set([_ring_observation(r_keep, 0.05, 400)], d,
                        consistent=True).counts()["below"] > 0
    assert training_set([_ring_observation(r_drop, 0.05, 400)], d,
                        consistent=True).counts()["below"] == 0
    assert training_set([_ring_observation(0.003, 0.05)], d).counts()["below"] == 64  # paper's T


def test_generated_points_below_the_table_are_dropped():
    obs = _ring_observation(0.04, 0.002)
    obs.contact_normals = obs.contact_normals * np.sqrt(0.5) + [0, 0, np.sqrt(0.5)]
    T = training_set([obs], 0.005, table=0.0)
    below = T.X[T.kind == "below"]
    assert len(below) == 0  # 0.002 - 0.005 / sqrt(2) < 0: all under the table
    assert T.counts()["above"] == 64 and T.counts()["contact"] == 64
    assert training_set([obs], 0.005).counts()["below"] == 64


def _empty(direction, point, normal):
    none = np.zeros((0, 3))
    return WrapObservation(7, direction, np.asarray(point, float), np.asarray(normal, float),
                           none, none, none, False)


def test_free_points_lie_on_the_empty_plane_near_the_contacts_and_clear_of_them():
    """A ccw or cw wrap that touched nothing gives y = +1 points on its plane, on a 1 cm
    lattice, within 2 cm of a contact and at least d from every one (inside the region)."""
    from posecom.gpis.data import FREE_POINT_REACH, FREE_POINT_SPACING, free_points

    touched = observation(k=40)  # contacts in the 10 cm cube at the origin
    n = np.array([0.0, 0.6, 0.8])
    plane = _empty("cw", [0.05, 0.05, 0.12], n)  # above the contacts' top corner
    region = np.array([[-0.1, 0.2], [-0.1, 0.2], [0.0, 0.3]])
    T = training_set([touched, plane], offset=0.005, free=region)
    F = T.X[T.kind == "free"]
    assert len(F) > 10 and np.all(T.y[T.kind == "free"] == 1.0)
    np.testing.assert_allclose((F - plane.plane_point) @ n, 0.0, atol=1e-12)
    d = np.linalg.norm(F[:, None] - touched.contact_points[None], axis=2).min(axis=1)
    assert d.max() <= FREE_POINT_REACH + 1e-12 and d.min() >= 0.005 - 1e-12
    assert np.all((region[:, 0] <= F) & (region[:, 1] >= F))
    # each point is a lattice node moved along n by less than half a step
    node = np.round(F / FREE_POINT_SPACING) * FREE_POINT_SPACING
    assert np.all(np.abs((F - node) @ n) <= FREE_POINT_SPACING / 2 + 1e-12)
    # the rest of T is the T without them, in the same order
    rest = training_set([touched, plane], offset=0.005)
    np.testing.assert_array_equal(T.X[T.kind != "free"], rest.X)
    # the same plane wrapped cw-low, or touched, or with no contact anywhere: none
    low = _empty("cw-low", plane.plane_point, n)
    assert free_points([touched, low], touched.contact_points, 0.005).shape == (0, 3)
    assert free_points([touched], touched.contact_points, 0.005).shape == (0, 3)
    assert free_points([plane], np.zeros((0, 3)), 0.005).shape == (0, 3)
    # a plane far from every contact gives none
    far = _empty("ccw", [0.05, 0.05, 0.2], [0.0, 0.0, 1.0])
    assert free_points([far], touched.contact_points, 0.005).shape == (0, 3)


def test_swept_points_are_free_points_one_per_voxel_near_the_contacts():
    """The space a wrap's arm swept enters T as free points: one per 1 cm voxel at the
    centroid of that wrap's and every other wrap's swept points in it, kept within reach of
    a contact, at least d from every one, not within d of a point above and inside the
    region."""
    import dataclasses

    from posecom.gpis.data import free_points

    none = np.zeros((0, 3))
    contact = np.array([[0.05, 0.05, 0.05]])
    touched = WrapObservation(0, "ccw", np.zeros(3), np.array([0.0, 0.0, 1.0]), contact,
                              np.array([[1.0, 0.0, 0.0]]), none, False)
    swept = np.array([
        [0.062, 0.052, 0.051], [0.068, 0.054, 0.053],  # one voxel, two wraps: their centroid
        [0.052, 0.051, 0.05],  # 2.2 mm from the contact, closer than d: dropped
        [0.095, 0.05, 0.05],  # 4.5 cm away, beyond reach: dropped
        [0.041, 0.052, 0.041],  # 1.3 cm away, but outside the region (x < 0.045): dropped
        [0.057, 0.05, 0.046],  # 8 mm from the contact, 4.5 mm from its point above: dropped
    ])
    a = dataclasses.replace(touched, swept_points=swept[[0, 2, 5]])
    b = dataclasses.replace(touched, plane_index=1, swept_points=swept[[1, 3, 4]])
    region = np.array([[0.045, 0.2], [0.0, 0.2], [0.0, 0.2]])
    F = free_points([a, b], contact, 0.005, region)
    np.testing.assert_allclose(F, [[0.065, 0.053, 0.052]], atol=1e-15)
    assert len(free_points([a, b], contact, 0.005)) == 2  # without the region, the fourth too
    T = training_set([a, b], offset=0.005, free=region)
    np.testing.assert_allclose(T.X[T.kind == "free"], F)
    assert np.all(T.y[T.kind == "free"] == 1.0) and np.all(T.wrap[T.kind == "free"] == -1)
    assert training_set([touched], offset=0.005, free=region).counts()["free"] == 0


def test_outward_normals_are_judged_only_where_they_decide():
    """Contact normals around a section: outward passes, flipped is refused; contacts on one
    flat face (normal across the offsets from their centre) or at one point decide nothing,
    whatever the rounding (a partial wrap across a box top at 110 heights)."""
    from posecom.errors import DataError
    from posecom.gpis.checks import check_outward_normals

    t = np.linspace(0.0, 2.0 * np.pi, 30, endpoint=False)
    ring = np.c_[0.05 + 0.03 * np.cos(t), 0.05 + 0.03 * np.sin(t), np.full(30, 0.03)]
    out = np.c_[np.cos(t), np.sin(t), np.zeros(30)]
    check_outward_normals([(ring, out)])
    with pytest.raises(DataError, match="30 of 30 contact normals point into the object"):
        check_outward_normals([(ring, -out)])
    up = np.tile([0.0, 0.0, 1.0], (12, 1))
    for h in np.linspace(0.01, 0.1, 110):
        top = np.c_[np.linspace(0.02, 0.08, 12), np.full(12, 0.05), np.full(12, h)]
        check_outward_normals([(top, up), (top, -up)])
        check_outward_normals([(np.tile(top[:1], (12, 1)), -up)])
