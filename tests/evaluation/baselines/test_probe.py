import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.evaluation.baselines import (
    ProbeSettings,
    guarded_move,
    probe_training_set,
    run_probe_session,
    vertex_normals,
)
from posecom.gpis.data import DEFAULT_OFFSET, WrapObservation, region_points, training_set
from posecom.session.explore import SESSION_BOUNDS

CENTRE = np.array([0.05, 0.05, 0.03])
RADIUS = 0.03


@pytest.fixture(scope="module")
def sphere(scene_objects):
    return scene_objects("sphere").distance


@pytest.fixture(scope="module")
def session(sphere):
    seen = []
    result = run_probe_session(sphere, ProbeSettings(max_probes=40), seed=0,
                               on_probe=seen.append)
    return result, seen


def test_contacts_lie_on_the_sphere_with_outward_normals(sphere, session):
    result, _ = session
    points, normals = result.contacts
    assert len(points) >= 30  # most of the 40 motions touch
    assert np.all(sphere.distance(points) < 1e-6)
    radial = (points - CENTRE) / np.linalg.norm(points - CENTRE, axis=1, keepdims=True)
    assert np.all(np.sum(normals * radial, axis=1) > 0.9)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_estimate_after_40_probes_is_the_sphere(session):
    result, _ = session
    iso = result.isosurface
    assert result.surfaces[-1].probes == 40 and not iso.empty
    err = np.abs(np.linalg.norm(iso.vertices - CENTRE, axis=1) - RADIUS)
    assert np.median(err) < 0.003
    assert result.settings.bounds == SESSION_BOUNDS  # the same GPIS as the wrap sessions


def test_records_count_points_and_refits(session):
    result, seen = session
    recs = result.records
    assert seen == recs and [r.index for r in recs] == list(range(40))
    assert [r.why for r in recs[:4]] == ["initial"] * 4
    assert all(r.why == "active" for r in recs[4:])
    assert all(np.isfinite(r.target_std) for r in recs[4:])
    # Refits (and isosurface snapshots) after probe 4, then every 4 probes.
    assert [s.probes for s in result.surfaces] == list(range(4, 41, 4))
    assert [r.surface is not None for r in recs] == [(i + 1) % 4 == 0 for i in range(40)]
    T = result.training_set
    hits = sum(r.outcome == "hit" for r in recs)
    free = sum(len(r.free_points) for r in recs)
    walls = len(region_points(result.region))  # the session's region points, last in T
    assert len(T) == recs[-1].n_points == 3 * hits + free + walls
    assert np.count_nonzero(T.kind == "region") == walls and np.all(T.wrap[-walls:] == -1)
    assert np.all(np.diff([r.n_points for r in recs]) >= 0)
    assert recs[-1].n_contacts == hits
    for r in recs:
        rows = T.kind[T.wrap == r.index]
        if r.outcome == "hit":
            assert sorted(rows) == ["above", "below", "contact"]
        else:
            assert len(rows) == len(r.free_points) and set(rows) <= {"free"}
            assert np.all(np.isnan(r.contact)) and np.all(np.isnan(r.normal))
        if r.why == "active":  # approach along the estimate's inward normal from the standoff
            assert np.allclose(r.origin, r.target - 0.05 * r.direction)


def test_same_seed_same_sequence(sphere):
    settings = ProbeSettings(max_probes=12)

    def run(seed):
        res = run_probe_session(sphere, settings, seed=seed)
        return (np.array([np.r_[r.origin, r.target] for r in res.records]),
                [r.outcome for r in res.records], np.array([r.contact for r in res.records]),
                res.isosurface.vertices)

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert np.array_equal(a[2], b[2], equal_nan=True) and np.array_equal(a[3], b[3])
    assert not np.array_equal(a[0][:4], c[0][:4])


def test_guarded_move_outcomes(sphere):
    top = CENTRE + [0.0, 0.0, RADIUS]
    hit = guarded_move(sphere, top + [0.0, 0.0, 0.05], [0.0, 0.0, -1.0], 0.1)
    assert hit.outcome == "hit"
    assert np.allclose(hit.contact, top, atol=1e-3) and sphere.distance(hit.contact[None]) < 1e-9
    assert hit.normal @ [0.0, 0.0, 1.0] > 0.99 and abs(hit.travel - 0.05) < 1e-3
    # Aimed at a point far from the object: no surface within the stroke.
    miss = guarded_move(sphere, [0.0, 0.0, 0.07], [1.0, 0.0, 0.0], 0.1)
    assert miss.outcome == "miss" and miss.travel == 0.1 and np.all(np.isnan(miss.contact))
    short = guarded_move(sphere, top + [0.0, 0.0, 0.05], [0.0, 0.0, -1.0], 0.04)
    assert short.outcome == "miss"  # the surface is beyond the stroke
    table = guarded_move(sphere, [0.0, 0.0, 0.02], [0.0, 0.0, -1.0], 0.1)
    assert table.outcome == "table" and np.isclose(table.travel, 0.02)
    assert guarded_move(sphere, [0.0, 0.0, 0.02], [0.0, 0.0, -1.0], 0.1, table_z=None) \
        .outcome == "miss"
    assert guarded_move(sphere, CENTRE, [1.0, 0.0, 0.0], 0.1).outcome == "blocked"
    assert guarded_move(sphere, [0.0, 0.0, -0.01], [0.0, 0.0, 1.0], 0.1).outcome == "blocked"


