"""The stepwise engine (posecom.session.engine.Explorer): ask/tell, strategies, state to JSON
and back."""

import json

import numpy as np
import pytest

from posecom.errors import ConfigError, DataError
from posecom.io import observation_from_record
from posecom.session.engine import Explorer, Step, Stop
from posecom.session.explore import Session, SessionSettings, estimate_recorded
from posecom.session.strategies import Strategy, make_strategy


@pytest.fixture(scope="module")
def sphere(sphere_wraps):
    """Every wrap of the paper's 12 on the sphere: key -> wraps.json record, candidates."""
    _, records, candidates = sphere_wraps
    return records, candidates


SETTINGS = {"region": "paper", "grid_step": 0.006}


def drive(explorer, records, stop_after=None):
    """Ask and tell until the engine stops (or ``stop_after`` tells); the planes told."""
    told = []
    while not (step := explorer.ask()).done and len(told) != stop_after:
        told.append(step.plane.key)
        explorer.tell(observation_from_record(records[step.plane.key]))
    return told


def summary(explorer):
    return ([(it.plane.key, it.why, it.hyperparameters, it.log_marginal_likelihood,
              it.chosen) for it in explorer.iterations_], explorer.stop_reason_)


def test_ask_tell_is_the_session(sphere):
    records, candidates = sphere
    settings = SessionSettings(seed=2, max_wraps=7, **SETTINGS)
    explorer = Explorer(candidates, settings)
    first = explorer.ask()
    assert isinstance(first, Step) and first.why == "initial" and not first.done
    told = drive(explorer, records)
    stop = explorer.ask()
    assert isinstance(stop, Stop) and stop.done and stop.stop_reason == explorer.stop_reason_
    assert stop.assessment.model is explorer.model_ and not stop.assessment.isosurface.empty
    assert [it.why for it in explorer.iterations_][:4] == ["initial"] * 4
    assert len(told) == len(explorer.iterations_) == len(explorer.isosurfaces_) <= 7
    assert {c.key for c in explorer.available_} == {c.key for c in candidates} - set(told)
    # Session.run is this loop: the same planes, stop and hyperparameters, bit for bit.
    session = Session(candidates, lambda c: (observation_from_record(records[c.key]), 0.0),
                      settings).run()
    assert summary(session.explorer_) == summary(explorer)
    with pytest.raises(ConfigError, match="has stopped"):
        explorer.tell(observation_from_record(records[told[0]]))


def test_a_plane_wrapped_twice_or_unknown_is_refused(sphere):
    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(**SETTINGS))
    key = explorer.ask().plane.key
    explorer.tell(observation_from_record(records[key]))
    with pytest.raises(DataError, match=f"plane {key} is wrapped already"):
        explorer.tell(observation_from_record(records[key]))
    with pytest.raises(ConfigError, match="12 planes are available"):
        Explorer(candidates[:12], SessionSettings(n_initial=13, **SETTINGS))


class Highest:
    """A user's strategy: the plane of highest index left, cw before ccw."""

    name = "highest"

    def __init__(self):
        self.calls = 0

    def choose(self, assessment, available, settings, rng):
        self.calls += 1
        assert len(assessment.uncertainties) == len(available)
        return max(range(len(available)),
                   key=lambda i: (available[i].index, available[i].direction == "cw"))


def test_a_custom_strategy(sphere):
    records, candidates = sphere
    strategy = Highest()
    assert isinstance(strategy, Strategy) and make_strategy(strategy) is strategy
    explorer = Explorer(candidates, SessionSettings(seed=1, max_wraps=7, **SETTINGS), strategy)
    told = drive(explorer, records)
    chosen = [it.plane.key for it in explorer.iterations_ if it.why == "highest"]
    assert strategy.calls >= len(chosen) >= 1 and chosen == told[4:]
    assert chosen[0] == max((c for c in candidates if c.key not in told[:4]),
                            key=lambda c: (c.index, c.direction == "cw")).key
    state = json.loads(json.dumps(explorer.state_dict()))
    assert state["strategy"] == "highest"
    with pytest.raises(ConfigError, match="'highest' is not built in: pass it again"):
        Explorer.from_state(state)
    assert Explorer.from_state(state, Highest()).stop_reason_ == explorer.stop_reason_
    with pytest.raises(ConfigError, match="a strategy needs"):
        make_strategy(object())


