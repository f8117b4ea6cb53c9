"""An interrupted sweep keeps its finished runs, and a resume runs only the rest, to the same
tables (posecom.evaluation.runlog; ``posecom bench --resume``)."""

import json
import math

import pytest

from posecom.errors import FolderError
from posecom.evaluation import bench, generality
from posecom.evaluation.evaluate import RunScore
from posecom.evaluation.runlog import LOG_NAME, open_run_log

SWEEP = {"set": "paper", "objects": ["sphere"], "seeds": 2}


def test_a_log_reopened_holds_its_runs_and_refuses_another_sweep(tmp_path):
    log = open_run_log(tmp_path, SWEEP)
    log.add("a/seed 0", {"f5": 0.5})
    log.add("b/seed 0", {"f5": math.nan})
    back = open_run_log(tmp_path, SWEEP, resume=True)
    assert back.done.keys() == {"a/seed 0", "b/seed 0"} and back.done["a/seed 0"] == {"f5": 0.5}
    assert math.isnan(back.done["b/seed 0"]["f5"])
    with pytest.raises(FolderError, match="another sweep") as refused:
        open_run_log(tmp_path, dict(SWEEP, seeds=3), resume=True)
    assert f"seeds {SWEEP['seeds']}" in str(refused.value)  # the log's options, readable
    long = dict(SWEEP, objects=[f"pb_rand_{i:03d}" for i in range(12)])
    open_run_log(tmp_path / "h", long)
    with pytest.raises(FolderError, match=r"objects pb_rand_000,pb_rand_001,pb_rand_002,\.\.\. "
                                          r"\(12 in all\)"):
        open_run_log(tmp_path / "h", SWEEP, resume=True)
    with pytest.raises(FolderError, match="unfinished bench \\(2 runs done"):
        open_run_log(tmp_path, SWEEP)  # neither --resume nor --overwrite: nothing is dropped
    assert open_run_log(tmp_path, SWEEP, overwrite=True).done == {}
    assert open_run_log(tmp_path, SWEEP, resume=True).done == {}
    log.remove()
    with pytest.raises(FolderError, match="holds no unfinished bench"):
        open_run_log(tmp_path, SWEEP, resume=True)


def test_a_line_cut_short_by_a_kill_is_run_again_and_another_version_refused(tmp_path):
    log = open_run_log(tmp_path, SWEEP)
    log.add("a/seed 0", {"f5": 0.5})
    with (tmp_path / LOG_NAME).open("a") as fh:
        fh.write('{"run": "b/seed 0", "resu')
    assert open_run_log(tmp_path, SWEEP, resume=True).done.keys() == {"a/seed 0"}
    lines = (tmp_path / LOG_NAME).read_text().splitlines()
    header = dict(json.loads(lines[0]), posecom="0.0.1")
    (tmp_path / LOG_NAME).write_text("\n".join([json.dumps(header)] + lines[1:]))
    with pytest.raises(FolderError, match="another sweep \\(posecom 0.0.1\\)"):
        open_run_log(tmp_path, SWEEP, resume=True)
    (tmp_path / LOG_NAME).write_text("not a log\n")
    with pytest.raises(FolderError, match="not a posecom bench log"):
        open_run_log(tmp_path, SWEEP, resume=True)


def _fake_grid_run(calls, interrupt_at=None):
    """A stand-in for one run of the grid whose score is a function of its arguments."""

    def one(item, spec, grid_step, samples, quick):
        name, method, seed, arm, noise = item
        if interrupt_at is not None and len(calls) == interrupt_at:
            raise KeyboardInterrupt
        calls.append(item)
        f5 = 0.5 + 0.1 * seed + (0.01 if arm else 0.0)
        return RunScore(name, method, seed, arm, tuple(noise), 4 + seed, "threshold", 10, 5,
                        1.0, [{"motions": 4, "f5": f5}], [], 0.1)

    return one


def test_an_interrupted_grid_resumes_to_the_uninterrupted_scores(tmp_path, monkeypatch):
    args = (["sphere", "cone"], ["active", "random"], [0, 1], None)
    calls = []
    monkeypatch.setattr(bench, "_one", _fake_grid_run(calls))
    whole = [s.to_dict() for s in bench.run_grid(*args, echo=lambda line: None)]
    assert len(calls) == len(whole) == 12  # 2 objects x (2 methods + the arm ablation) x 2

    calls.clear()
    monkeypatch.setattr(bench, "_one", _fake_grid_run(calls, interrupt_at=5))
    log = open_run_log(tmp_path, SWEEP)
    with pytest.raises(KeyboardInterrupt):
        bench.run_grid(*args, echo=lambda line: None, log=log)
    assert len(open_run_log(tmp_path, SWEEP, resume=True).done) == 5
    first = list(calls)

    calls.clear()
    monkeypatch.setattr(bench, "_one", _fake_grid_run(calls))
    log = open_run_log(tmp_path, SWEEP, resume=True)
    resumed = [s.to_dict() for s in bench.run_grid(*args, echo=lambda line: None, log=log)]
    assert len(calls) == 7 and not set(calls) & set(first)  # only the rest ran
    assert resumed == whole
    assert len(open_run_log(tmp_path, SWEEP, resume=True).done) == 12


