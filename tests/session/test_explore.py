import numpy as np
import pytest

from posecom.errors import ConfigError, DataError
from posecom.io import observation_from_record
from posecom.session.explore import PAPER_METHOD, Session, SessionSettings
from posecom.session.stopping import surface_closed
from posecom.session.support import UNSUPPORTED_SHARE


def replay(records, log):
    def wrap(candidate):
        log.append(candidate.key)
        return observation_from_record(records[candidate.key]), 0.0

    return wrap


@pytest.mark.parametrize("strategy", ["active", "random", "sequential"])
def test_session_follows_its_strategy(sphere_wraps, strategy):
    obj, records, candidates = sphere_wraps
    order = []
    session = Session(candidates, replay(records, order),
                      SessionSettings(strategy=strategy, seed=3)).run()
    its = session.iterations
    assert [it.why for it in its[:4]] == ["initial"] * 4
    assert all(it.why == strategy for it in its[4:])
    assert len(set(order)) == len(order)  # no plane twice
    for prev, it in zip(its[3:-1], its[4:], strict=True):
        assert prev.chosen["plane"] == it.plane.key
        if strategy == "active":
            finite = {k: v for k, v in prev.uncertainties.items() if np.isfinite(v)}
            assert prev.uncertainties[it.plane.key] == max(finite.values())
        if strategy == "sequential":
            remaining = [c.key for c in candidates if c.key not in order[:it.number - 1]]
            assert it.plane.key == remaining[0]
    if session.stop_reason_ == "threshold":
        assert its[-1].chosen is None
        assert max(v for v in its[-1].uncertainties.values() if np.isfinite(v)) < 0.15
    else:
        assert session.stop_reason_ == "planes exhausted" and len(its) == 12
    # Points accumulate and the estimate lies on the sphere (r = 0.03 at (0.05, 0.05, 0.03)).
    counts = [sum(it.points.values()) for it in its]
    assert counts == sorted(counts)
    iso = session.isosurfaces_[-1]
    radius = np.linalg.norm(iso.vertices - [0.05, 0.05, 0.03], axis=1)
    assert np.median(np.abs(radius - 0.03)) < 0.003


def test_same_seed_same_session(sphere_wraps):
    _, records, candidates = sphere_wraps
    a, b = [], []
    sa = Session(candidates, replay(records, a), SessionSettings(seed=5)).run()
    sb = Session(candidates, replay(records, b), SessionSettings(seed=5)).run()
    assert a == b
    np.testing.assert_array_equal(sa.training_set_.X, sb.training_set_.X)
    assert sa.model_.theta_.tolist() == sb.model_.theta_.tolist()
    other = []
    Session(candidates, replay(records, other), SessionSettings(seed=6, max_wraps=4)).run()
    assert other[:4] != a[:4]


def test_threshold_stops_the_session(sphere_wraps):
    _, records, candidates = sphere_wraps
    session = Session(candidates, replay(records, []),
                      SessionSettings(threshold=10.0, **PAPER_METHOD)).run()
    assert session.stop_reason_ == "threshold" and len(session.iterations) == 4
    # The coverage rule stops on the first iteration whose final (cold) estimate is closed,
    # cut by every plane and supported by the contacts: after 4 wraps the steering fit is
    # closed, the cold fit is not (it runs into the paper box's walls); after 5 it is closed
    # but far from the contacts; the session stops after the 6th.
    session = Session(candidates, replay(records, []),  # just below 1: u decides nothing
                      SessionSettings(threshold=0.999, region="paper")).run()
    assert session.stop_reason_ == "threshold" and len(session.iterations) == 6
    assert session.iterations[3].continue_reason == "the estimate runs into the region's walls"
    assert session.iterations[4].continue_reason.endswith(
        "of the estimate's surface is far from every contact (low confidence)")
    assert surface_closed(session.isosurfaces_[-1].grid_mean)
    assert session.unsupported_share_ <= UNSUPPORTED_SHARE


def test_no_contacts_is_a_clear_error(sphere_wraps):
    _, records, candidates = sphere_wraps

    def empty(candidate):
        obs = observation_from_record(records[candidate.key])
        obs.contact_points = obs.contact_points[:0]
        obs.contact_normals = obs.contact_normals[:0]
        return obs, 0.0

    # every plane is tried (the initial ones, then the search) before the session gives up,
    # once: a wrap that touches nothing empties its plane
    planes = len({c.index for c in candidates})
    with pytest.raises(DataError, match=f"no contact in any of the {planes} wraps"):
        Session(candidates, empty).run()


@pytest.mark.parametrize("kwargs", [{"strategy": "greedy"}, {"threshold": -1},
                                    {"n_initial": 0}, {"grid_step": 0.0},
                                    {"region": ((0, 1), (0, 1))}])
def test_bad_settings(kwargs):
    with pytest.raises(ConfigError):
        SessionSettings(**kwargs)


def simulated(obj, spec, **settings):
    from posecom.simulator.session import simulated_session

    return simulated_session(obj, spec, SessionSettings(**{**PAPER_METHOD, **settings}))[0]


def test_sphere_stops_on_the_threshold(scene_objects, default_spec):
    # Paper section 4.1: the sphere session ends on u < 0.15 after 7 wraps.
    session = simulated(scene_objects("sphere"), default_spec, seed=0)
    assert session.stop_reason_ == "threshold"
    assert 4 < len(session.iterations) < 12
    last = session.iterations[-1]
    assert max(v for v in last.uncertainties.values() if np.isfinite(v)) < 0.15


@pytest.mark.parametrize("name", ["bottle", "apple", "bunny", "pentagon", "vase"])
def test_sessions_end_by_the_papers_rules(scene_objects, default_spec, name):
    obj = scene_objects(name)
    session = simulated(obj, default_spec, seed=0)
    assert session.stop_reason_ in ("threshold", "planes exhausted")
    assert len(session.iterations) <= 12
    # The final estimate lies on the object: median vertex distance below 3 mm.
    iso = session.isosurfaces_[-1]
    assert np.median(obj.distance.distance(iso.vertices)) < 0.003


@pytest.mark.parametrize("name", ["bottle", "apple"])
def test_dense_wraps_do_not_degrade_the_estimate(scene_objects, default_spec, name):
    # With all 12 planes, the paper's T (region_points=False) gives sheets here, median error
    # 13-18 mm (docs/estimation.md, "Region points"); the region points keep it on the object.
    obj = scene_objects(name)
    session = simulated(obj, default_spec, seed=0, threshold=1e-9)
    assert len(session.iterations) == 12 and session.stop_reason_ == "planes exhausted"
    assert session.training_set_.counts()["region"] == 116
    assert np.median(obj.distance.distance(session.isosurfaces_[-1].vertices)) < 0.003