@pytest.mark.parametrize("strategy, n", [("active", 3), ("random", 5), ("active", 6)])
def test_state_continues_as_the_uninterrupted_session(sphere, strategy, n):
    records, candidates = sphere
    settings = SessionSettings(seed=4, strategy=strategy, **SETTINGS)
    whole = Explorer(candidates, settings)
    drive(whole, records)
    part = Explorer(candidates, settings)
    assert len(drive(part, records, stop_after=n)) == n
    state = json.loads(json.dumps(part.state_dict()))  # through JSON, as in state.json
    loaded = Explorer.from_state(state)
    assert loaded.warm_start_ == part.warm_start_
    np.testing.assert_array_equal(loaded.training_set_.X, part.training_set_.X)
    assert loaded.model_.log_marginal_likelihood_value_ == pytest.approx(
        part.model_.log_marginal_likelihood_value_, rel=1e-12)
    assert (loaded.ask().plane.key, loaded.ask().why) == (part.ask().plane.key, part.ask().why)
    assert loaded.rng_.bit_generator.state == part.rng_.bit_generator.state
    drive(loaded, records)
    assert summary(loaded) == summary(whole)
    assert loaded.stop_reason_ in ("threshold", "planes exhausted")


def test_state_of_a_stopped_session_has_its_final_estimate(sphere):
    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(max_wraps=5, **SETTINGS))
    drive(explorer, records)
    loaded = Explorer.from_state(json.loads(json.dumps(explorer.state_dict())))
    stop = loaded.ask()
    assert stop.done and stop.stop_reason == "max wraps"
    a, b = stop.assessment.isosurface, explorer.isosurfaces_[-1]
    assert len(a.vertices) == len(b.vertices)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-9)
    with pytest.raises(DataError, match="not a posecom engine state"):
        Explorer.from_state({"format": "other"})


def test_recorded_wraps_then_the_robot(sphere):
    records, candidates = sphere
    settings = SessionSettings(**SETTINGS)
    wraps = [observation_from_record(records[k]) for k in ("0ccw", "2cw", "4ccw", "5cw")]
    explorer = Explorer.from_recorded(wraps, candidates, settings)
    assert [it.why for it in explorer.iterations_] == ["recorded"]
    r = estimate_recorded(wraps, candidates, settings)
    assert r.record.hyperparameters == explorer.iterations_[0].hyperparameters
    step = explorer.ask()
    if not step.done:  # the recommendation is the next plane to wrap, by the strategy
        assert step.why == "active" and step.plane.key == r.next_plane.key
        explorer.tell(observation_from_record(records[step.plane.key]))
        assert explorer.iterations_[-1].why == "active" and len(explorer.observations_) == 5


def missed(record):
    """The observation of a wrap that touched nothing (a low object under a high plane)."""
    import dataclasses

    none = np.zeros((0, 3))
    return dataclasses.replace(observation_from_record(record), contact_points=none,
                               contact_normals=none, arm_points=none, complete=False)