def _fake_session(calls, interrupt_at=None):
    def score(name, settings_kwargs, seed, spec, planes_factory):
        if interrupt_at is not None and len(calls) == interrupt_at:
            raise KeyboardInterrupt
        calls.append((name, seed))
        row = generality._blank_row(name, (1.0, 2.0, 3.0), "max wraps")
        return dict(row, f5=0.9 - 0.1 * seed, chamfer_mm=math.nan if seed else 1.5, seed=seed)

    return score


def test_an_interrupted_bench_of_the_generality_set_resumes_from_the_cli(run, tmp_path,
                                                                          monkeypatch):
    from posecom.scene.testset import generality_set

    calls = []
    monkeypatch.setattr(generality, "_score_named", _fake_session(calls, interrupt_at=3))
    out = tmp_path / "bench"
    first = run("bench", "--set", "generality", "--seeds", 2, "--jobs", 1, "--out", out)
    assert first.exit_code == 130, first.output
    assert "interrupted: 3 finished runs kept in" in first.output and "--resume" in first.output
    assert not (out / "generality.md").exists()
    refused = run("bench", "--set", "generality", "--seeds", 2, "--jobs", 1, "--out", out)
    assert refused.exit_code == 2 and "unfinished bench (3 runs done" in refused.output

    done = list(calls)
    monkeypatch.setattr(generality, "_score_named", _fake_session(calls))
    second = run("bench", "--set", "generality", "--seeds", 2, "--jobs", 1, "--out", out,
                 "--resume")
    assert second.exit_code == 0, second.output
    assert "3 sessions kept from" in second.output
    assert "48 sessions (3 kept from the log, 45 run now) in" in second.output
    names = generality_set()
    assert sorted(calls) == sorted((n, s) for n in names for s in range(2))  # each once
    assert calls[:3] == done
    rows = json.loads((out / "generality.json").read_text())
    assert [(r["object"], r["seed"]) for r in rows] == [(n, s) for n in names for s in range(2)]
    assert rows[0]["extents_cm"] == [1.0, 2.0, 3.0] and rows[0]["chamfer_mm"] == 1.5
    table = (out / "generality.md").read_text()
    assert table.count("| 1.0 x 2.0 x 3.0 |") == 2 * len(names)
    assert not (out / LOG_NAME).exists()  # the table holds every run now


def test_a_finished_bench_is_not_written_over_and_overwrite_leaves_nothing_stale(
        run, tmp_path, monkeypatch):
    """A bench into a folder holding a finished one is refused; --overwrite removes its files
    first, so no table of the old bench outlives it (a paper-set noise table beside a new
    generality table, say)."""
    calls = []
    monkeypatch.setattr(generality, "_score_named", _fake_session(calls))
    out = tmp_path / "bench"
    assert run("bench", "--set", "generality", "--objects", "can,mug", "--jobs", 1,
               "--out", out).exit_code == 0
    assert sorted(calls) == [("can", 0), ("mug", 0)]  # --objects chooses the members
    (out / "noise.md").write_text("a table of an older bench")
    again = run("bench", "--set", "generality", "--jobs", 1, "--objects", "can", "--out", out)
    assert again.exit_code == 2 and "holds a finished bench (generality.json)" in again.output
    assert "--overwrite" in again.output
    over = run("bench", "--set", "generality", "--jobs", 1, "--objects", "can", "--out", out,
               "--overwrite")
    assert over.exit_code == 0, over.output
    assert not (out / "noise.md").exists()
    assert [r["object"] for r in json.loads((out / "generality.json").read_text())] == ["can"]
    other = tmp_path / "a run"  # not a bench's folder: --overwrite removes none of its files
    other.mkdir()
    (other / "report.html").write_text("a run's report")
    assert run("bench", "--set", "generality", "--jobs", 1, "--objects", "can", "--out", other,
               "--overwrite").exit_code == 0
    assert (other / "report.html").read_text() == "a run's report"


@pytest.mark.parametrize(("args", "fragment"), [
    (("--jobs", "0"), "--jobs 0: give 1 or more worker processes"),
    (("--noise-object", "nosuch"), "unknown object(s): nosuch"),
    (("--strategies", "active,active"), "--strategies active,active: give each once"),
    (("--objects", "sphere,sphere"), "--objects sphere,sphere: give each once"),
])
def test_the_paper_set_refuses_before_any_run(run, tmp_path, args, fragment, monkeypatch):
    """A bad --noise-object was found ~160 runs in; a strategy given twice ran twice."""
    import posecom.evaluation.bench as bench

    monkeypatch.setattr(bench, "run_grid", lambda *a, **k: pytest.fail("a run was made"))
    result = run("bench", "--quick", *args, "--out", tmp_path / "b")
    assert result.exit_code == 2, result.output
    assert fragment in result.output and len(result.output.strip().splitlines()) == 1