def test_misses_in_a_session_are_recorded_with_free_space(sphere):
    # A region beside the object: every initial probe (aimed at its centre, within the sphere
    # around it) passes the object by.
    region = [[0.12, 0.22], [0.12, 0.22], [0.0, 0.08]]
    res = run_probe_session(sphere, ProbeSettings(max_probes=4), region=region, seed=1)
    outcomes = [r.outcome for r in res.records]
    assert "miss" in outcomes and set(outcomes) <= {"miss", "table"}
    assert res.model is None and res.isosurface is None and res.surfaces == []
    T = res.training_set
    assert set(T.kind) == {"free", "region"} and np.all(T.y == 1.0)
    walls = len(region_points(region))
    assert [r.n_points - walls for r in res.records] == list(np.cumsum(
        [len(r.free_points) for r in res.records]))
    for r in res.records:
        assert np.all(np.isnan(r.contact)) and len(r.free_points) >= 1
        # Free points up to the stop, or up to d short of the table on a table touch.
        short = DEFAULT_OFFSET if r.outcome == "table" else 0.0
        assert np.allclose(r.free_points[-1], r.origin + (r.travel - short) * r.direction)
        assert np.all(np.linalg.norm(np.diff(r.free_points, axis=0), axis=1) <= 0.02 + 1e-12)
        assert not np.any(sphere.contains(r.free_points))


def test_training_set_uses_the_session_rule_plus_free_points():
    p = np.array([[0.05, 0.05, 0.06], [0.08, 0.05, 0.03]])
    n = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    free = np.array([[0.0, 0.0, 0.05], [0.01, 0.0, 0.05], [0.02, 0.0, 0.05]])
    T = probe_training_set(p, n, [2, 5], free, [3, 3, 3])
    obs = WrapObservation(0, "ccw", np.zeros(3), np.array([0.0, 0.0, 1.0]), p, n,
                          np.zeros((0, 3)), True)
    ref = training_set([obs], DEFAULT_OFFSET, use_arm_points=False)
    assert np.array_equal(T.X[:6], ref.X) and np.array_equal(T.y[:6], ref.y)
    assert np.array_equal(T.X[6:], free) and np.all(T.y[6:] == 1.0)
    assert list(T.kind[6:]) == ["free"] * 3
    assert list(T.wrap) == [2, 5] * 3 + [3, 3, 3]
    region = np.array([[0.0, 0.1], [0.0, 0.1], [0.0, 0.08]])
    with_walls = probe_training_set(p, n, [2, 5], free, [3, 3, 3], region=region)
    assert np.array_equal(with_walls.X[:9], T.X)
    np.testing.assert_array_equal(with_walls.X[9:], region_points(region))
    assert set(with_walls.kind[9:]) == {"region"} and np.all(with_walls.y[9:] == 1.0)


def test_vertex_normals_of_the_sphere_are_radial(sphere):
    nv = vertex_normals(sphere.vertices, sphere.faces)
    radial = sphere.vertices - CENTRE
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.all(np.sum(nv * radial, axis=1) > 0.999)


@pytest.mark.parametrize("field, value", [("refit_every", 0), ("max_probes", 0),
                                          ("standoff", 0.0), ("overtravel", -0.01),
                                          ("free_spacing", 0.0), ("n_initial", 1.5)])
def test_bad_settings_are_rejected(field, value):
    with pytest.raises(ConfigError, match=field):
        ProbeSettings(**{field: value})


def test_next_target_after_a_refit_is_the_most_uncertain_usable_vertex(session):
    result, _ = session
    recs = result.records
    assert not any(r.outcome == "blocked" for r in recs)  # else excluded vertices would matter
    checked = 0
    for r, nxt in zip(recs[:-1], recs[1:], strict=True):
        if r.surface is None:
            continue
        iso = result.surfaces[r.surface].isosurface
        n = vertex_normals(iso.vertices, iso.faces)
        usable = iso.vertices[:, 2] + 0.05 * n[:, 2] >= 0.0  # start above the table
        best = np.flatnonzero(usable)[np.argmax(iso.std[usable])]
        assert np.array_equal(nxt.target, iso.vertices[best])
        assert nxt.target_std == iso.std[best]
        assert np.allclose(nxt.direction, -n[best])
        checked += 1
    assert checked == 9


def test_random_probes_aim_at_a_known_contact_once_there_is_one():
    from posecom.evaluation.baselines.probe import _random_motion

    region = np.array([[0.0, 0.1], [0.0, 0.1], [0.0, 0.08]])
    centre, radius = region.mean(axis=1), 0.5 * np.linalg.norm(region[:, 1] - region[:, 0])
    contacts = [np.array([0.04, 0.05, 0.02]), np.array([0.06, 0.05, 0.03])]
    rng = np.random.default_rng(0)
    for initial, known in ((True, contacts), (False, contacts), (False, [])):
        target, origin, direction, stroke = _random_motion(rng, region, initial, known)
        assert np.isclose(np.linalg.norm(origin - centre), radius) and origin[2] >= centre[2]
        assert np.isclose(np.linalg.norm(direction), 1.0)
        np.testing.assert_allclose(origin + direction * np.linalg.norm(target - origin), target)
        assert stroke > np.linalg.norm(target - origin)  # the stroke goes past the target
        if initial:
            np.testing.assert_array_equal(target, centre)
        elif known:
            assert any(np.array_equal(target, c) for c in known)
        else:
            assert np.all(target >= region[:, 0]) and np.all(target <= region[:, 1])