def test_wraps_that_touch_nothing_lead_to_the_lowest_plane_left(sphere):
    records, candidates = sphere
    lowest = min(c.tilt for c in candidates)
    touching = {c.key for c in candidates if c.tilt == lowest}  # only the lowest plane touches
    settings = SessionSettings(seed=0, max_wraps=8, **SETTINGS)
    explorer = Explorer(candidates, settings)
    assert not touching & {p.key for p in explorer.initial_}  # all four initial wraps miss
    whys = []
    while not (step := explorer.ask()).done:
        whys.append(step.why)
        if step.why == "search":  # the plane left of least tilt
            assert step.plane.tilt == min(c.tilt for c in explorer.available_)
            state = json.loads(json.dumps(explorer.state_dict()))  # mid-search, through JSON
            loaded = Explorer.from_state(state).ask()
            assert (loaded.plane.key, loaded.why) == (step.plane.key, "search")
        record = records[step.plane.key]
        explorer.tell(observation_from_record(record) if step.plane.key in touching
                      else missed(record))
    # A missed initial wrap empties its plane, so an initial plane of the same tilt is dropped.
    n = whys.count("initial")
    assert n == len({p.index for p in explorer.initial_}) and whys[:n + 1] == ["initial"] * n + [
        "search"]
    its = explorer.iterations_
    assert [it.hyperparameters["sigma_f"] for it in its[:n]] == [None] * n
    assert all(it.log_marginal_likelihood is None and it.surface_vertices == 0
               for it in its[:n])
    assert its[n].points["contact"] > 0 and its[n].hyperparameters["sigma_f"] > 0
    # the emptied planes may leave fewer than max_wraps candidates
    assert whys[n + 1] == "active" and explorer.stop_reason_ in ("max wraps", "planes exhausted")
    assert not explorer.isosurfaces_[-1].empty


def test_a_session_that_never_touches_says_so(sphere):
    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=6, **SETTINGS))
    with pytest.raises(DataError, match="no contact in any of the 6 wraps"):
        while not (step := explorer.ask()).done:
            explorer.tell(missed(records[step.plane.key]))
    assert len(explorer.observations_) == 6 and explorer.model_ is None


# a faked empty wrap on a plane through the sphere: the engine says it contradicts the others
@pytest.mark.filterwarnings("ignore:the wraps told. the wrap of plane .* touched nothing, yet")
def test_a_wrap_that_adds_no_row_keeps_the_estimate(sphere):
    """A wrap that touches nothing and adds no row leaves T as it was: the engine keeps the
    estimate (no fit) and drops that plane's u, which is what a refit from its optimum gives.
    (Here without free-space points, which a faked empty wrap through the object would add.)"""
    from posecom.session.explore import assess

    records, candidates = sphere
    settings = SessionSettings(seed=0, max_wraps=8, free_points=False, **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=5)
    before, model = explorer.iterations_[-1], explorer.model_
    step = explorer.ask()
    assert not step.done
    it = explorer.tell(missed(records[step.plane.key]))
    assert explorer.model_ is model and it.fit_time_s == 0.0
    assert it.hyperparameters == before.hyperparameters and it.points == before.points
    # the missed wrap empties its plane: neither direction's u is left
    gone = {c.key for c in candidates if c.index == step.plane.index}
    kept = {k: v for k, v in before.uncertainties.items() if k not in gone}
    assert len(kept) == len(before.uncertainties) - len(gone & set(before.uncertainties))
    assert list(it.uncertainties) == list(kept)
    np.testing.assert_array_equal(list(it.uncertainties.values()), list(kept.values()))
    refit = assess(explorer.observations_, explorer.available_, settings, explorer.warm_start_,
                   vertex_std=False, step=settings.steering_step)
    np.testing.assert_allclose(refit.uncertainties, list(kept.values()), rtol=1e-4)
    # and through a saved state: the continuation keeps it too
    loaded = Explorer.from_state(json.loads(json.dumps(explorer.state_dict())))
    nxt = loaded.ask()
    again = loaded.tell(missed(records[nxt.plane.key]))
    assert again.fit_time_s == 0.0 and again.hyperparameters == before.hyperparameters