def test_quick_takes_the_seeds_given(run, tmp_path, monkeypatch):
    """--quick means one seed unless --seeds says otherwise (before: --seeds 2 ran 1)."""
    import posecom.evaluation.bench as bench

    seen = []

    def grid(names, methods, seeds, *args, **kwargs):
        seen.append(seeds)
        raise KeyboardInterrupt  # the seeds are all this test needs

    monkeypatch.setattr(bench, "run_grid", grid)
    result = run("bench", "--quick", "--objects", "sphere", "--seeds", 2, "--out",
                 tmp_path / "b")
    assert result.exit_code == 130 and seen == [[0, 1]], result.output


@pytest.mark.parametrize(("args", "fragment"), [
    (("--quick",), "--quick: options of --set paper"),
    (("--strategies", "active,probe"), "probe is the paper set's point-probe baseline"),
    (("--objects", "teapot"), "not member(s) of the generality set: teapot"),
    (("--objects", "can", "--held-out", "1"), "--objects and --held-out both choose"),
    (("--held-out", "0"), "held-out draw must be an integer from 1 to 40"),
    (("--held-out", "100000"), "held-out draw must be an integer from 1 to 40"),
])
def test_the_generality_set_refuses_what_it_would_ignore(run, tmp_path, args, fragment):
    result = run("bench", "--set", "generality", *args, "--out", tmp_path / "b")
    assert result.exit_code == 2, result.output
    assert fragment in result.output and len(result.output.strip().splitlines()) == 1


def test_the_generality_set_compares_strategies(run, tmp_path, monkeypatch):
    calls = []

    def fake(name, settings_kwargs, seed, spec, planes_factory):
        kind = settings_kwargs["strategy"]
        calls.append((name, kind))
        return dict(generality._blank_row(name, (1.0, 2.0, 3.0), "threshold"), seed=seed,
                    strategy=kind, f5=0.9 if kind == "active" else 0.7)

    monkeypatch.setattr(generality, "_score_named", fake)
    out = tmp_path / "s"
    ok = run("bench", "--set", "generality", "--objects", "can,mug", "--strategies",
             "active,random", "--jobs", 1, "--out", out)
    assert ok.exit_code == 0, ok.output
    assert "2 objects (--objects) x 1 seed(s) x 2 strategies" in ok.output
    assert sorted(calls) == [("can", "active"), ("can", "random"), ("mug", "active"),
                             ("mug", "random")]
    table = (out / "generality.md").read_text()
    assert "| random | 2 | 0.700 | 0.700 |" in table and "| can | random |" in table


def test_held_out_is_an_option_of_the_generality_set(run, tmp_path):
    result = run("bench", "--held-out", "1", "--out", tmp_path / "b")
    assert result.exit_code == 2 and "add --set generality" in result.output


def test_a_held_out_draw_runs_its_members(run, tmp_path, monkeypatch):
    pytest.importorskip("pybullet_data", reason='pip install "posecom[bunny]"')
    from posecom.scene.testset import held_out_set

    calls = []
    monkeypatch.setattr(generality, "_score_named", _fake_session(calls))
    ok = run("bench", "--set", "generality", "--held-out", "2", "--jobs", 1,
             "--out", tmp_path / "h")
    assert ok.exit_code == 0, ok.output
    assert "12 objects of held-out draw 2 x 1 seed(s)" in ok.output
    assert sorted(calls) == sorted((n, 0) for n in held_out_set(2))


def test_generated_members_run_without_pybullet(run, tmp_path, monkeypatch):
    """--objects of generated members only needs no pybullet; a pybullet member still says
    which extra to install."""
    from posecom.errors import MissingDependencyError
    from posecom.scene import testset

    def no_pybullet():
        raise MissingDependencyError('the pybullet members need pybullet: pip install '
                                     '"posecom[bunny]"')

    monkeypatch.setattr(testset, "generality_set", no_pybullet)
    calls = []
    monkeypatch.setattr(generality, "_score_named", _fake_session(calls))
    ok = run("bench", "--set", "generality", "--objects", "can,mug", "--jobs", 1,
             "--out", tmp_path / "a")
    assert ok.exit_code == 0, ok.output
    assert sorted(calls) == [("can", 0), ("mug", 0)]
    missing = run("bench", "--set", "generality", "--objects", "can,pb_duck", "--out",
                  tmp_path / "b")
    assert missing.exit_code == 3 and 'pip install "posecom[bunny]"' in missing.output
