"""What the stepwise engine is told and refuses: a wrap that is not physical is one DataError
before anything changes, a failed or interrupted tell is undone, doubtful wraps are warned
of, and a state of another kind is told where the engine's is."""

import dataclasses
import re

import numpy as np
import pytest
from test_engine import SETTINGS, drive

from posecom.errors import DataError
from posecom.io import observation_from_record
from posecom.session.engine import Explorer
from posecom.session.explore import SessionSettings


@pytest.fixture(scope="module")
def sphere(sphere_wraps):
    """Every wrap of the paper's 12 on the sphere: key -> wraps.json record, candidates."""
    _, records, candidates = sphere_wraps
    return records, candidates


def test_recorded_wraps_with_inward_normals_are_refused(sphere):
    """Observations handed to the engine directly (no wraps.json) get the reader's check:
    normals flipped into the object are refused in one line, the same wraps unflipped are not."""
    records, candidates = sphere
    wraps = [observation_from_record(records[k]) for k in ("0ccw", "2cw", "4ccw", "5cw")]
    flipped = [dataclasses.replace(w, contact_normals=-w.contact_normals) for w in wraps]
    with pytest.raises(DataError, match=r"of \d+ contact normals point into the object"):
        Explorer.from_recorded(flipped, candidates, SessionSettings(**SETTINGS))
    Explorer.from_recorded(wraps, candidates, SessionSettings(**SETTINGS))


def test_a_third_wrap_in_a_row_with_inward_normals_is_refused(sphere):
    """Told one at a time, a wrap with its normals inward is a warning (a concave side has
    them so); the third such wrap in a row is refused and changes nothing (before: 28
    warnings and a session that ran on to an estimate with F5 0.50, unflagged)."""
    from posecom.errors import DataWarning

    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=6, **SETTINGS))
    for _ in range(2):
        wrap = observation_from_record(records[explorer.ask().plane.key])
        with pytest.warns(DataWarning, match="contact normals point into the object"):
            explorer.tell(dataclasses.replace(wrap, contact_normals=-wrap.contact_normals))
    before = _state(explorer)
    wrap = observation_from_record(records[before[3].plane.key])
    told = ", ".join(o.key for o in (*explorer.observations_, wrap))
    with pytest.raises(DataError, match=f"the wraps of planes {told}: in each, most contact "
                                        f"normals point into the object.*from_recorded"):
        explorer.tell(dataclasses.replace(wrap, contact_normals=-wrap.contact_normals))
    assert _state(explorer)[:3] == before[:3]
    explorer.tell(wrap)  # the same wrap, its normals outward
    assert len(explorer.observations_) == 3


def _state(explorer):
    return ([c.key for c in explorer.available_], [o.key for o in explorer.observations_],
            len(explorer.iterations_), explorer.ask())


@pytest.mark.parametrize("spoil, words", [
    (lambda o: {"contact_points": np.where(np.arange(len(o.contact_points))[:, None] == 0,
                                           np.nan, o.contact_points)},
     "contact_points[0]: NaN"),
    (lambda o: {"contact_normals": 2.0 * o.contact_normals}, "not a unit vector"),
    (lambda o: {"plane_point": o.plane_point + 0.05 * o.plane_normal}, "from its plane"),
    (lambda o: {"arm_points": np.zeros((4, 2))}, "arm_points has shape (4, 2)"),
])
def test_a_bad_wrap_told_is_refused_and_changes_nothing(sphere, spoil, words):
    """A bad reading of a real robot is one DataError naming the field, before any state
    changes: the engine asks the same plane again and takes the good wrap of it (before, a NaN
    failed deep in scipy and left the engine holding a wrap it had no record of)."""
    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=5, **SETTINGS))
    drive(explorer, records, stop_after=2)
    before = _state(explorer)
    good = observation_from_record(records[before[3].plane.key])
    with pytest.raises(DataError, match=re.escape(words)):
        explorer.tell(dataclasses.replace(good, **spoil(good)))
    assert _state(explorer)[:3] == before[:3] and explorer.ask().plane.key == before[3].plane.key
    assert explorer.tell(good).plane.key == good.key and len(explorer.iterations_) == 3


def test_a_tell_interrupted_in_its_fit_leaves_the_engine_as_it_was(sphere, monkeypatch):
    """A Ctrl-C during the refit: the wrap is not half-told, and telling it again works."""
    import posecom.session.engine as engine

    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=5, **SETTINGS))
    drive(explorer, records, stop_after=2)
    before = _state(explorer)
    good = observation_from_record(records[before[3].plane.key])
    real = engine.assess

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(engine, "assess", interrupted)
    with pytest.raises(KeyboardInterrupt):
        explorer.tell(good)
    assert _state(explorer)[:3] == before[:3]
    monkeypatch.setattr(engine, "assess", real)
    assert explorer.tell(good).plane.key == good.key


def test_a_wrap_told_with_its_normals_flipped_is_warned_of(sphere):
    """One wrap's normals all toward the middle of its contacts: a DataWarning naming its plane
    (not an error: a wrap that touched only a concave side has its true normals so)."""
    from posecom.errors import DataWarning

    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=5, **SETTINGS))
    drive(explorer, records, stop_after=2)
    good = observation_from_record(records[explorer.ask().plane.key])
    flipped = dataclasses.replace(good, contact_normals=-good.contact_normals)
    with pytest.warns(DataWarning, match=rf"\(plane {good.key}\): (\d+) of its \1 contact "
                                         r"normals point into the object"):
        explorer.tell(flipped)
    assert [o.key for o in explorer.observations_][-1] == good.key


def test_a_wrap_told_as_another_plane_is_warned_of_and_bad_times_refused(sphere):
    from posecom.errors import DataWarning

    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=5, **SETTINGS))
    asked = explorer.ask().plane
    other = next(c for c in candidates if c.index != asked.index
                 and c.direction == asked.direction)
    wrap = dataclasses.replace(observation_from_record(records[other.key]),
                               plane_index=asked.index)  # another plane's, told as asked
    asked = asked.key
    with pytest.raises(DataError, match="wrap_time_ms must be a finite time"):
        explorer.tell(wrap, wrap_time_ms=float("nan"))
    with pytest.warns(DataWarning, match=f"told as plane {asked}: its plane is .* deg from"):
        explorer.tell(wrap)
    # the right plane's normal, in a frame 1 cm off the base's: the plane is not the candidate's
    nxt = explorer.ask().plane
    same = observation_from_record(records[nxt.key])
    shifted = dataclasses.replace(same, plane_point=same.plane_point + 0.01 * same.plane_normal)
    with pytest.warns(DataWarning, match=f"told as plane {nxt.key}: its plane is 1.0 cm from"):
        explorer.tell(shifted)


def test_a_runs_state_file_given_as_an_engine_state_is_told_where_the_engine_is(sphere):
    records, candidates = sphere
    explorer = Explorer(candidates, SessionSettings(seed=0, max_wraps=4, **SETTINGS))
    drive(explorer, records)
    run_state = {"format": "posecom.run-state/1", "explorer": explorer.state_dict()}
    with pytest.raises(DataError, match=r"its engine state is state\['explorer'\]"):
        Explorer.from_state(run_state)
    with pytest.raises(DataError, match=r"engine state \(format 'posecom.explorer/1'\)$"):
        Explorer.from_state({"format": "something else"})
    assert Explorer.from_state(run_state["explorer"]).stop_reason_ == explorer.stop_reason_