def test_a_scalable_model_goes_on_from_the_previous_one(sphere):
    """With local experts the next fit starts from the fitted model, not only its
    hyperparameters: they stay until T has grown by 25 % (the model's schedule), also across a
    saved state."""
    from posecom.gpis.schedule import REOPTIMISE_GROWTH

    records, candidates = sphere
    settings = SessionSettings(seed=0, max_wraps=7, gpis="local", **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=6)
    its = explorer.iterations_
    rows = [sum(it.points.values()) for it in its]
    kept = 0
    for k in range(1, len(its)):
        grew = rows[k] >= REOPTIMISE_GROWTH * _optimised_rows(its, rows, k)
        if not grew:
            assert its[k].hyperparameters == its[k - 1].hyperparameters
            kept += 1
    assert kept >= 1  # the schedule kept them at least once here
    at = explorer.model_.optimised_at_
    loaded = Explorer.from_state(json.loads(json.dumps(explorer.state_dict())))
    assert loaded.model_.optimised_at_ == at


def test_steering_fits_keep_their_hyperparameters_until_t_grows(sphere, monkeypatch):
    """The exact GPIS's steering fits keep the hyperparameters until T has grown by 25 %
    since they were optimised; an optimisation is warm on the final fit's rows and finds
    the cold fit's optimum on that T (one objective: a stop the steering fit makes, the final
    fit confirms). The schedule survives a saved state."""
    from posecom.gpis.schedule import REOPTIMISE_GROWTH
    from posecom.session import explore
    from posecom.session.explore import assess

    monkeypatch.setattr(explore, "FIT_ROWS", 250)  # so that the later fits subsample T
    records, candidates = sphere
    # Without the swept points: with them, the LML of 250 of these rows has a second optimum
    # (l 13.1 against 14.4 mm) that the warm start reaches; the schedule is the same.
    settings = SessionSettings(seed=0, max_wraps=8, swept_points=False, **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=7)
    its = explorer.iterations_
    rows = [sum(it.points.values()) for it in its]
    kept = optimised = 0
    for k in range(1, len(its)):
        if rows[k] < REOPTIMISE_GROWTH * _optimised_rows(its, rows, k):
            assert its[k].hyperparameters == its[k - 1].hyperparameters
            kept += 1
        elif its[k].hyperparameters != its[k - 1].hyperparameters:
            optimised = k
    assert kept >= 1 and rows[optimised] > 250
    cold = assess(explorer.observations_[:optimised + 1], [], settings)
    for name, value in its[optimised].hyperparameters.items():
        assert value == pytest.approx(getattr(cold.model, f"{name}_"), rel=1e-3), name
    assert explorer.optimised_at_ == rows[_optimised_index(its, len(its) - 1)]
    loaded = Explorer.from_state(json.loads(json.dumps(explorer.state_dict())))
    assert loaded.optimised_at_ == explorer.optimised_at_


def test_a_stop_is_confirmed_only_on_optimised_hyperparameters(sphere, monkeypatch):
    """A threshold stop the steering fit claims on kept hyperparameters is re-checked after a
    re-optimisation before the final fit is paid for."""
    import dataclasses

    from posecom.session import engine

    records, candidates = sphere
    settings = SessionSettings(seed=0, **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=6)
    # from here the schedule keeps the hyperparameters, and any estimate passes the check
    monkeypatch.setattr(engine, "REOPTIMISE_GROWTH", 1e6)
    explorer.settings = dataclasses.replace(settings, stop="paper", threshold=1e6)
    checked, refreshed = [], []
    final, steer = Explorer._final, Explorer._steering_assessment
    monkeypatch.setattr(Explorer, "_final", lambda self, a, stop: (
        checked.append(self._optimised_on(a)) or final(self, a, stop)))
    monkeypatch.setattr(Explorer, "_steering_assessment", lambda self, reoptimise=False: (
        refreshed.append(reoptimise) or steer(self, reoptimise=reoptimise)))
    kept = explorer.warm_start_
    drive(explorer, records, stop_after=1)
    assert explorer.stop_reason_ == "threshold" and len(explorer.observations_) == 7
    assert refreshed == [False, True] and checked == [True]
    assert kept != explorer.warm_start_  # the stop's estimate is the final fit's, not kept


