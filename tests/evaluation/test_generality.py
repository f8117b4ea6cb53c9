"""The generality runner: one scored session, the table and its summary line."""

import math

import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.evaluation.generality import (
    COLUMNS,
    format_table,
    run_set,
    score_object,
    summary,
    write_table,
)
from posecom.scene import testset
from posecom.session.support import UNSUPPORTED_SHARE

SMALL = {"region": ((0.0, 0.2), (0.0, 0.2), (0.0, 0.3)), "max_wraps": 4, "grid_step": 0.01}


@pytest.mark.slow  # one session and its ground truth: ~10 s on a shared 2-core machine
def test_score_object_gives_a_full_row():
    row = score_object(testset.testset_object("ellipsoid"), SMALL)
    assert set(COLUMNS) <= set(row)
    assert isinstance(row["f5"], float) and 0.0 <= row["f5"] <= 1.0
    assert row["wraps"] == 4 and row["stop_reason"] == "max wraps"
    assert np.isfinite(row["chamfer_mm"]) and row["time_s"] > 0
    assert row["extents_cm"] == (8.0, 6.0, 5.0)


def test_a_failing_session_is_recorded_not_dropped():
    row = score_object(testset.testset_object("can"), dict(SMALL, n_initial=99))
    assert row["stop_reason"].startswith("error: ") and row["f5"] == 0.0
    assert math.isnan(row["chamfer_mm"])


def test_run_set_rejects_unknown_names_and_seed_in_settings():
    with pytest.raises(ConfigError, match="nope"):
        run_set(["can", "nope"], jobs=1, echo=None)
    with pytest.raises(ValueError, match="seed"):
        score_object(testset.testset_object("can"), {"seed": 1})


def test_write_table(tmp_path):
    f5 = [0.91, 0.42, 0.75, 0.99, 0.0]
    stops = ["threshold", "threshold", "max wraps", "planes exhausted", "error: bad | mesh"]
    rows = [{"object": f"o{i}", "extents_cm": (1.0, 2.5, 3.0), "wraps": 6, "stop_reason": s,
             "f5": f, "chamfer_mm": math.nan if s.startswith("error") else 3.21,
             "reach_f5": min(1.0, f + 0.05), "time_s": 4.56, "unsupported": u}
            for i, (f, s, u) in enumerate(zip(f5, stops, [0.01, 0.12, 0.2, None, None],
                                              strict=True))]
    path = tmp_path / "generality.md"
    text = write_table(rows, path)
    assert path.read_text() == text
    lines = text.splitlines()
    assert lines[0].startswith("| object | extents (cm) | wraps | stop reason | F-score@5 mm")
    assert len([ln for ln in lines if ln.startswith("| o") and not ln.startswith("| object")]) == 5
    assert "| o0 | 1.0 x 2.5 x 3.0 | 6 | threshold | 0.910 | 3.21 | 0.960 | 1.0 | 4.6 |" in lines
    assert "| o1 | 1.0 x 2.5 x 3.0 | 6 | threshold | 0.420 | 3.21 | 0.470 | **12.0** | 4.6 |" \
        in lines  # bold: over the low-confidence share
    assert "error: bad / mesh" in text  # a '|' in a message does not break the table
    last = lines[-1]
    assert last == summary(rows)
    assert f"median F-score@5 mm {np.median(f5):.3f}" in last
    assert f"minimum {np.min(f5):.3f}" in last
    assert ("; 1 stopped on \"threshold\" with F-score@5 mm < 0.80 (1 of them flagged "
            "low-confidence); 2 flagged low-confidence in all.") in last


def test_table_has_a_seed_column_when_rows_hold_more_than_one_seed():
    row = {"object": "can", "extents_cm": (10.0, 10.0, 12.0), "wraps": 4,
           "stop_reason": "max wraps", "f5": 0.5, "chamfer_mm": 3.0, "reach_f5": 0.75,
           "time_s": 2.0}
    one = format_table([dict(row, seed=0), dict(row, object="cone", seed=0)]).splitlines()
    assert one[0].startswith("| object | extents (cm) |")
    two = format_table([dict(row, seed=0), dict(row, seed=1, f5=0.25)]).splitlines()
    assert two[0].startswith("| object | seed | extents (cm) | wraps |")
    assert two[2:4] == [
        "| can | 0 | 10.0 x 10.0 x 12.0 | 4 | max wraps | 0.500 | 3.00 | 0.750 | — | 2.0 |",
        "| can | 1 | 10.0 x 10.0 x 12.0 | 4 | max wraps | 0.250 | 3.00 | 0.750 | — | 2.0 |"]
    no_reach = {k: v for k, v in row.items() if k != "reach_f5"}
    assert format_table([no_reach]).splitlines()[2].endswith("| 3.00 | — | — | 2.0 |")
    assert two[-1].startswith("2 sessions: median F-score@5 mm 0.375")