def test_a_claim_the_final_grid_withdraws_costs_no_cold_fit(sphere, monkeypatch):
    """A threshold claim is checked on the final grid at the steering fit first: where it
    fails there, no final (cold) fit is made and the session goes on from that estimate."""
    from posecom.session import engine
    from posecom.session.explore import Assessment

    records, candidates = sphere
    settings = SessionSettings(seed=0, **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=6)
    # every estimate passes on the steering grid and fails on the final one
    monkeypatch.setattr(Assessment, "check_stop", lambda self, s: (
        (True, "") if self.isosurface.step == s.steering_step else (False, "finer grid")))
    cold, assess = [], engine.assess
    monkeypatch.setattr(engine, "assess", lambda obs, avail, s, previous=None, **k: (
        cold.append(previous is None) or assess(obs, avail, s, previous, **k)))
    drive(explorer, records, stop_after=2)
    assert explorer.stop_reason_ is None and len(explorer.observations_) == 8
    assert cold and not any(cold)
    assert explorer.assessment_.isosurface.step == settings.grid_step != settings.steering_step
    assert explorer.continue_reason_ == "finer grid"
    assert explorer.iterations_[-1].continue_reason == "finer grid"


def _optimised_index(its, k):
    """The iteration whose fit optimised the hyperparameters in force at iteration k."""
    while k > 0 and its[k].hyperparameters == its[k - 1].hyperparameters:
        k -= 1
    return k


def _optimised_rows(its, rows, k):
    """Rows of T when the hyperparameters in force before iteration k were last optimised."""
    j = k - 1
    while j > 0 and its[j].hyperparameters == its[j - 1].hyperparameters:
        j -= 1
    return rows[j]


def test_a_stop_decided_by_the_count_makes_no_steering_fit(sphere, monkeypatch):
    """At max wraps (or planes exhausted) with a cold final fit, the last wrap gets the final
    estimate only: a steering fit there would go unused."""
    from posecom.session.explore import assess

    records, candidates = sphere
    settings = SessionSettings(seed=0, max_wraps=5, **SETTINGS)
    calls = []
    steer = Explorer._steering_assessment
    monkeypatch.setattr(Explorer, "_steering_assessment",
                        lambda self, **k: calls.append(len(self.observations_)) or steer(self, **k))
    explorer = Explorer(candidates, settings)
    drive(explorer, records)
    assert explorer.stop_reason_ == "max wraps" and len(explorer.observations_) == 5
    assert 5 not in calls and calls
    final = assess(explorer.observations_, explorer.available_, settings)
    assert explorer.iterations_[-1].hyperparameters == {
        "sigma_f": final.model.sigma_f_, "length_scale": final.model.length_scale_,
        "sigma_n": final.model.sigma_n_}
    np.testing.assert_array_equal(explorer.isosurfaces_[-1].vertices, final.isosurface.vertices)


def _empty(candidate):
    """A wrap of ``candidate`` that touched nothing (the arm swept the plane to its bounds)."""
    from posecom.gpis.data import WrapObservation

    none = np.zeros((0, 3))
    return WrapObservation(candidate.index, candidate.direction, candidate.point,
                           candidate.normal, none, none, none, False, candidate.tilt)


def test_a_paper_wrap_that_touches_nothing_empties_its_plane(sphere):
    # ccw and cw sweep their plane to the arm's bounds: touching nothing, they leave no other
    # wrap of the plane anything to touch. A cw-low wrap that touches nothing says less.
    import dataclasses

    _, candidates = sphere
    low = [dataclasses.replace(c, direction="cw-low") for c in candidates
           if c.direction == "ccw"]
    explorer = Explorer(candidates + low, SessionSettings(n_initial=1, **SETTINGS))
    by_key = {c.key: c for c in candidates + low}
    explorer.tell(_empty(by_key["5ccw"]))
    left = {c.key for c in explorer.available_}
    assert not left & {"5ccw", "5cw", "5cw-low"} and len(left) == 18 - 3
    explorer.tell(_empty(by_key["4cw-low"]))
    left = {c.key for c in explorer.available_}
    assert {"4ccw", "4cw"} <= left and len(left) == 15 - 1
    # the state keeps the emptied plane out
    again = Explorer.from_state(json.loads(json.dumps(explorer.state_dict())),
                                candidates=candidates + low)
    assert {c.key for c in again.available_} == left


def test_recorded_wraps_that_touch_nothing_empty_their_plane_too(sphere):
    """The same rule on recorded data: an empty ccw wrap told by tell_recorded drops its
    plane's cw candidate, as tell does, so both give the same planes left."""
    records, candidates = sphere
    wraps = [observation_from_record(records[k]) for k in ("0ccw", "2cw", "3ccw")]
    empty = missed(records["5ccw"])
    settings = SessionSettings(**SETTINGS)
    recorded = Explorer.from_recorded(wraps + [empty], candidates, settings)
    left = {c.key for c in recorded.available_}
    assert not left & {"5ccw", "5cw"}
    assert left == {c.key for c in candidates} - {"0ccw", "2cw", "3ccw", "5ccw", "5cw"}


@pytest.mark.parametrize("recorded", [True, False])
def test_an_empty_wrap_between_wraps_that_touched_is_not_free_space(sphere, recorded):
    """An empty wrap on a plane between two that touched the object contradicts them (the
    tilts that cut a connected object are an interval): a warning, no free points on its plane,
    and its plane's other candidate stays, told at once or one at a time."""
    import dataclasses

    from posecom.errors import DataWarning
    from posecom.session.explore import session_training_set

    records, candidates = sphere
    wraps = [observation_from_record(records[k]) for k in ("0ccw", "2cw", "5ccw")]
    empty = dataclasses.replace(missed(records["3ccw"]), swept_points=np.zeros((0, 3)))
    settings = SessionSettings(**SETTINGS)
    with pytest.warns(DataWarning, match="the wrap of plane 3ccw touched nothing, yet wraps on "
                                         "planes either side of it touched the object"):
        if recorded:
            explorer = Explorer.from_recorded(wraps + [empty], candidates, settings)
        else:
            explorer = Explorer(candidates, settings)
            for w in (wraps[0], wraps[2], empty, wraps[1]):  # contradicted when told
                explorer.tell(w)
    assert "3cw" in {c.key for c in explorer.available_}
    T = session_training_set(wraps + [empty], settings)
    assert np.array_equal(T.X, session_training_set(wraps, settings).X)  # no point of its own
    beyond = dataclasses.replace(missed(records["5cw"]), swept_points=np.zeros((0, 3)))
    # an empty plane beyond them: its free points, as before
    assert len(session_training_set(wraps[:2] + [beyond], settings).X) > len(
        session_training_set(wraps[:2], settings).X)


def test_swept_points_enter_t_as_free_points_unless_switched_off(sphere):
    """The wraps' swept points are free points of T by default; ``swept_points=False`` (and
    the paper's method) leaves T as without them."""
    import dataclasses

    from posecom.session.explore import session_training_set
    from posecom.session.settings import PAPER_METHOD

    records, _ = sphere
    obs = [observation_from_record(r) for r in list(records.values())[:6]]
    assert all(len(o.swept_points) for o in obs)
    s = SessionSettings(**SETTINGS)
    with_swept = session_training_set(obs, s)
    without = session_training_set(obs, dataclasses.replace(s, swept_points=False))
    bare = [dataclasses.replace(o, swept_points=np.zeros((0, 3))) for o in obs]
    np.testing.assert_array_equal(without.X, session_training_set(bare, s).X)
    assert with_swept.counts()["free"] > without.counts()["free"]
    np.testing.assert_array_equal(with_swept.X[with_swept.kind != "free"],
                                  without.X[without.kind != "free"])
    paper = session_training_set(obs, SessionSettings(**PAPER_METHOD))
    assert paper.counts()["free"] == 0
    # contacts only (no arm points): no swept space either, the arm's shape is left out
    contacts_only = dataclasses.replace(s, use_arm_points=False)
    np.testing.assert_array_equal(session_training_set(obs, contacts_only).X,
                                  session_training_set(bare, contacts_only).X)