def test_run_set_runs_every_member_once_per_seed(monkeypatch):
    from posecom.evaluation import generality

    calls = []

    def fake(name, settings_kwargs, seed, spec, planes_factory):
        calls.append((name, seed))
        return dict(generality._blank_row(name, (1.0, 1.0, 1.0), "fake"), seed=seed)

    monkeypatch.setattr(generality, "_score_named", fake)
    rows = run_set(["can", "cone"], jobs=1, echo=None, seed=range(3))
    assert [(r["object"], r["seed"]) for r in rows] == [(n, s) for n in ("can", "cone")
                                                        for s in range(3)]
    assert sorted(calls) == sorted((n, s) for n in ("can", "cone") for s in range(3))
    assert [r["seed"] for r in run_set(["can"], jobs=1, echo=None, seed=5)] == [5]


@pytest.mark.slow  # one 44-wrap session and its ground truth: ~10 s
@pytest.mark.skipif(not __import__("importlib").util.find_spec("pybullet_data"),
                    reason='pip install "posecom[bunny]" for the pybullet members')
def test_a_guess_far_from_the_contacts_is_no_threshold_stop_and_is_flagged():
    """The held-out mesh pb_rand_632 (a figure on an arch with thin bars at table height):
    every plane becomes sure with F5 < 0.80, since most of what the estimate misses no wrap
    touched. The estimate's surface far from every contact says so: the session does not stop
    on "threshold" (it stopped so before the rule looked at the support) and is flagged."""
    from posecom.scene.testset import held_out_set

    assert "pb_rand_632" in held_out_set(2)
    row = score_object(testset.testset_object("pb_rand_632"), {"region": SMALL["region"]})
    assert row["stop_reason"] == "planes exhausted" and row["f5"] < 0.80 < row["reach_f5"]
    assert row["unsupported"] > UNSUPPORTED_SHARE
    assert "0 stopped on \"threshold\"" in summary([row])
    assert "1 flagged low-confidence in all" in summary([row])


def test_run_set_compares_strategies_member_by_member(monkeypatch):
    from posecom.evaluation import generality

    calls = []

    def fake(name, settings_kwargs, seed, spec, planes_factory):
        kind = settings_kwargs.get("strategy", "active")
        calls.append((name, kind))
        f5 = {"active": 0.95, "random": 0.70, "sequential": 0.85}[kind]
        return dict(generality._blank_row(name, (1.0, 1.0, 1.0), "threshold"), f5=f5,
                    wraps={"active": 30, "random": 40, "sequential": 44}[kind], seed=seed,
                    strategy=kind)

    monkeypatch.setattr(generality, "_score_named", fake)
    rows = run_set(["can", "cone"], jobs=1, echo=None, strategies=["active", "random"])
    assert [(r["object"], r["strategy"]) for r in rows] == [
        ("can", "active"), ("can", "random"), ("cone", "active"), ("cone", "random")]
    assert sorted(calls) == sorted((n, k) for n in ("can", "cone") for k in ("active", "random"))
    text = format_table(rows)
    assert text.splitlines()[0].startswith("| object | strategy | extents (cm) |")
    assert "| active | 2 | 0.950 | 0.950 | 30 | 0 | 0 |" in text
    assert "| random | 2 | 0.700 | 0.700 | 40 | 2 | 0 |" in text  # two early threshold stops
    with pytest.raises(ConfigError, match="probe is the paper set's point-probe baseline"):
        run_set(["can"], jobs=1, echo=None, strategies=["active", "probe"])
    with pytest.raises(ConfigError, match="unknown strategy greedy: choose among active"):
        run_set(["can"], jobs=1, echo=None, strategies=["greedy"])
    with pytest.raises(ConfigError, match="each once"):
        run_set(["can"], jobs=1, echo=None, strategies=["random", "random"])
    assert [r["strategy"] for r in run_set(["can"], jobs=1, echo=None,
                                           strategies="random")] == ["random"]


class First:
    """Sequential's rule as a strategy of one's own (module level: worker processes load it)."""

    name = "first"

    def choose(self, assessment, available, settings, rng):
        return 0


@pytest.mark.parametrize("jobs", [1, 2])
def test_run_set_compares_a_strategy_of_ones_own(jobs):
    """An object with ``name`` and ``choose`` runs as the built-ins do: the same rule as
    ``sequential`` gives its rows to the bit, under its own name."""
    rows = run_set(["cone"], jobs=jobs, echo=None, strategies=["sequential", First()], **SMALL)
    assert [r["strategy"] for r in rows] == ["sequential", "first"]
    same = [{k: v for k, v in r.items() if k not in ("strategy", "time_s")} for r in rows]
    assert same[0] == same[1] and rows[0]["wraps"] == 4
    with pytest.raises(ConfigError, match="needs a str `name`"):
        run_set(["cone"], jobs=1, echo=None, strategies=[object()], **SMALL)
    with pytest.raises(ConfigError, match="each once"):
        run_set(["cone"], jobs=1, echo=None, strategies=["active", type("A", (First,), {
            "name": "active"})()], **SMALL)