# a faked empty wrap on a plane through the sphere: the engine says it contradicts the others
@pytest.mark.filterwarnings("ignore:the wraps told. the wrap of plane .* touched nothing, yet")
def test_an_estimate_kept_after_a_withdrawn_claim_is_the_steering_grids(sphere, monkeypatch):
    """After a claim withdrawn on the final grid, a wrap that adds no row to T does not reuse
    that final-grid estimate: it is measured on the steering grid, as a resumed session
    rebuilds it, so the two continue alike."""
    from posecom.session.explore import Assessment

    records, candidates = sphere
    settings = SessionSettings(seed=0, free_points=False, **SETTINGS)
    explorer = Explorer(candidates, settings)
    drive(explorer, records, stop_after=6)
    monkeypatch.setattr(Assessment, "check_stop", lambda self, s: (
        (True, "") if self.isosurface.step == s.steering_step else (False, "finer grid")))
    drive(explorer, records, stop_after=1)
    assert explorer.assessment_.isosurface.step == settings.grid_step  # withdrawn there
    rows = len(explorer.training_set_)
    it = explorer.tell(missed(records[explorer.ask().plane.key]))
    assert len(explorer.training_set_) == rows
    assert it.fit_time_s > 0.0  # T factorised again, not the final-grid estimate kept (0 s)


def test_steering_fits_above_fit_rows_are_single_and_the_final_fit_double(sphere,
                                                                          monkeypatch):
    """The steering fits that factorise all of T after optimising on FIT_ROWS rows do it in
    float32; the final estimate is double; the session wraps the same planes, stops the same
    way and ends on the same estimate as with every fit double. (FIT_ROWS 1,200 patched to
    600: the sphere's T on the paper's box grows from 548 to 774 rows.)"""
    from posecom.session import explore
    from posecom.session import settings as settings_module

    FIT_ROWS = 600
    monkeypatch.setattr(settings_module, "FIT_ROWS", FIT_ROWS)
    monkeypatch.setattr(explore, "FIT_ROWS", FIT_ROWS)
    records, candidates = sphere
    runs = {}
    for single in (True, False):
        settings = SessionSettings(seed=1, threshold=1e-9, single_steering=single, **SETTINGS)
        explorer, seen = Explorer(candidates, settings), []
        while not (step := explorer.ask()).done:
            explorer.tell(observation_from_record(records[step.plane.key]))
            if explorer.stop_reason_ is None:
                seen.append((len(explorer.training_set_), explorer.model_.L_.dtype))
        runs[single] = explorer, seen
    explorer, seen = runs[True]
    assert any(m > FIT_ROWS for m, _ in seen) and any(m <= FIT_ROWS for m, _ in seen)
    assert all((dtype == np.float32) == (m > FIT_ROWS) for m, dtype in seen)
    assert all(dtype == np.float64 for _, dtype in runs[False][1])
    assert explorer.model_.L_.dtype == np.float64  # the final estimate
    double = runs[False][0]
    assert [it.plane.key for it in explorer.iterations_] == \
        [it.plane.key for it in double.iterations_]
    assert explorer.stop_reason_ == double.stop_reason_
    np.testing.assert_array_equal(explorer.model_.alpha_, double.model_.alpha_)
    u, u_double = (np.array([it.chosen["u"] for it in e.iterations_[4:-1]], float)
                   for e in (explorer, double))
    np.testing.assert_allclose(u, u_double, rtol=1e-4)


def test_the_steering_precision_rule():
    s = SessionSettings()
    from posecom.session.settings import FIT_ROWS

    assert (s.steering_precision(FIT_ROWS), s.steering_precision(FIT_ROWS + 1)) == \
        ("double", "single")
    for other in ({"single_steering": False}, {"final_fit": "warm"}, {"subsample_fits": False}):
        assert SessionSettings(**other).steering_precision(FIT_ROWS + 1) == "double"
