"""posecom bench on its engines (posecom.evaluation.engines): the local process pool and Ray
tasks give the same tables, timing columns aside; the errors of a missing extra, a wrong option,
a failed run.

The Ray tests start a local Ray instance of 2 CPUs (the engine's own, or the test's) and are
skipped where the extra is absent (pip install "posecom[ray]", part of the test extra).
"""

import csv
import json
import logging
import re
import shlex
import sys
from pathlib import Path

import pytest

from posecom.errors import ConfigError, MissingDependencyError, RunError

ROOT = Path(__file__).resolve().parents[2]
RAY_REASON = 'the ray engine needs Ray: pip install "posecom[ray]" (the test extra has it)'

#: The smallest grid that holds every table: the active method on the sphere, its
#: no-arm-points ablation and its noise curve (5 runs, one seed, coarse grid).
GRID = ("bench", "--quick", "--objects", "sphere", "--strategies", "active",
        "--noise-object", "sphere", "--jobs", 2)
TABLES = ("table1", "table2", "accuracy", "noise")
#: Wall-clock columns of the tables and keys of runs.json: the only things allowed to differ.
#: The timing columns: the Markdown's "T_wrap ms", the CSV's mean and sd of it (one seed: an
#: empty sd, whose column goes too).
TIMING_COLUMNS = {"T_wrap ms", "T_wrap ms mean", "T_wrap ms sd"}
CSV_TIMING_COLUMNS = 2
TIMING_KEYS = {"t_wrap_ms", "time_s"}
#: Sessions of the generality set made small: 4 wraps on a coarse grid (a few seconds each).
SMALL = {"region": ((0.0, 0.2), (0.0, 0.2), (0.0, 0.3)), "max_wraps": 4, "grid_step": 0.01}


def _has_ray():
    """Ray is installed (not a folder named ray, such as Ray's own /tmp/ray seen from /tmp)."""
    import importlib.util

    spec = importlib.util.find_spec("ray")
    return spec is not None and spec.origin is not None


@pytest.fixture()
def ray_instance():
    """A local Ray instance of 2 CPUs started by the test (and shut down after it)."""
    ray = pytest.importorskip("ray", reason=RAY_REASON)
    assert not ray.is_initialized()
    ray.init(address="local", num_cpus=2, include_dashboard=False,
             logging_level=logging.WARNING)
    yield ray
    ray.shutdown()


def _csv_without_timing(path):
    """The CSV's rows with its timing columns removed (and how many were)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [j for j, name in enumerate(rows[0]) if name not in TIMING_COLUMNS]
    return [[row[j] for j in keep] for row in rows], len(rows[0]) - len(keep)


def _markdown_without_timing(path):
    """The Markdown table's cells with its timing columns removed."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in Path(path).read_text().splitlines() if line.startswith("|")]
    keep = [j for j, name in enumerate(rows[0]) if name not in TIMING_COLUMNS]
    return [[row[j] for j in keep] for row in rows]


def _runs_without_timing(path):
    return [{k: v for k, v in run.items() if k not in TIMING_KEYS}
            for run in json.loads(Path(path).read_text())]


def _assert_same_tables(a, b):
    stripped = 0
    for name in TABLES:
        rows, n = _csv_without_timing(a / f"{name}.csv")
        assert len(rows) > 1, f"{name}.csv holds no run"
        assert _csv_without_timing(b / f"{name}.csv") == (rows, n), name
        assert _markdown_without_timing(a / f"{name}.md") == \
            _markdown_without_timing(b / f"{name}.md"), name
        stripped += n
    assert stripped == CSV_TIMING_COLUMNS  # the timing columns were there, and only they went
    runs = _runs_without_timing(a / "runs.json")
    assert len(runs) == 5 and len({(r["arm_points"], tuple(r["noise"])) for r in runs}) == 5
    assert _runs_without_timing(b / "runs.json") == runs  # every score, to the last bit


def test_ray_engine_gives_the_local_engines_tables(run, tmp_path, monkeypatch):
    if not _has_ray():
        pytest.skip(RAY_REASON)
    local = run(*GRID, "--out", tmp_path / "local")  # before Ray is imported: forked workers
    assert local.exit_code == 0, local.output
    import ray

    assert not ray.is_initialized()
    made, remote = [], ray.remote

    def spy(*args, **kwargs):  # ray.remote, recording the posecom functions made tasks
        if args and getattr(args[0], "__module__", "").startswith("posecom"):
            made.append(args[0])
        return remote(*args, **kwargs)

    monkeypatch.setattr(ray, "remote", spy)
    on_ray = run(*GRID, "--engine", "ray", "--out", tmp_path / "ray")
    assert on_ray.exit_code == 0, on_ray.output
    assert [f.__name__ for f in made] == ["_one"]  # the runs went to Ray tasks
    assert "5 runs in" in on_ray.output and "local Ray instance, 2 CPUs" in on_ray.output
    assert not ray.is_initialized()  # the engine shut down the instance it started
    _assert_same_tables(tmp_path / "local", tmp_path / "ray")


def test_timing_columns_are_stripped_and_nothing_else(tmp_path):
    """The comparison above can fail: a changed score cell is seen, a timing cell is not."""
    header = ["object", "wraps", "T_wrap ms", "paper ms"]
    for name, cells in (("a", ["sphere", "6", "12.1", "246"]), ("b", ["sphere", "6", "9.8", "246"]),
                        ("c", ["sphere", "7", "12.1", "246"])):
        with open(tmp_path / f"{name}.csv", "w", newline="") as f:
            csv.writer(f).writerows([header, cells])
    a, b, c = (_csv_without_timing(tmp_path / f"{n}.csv") for n in "abc")
    assert a == b and a != c and a[1] == 1


@pytest.mark.slow  # 4 small sessions per engine: ~10 s on a shared 2-core machine
def test_generality_rows_are_the_same_on_ray(ray_instance):
    from posecom.evaluation.generality import format_table, run_set

    names, seeds = ["ellipsoid", "can"], [0, 1]
    local = run_set(names, jobs=2, echo=None, seed=seeds, **SMALL)
    on_ray = run_set(names, jobs=2, echo=None, seed=seeds, engine="ray", **SMALL)
    assert ray_instance.is_initialized()  # the engine left the test's instance running
    assert [(r["object"], r["seed"]) for r in local] == [(n, s) for n in names for s in seeds]
    assert local[2]["f5"] != local[3]["f5"]  # the seeds make different sessions

    def untimed(rows):  # repr: every float to the last bit, and NaN (a failed session's) too
        return repr([{k: v for k, v in r.items() if k != "time_s"} for r in rows])

    assert untimed(on_ray) == untimed(local)
    table = [line.rsplit("|", 2)[0] for line in format_table(local).splitlines()]
    assert [line.rsplit("|", 2)[0] for line in format_table(on_ray).splitlines()] == table
    assert table[0].startswith("| object | seed | extents (cm) |")


@pytest.mark.parametrize("engine, jobs", [
    ("local", 1), ("local", 2),
    pytest.param("ray", 2, marks=pytest.mark.skipif(not _has_ray(), reason=RAY_REASON))])
def test_a_failed_run_is_named_in_one_line(engine, jobs, default_spec, request):
    from posecom.evaluation.bench import run_grid

    if engine == "ray":
        request.getfixturevalue("ray_instance")
    with pytest.raises(RunError) as caught:
        run_grid(["sphere", "nope"], ["active"], [3], default_spec, quick=True,
                 arm_ablation=False, echo=lambda line: None, jobs=jobs, engine=engine)
    message = str(caught.value)
    assert message.startswith("run nope/active/seed 3 failed: ConfigError: unknown object "
                              "'nope'"), message
    assert "\n" not in message and "Traceback" not in message
    assert isinstance(caught.value.__cause__, ConfigError)


def test_ray_engine_without_the_extra_names_the_fix(run, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    result = run(*GRID, "--engine", "ray", "--out", tmp_path / "out")
    assert result.exit_code == 3, result.output
    lines = result.output.strip().splitlines()
    assert lines == ['error: the ray engine needs Ray: pip install "posecom[ray]"']
    assert not (tmp_path / "out").exists()  # refused before anything ran
    from posecom.evaluation.engines import map_jobs

    with pytest.raises(MissingDependencyError, match=re.escape('pip install "posecom[ray]"')):
        map_jobs(print, [()], 1, print, engine="ray")


@pytest.mark.parametrize("extra", [(), ("--engine", "local")])
def test_address_needs_the_ray_engine(run, tmp_path, extra):
    result = run(*GRID, *extra, "--address", "127.0.0.1:6379", "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --address") \
        and "--engine ray" in lines[0]
    assert not (tmp_path / "out").exists()


def test_unknown_engine_is_refused():
    from posecom.evaluation.engines import map_jobs

    with pytest.raises(ConfigError, match="unknown engine 'dask'"):
        map_jobs(print, [()], 1, print, engine="dask")


def test_an_address_nothing_answers_at_is_refused_at_once(run, tmp_path):
    pytest.importorskip("ray", reason=RAY_REASON)
    import socket

    with socket.socket() as s:  # a port of this machine that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    result = run(*GRID, "--engine", "ray", "--address", f"127.0.0.1:{port}", "--out",
                 tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert f"error: no Ray cluster answers at 127.0.0.1:{port}" in result.output
    assert "ray start --head" in result.output
    # before the bench opens its folder: the same command with the right address is not
    # refused as "an unfinished bench" (a run log of 0 runs was left before)
    assert not (tmp_path / "out").exists()


def test_cluster_docs_use_options_bench_has():
    from posecom.cli.bench import bench

    text = (ROOT / "docs" / "cluster.md").read_text()
    options = {opt for p in bench.params for opt in p.opts}
    commands = [shlex.split(line.split("#")[0]) for line in text.splitlines()
                if line.strip().startswith("posecom bench")]
    assert any("--address" in c and "--engine" in c for c in commands)
    unknown = {w.split("=")[0] for c in commands for w in c if w.startswith("--")} - options
    assert not unknown, f"docs/cluster.md uses options posecom bench does not have: {unknown}"
    for needed in ('pip install "posecom[ray]"', "ray start --head",
                   "ray start --address=HEAD:6379"):
        assert needed in text, needed


def _nap(seconds):
    """A run that takes ``seconds`` (module level: the pool's workers import it)."""
    import time

    time.sleep(seconds)
    return seconds


def test_a_ctrl_c_stops_the_local_pools_runs_in_flight():
    """A Ctrl-C (here raised where the first result is reported) ends the sweep at once: the
    worker still in a 120 s run is stopped, not waited for."""
    import time

    from posecom.evaluation.engines import map_jobs

    def report(i, result):
        raise KeyboardInterrupt

    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        map_jobs(_nap, [(0.0,), (120.0,)], 2, report)
    assert time.perf_counter() - start < 60.0


def _blas_threads():
    import scipy.linalg  # noqa: F401  (numpy's and scipy's own OpenBLAS, loaded in the worker)
    from threadpoolctl import threadpool_info

    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


def test_pool_workers_run_blas_on_their_share_of_the_cores(monkeypatch):
    """Each of the local pool's workers runs BLAS on cores // jobs threads (>= 1), whatever the
    parent runs on, forked or spawned: two workers on two cores each holding two OpenBLAS
    threads made the generality set 1.5x slower (docs/cluster.md, "Threads")."""
    import os

    import numpy  # noqa: F401  (BLAS loaded here, so a forked worker inherits its count)

    from posecom.evaluation import engines

    for name in engines._THREAD_VARIABLES:  # the user's own limit, tested below
        monkeypatch.delenv(name, raising=False)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    share = max(1, cores // 2)
    assert engines.worker_blas_threads(2) == share
    assert engines.worker_blas_threads(1) == cores
    assert engines.worker_blas_threads(10 * cores) == 1
    seen = {}
    engines.map_jobs(_blas_threads, [(), ()], 2, lambda i, r: seen.update({i: r}))
    assert seen == {0: [share], 1: [share]}
    # after Ray the workers are spawned: nothing loaded, the variables reach what they load
    monkeypatch.setitem(sys.modules, "ray", sys.modules.get("ray") or object())
    seen.clear()
    engines.map_jobs(_blas_threads, [(), ()], 2, lambda i, r: seen.update({i: r}))
    assert seen == {0: [share], 1: [share]}


def test_a_users_thread_limit_is_kept(monkeypatch):
    """OPENBLAS_NUM_THREADS=1 set by the user stays 1 in the workers, however many cores."""
    from posecom.evaluation import engines

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    assert engines.worker_blas_threads(1) == 1
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "not a number")
    assert engines.worker_blas_threads(1) >= 1


def _warns(x):
    """A run that warns (module level, so worker processes can run it)."""
    import warnings

    from posecom.errors import PosecomWarning

    for _ in range(3):
        warnings.warn(f"something about run {x}", PosecomWarning, stacklevel=2)
    return x


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_runs_warnings_are_said_with_its_name(jobs):
    """In a sweep runs end in any order and in other processes: each warning says its run's
    name, once (before: 'warning: ...' between the runs' lines, of no one)."""
    from posecom.errors import PosecomWarning
    from posecom.evaluation.engines import map_jobs

    results = []
    with pytest.warns(PosecomWarning) as caught:
        map_jobs(_warns, [(1,), (2,)], jobs, lambda i, r: results.append(r),
                 names=["can/seed 0", "mug/seed 0"])
    assert sorted(results) == [1, 2]
    assert sorted(str(w.message) for w in caught) == ["can/seed 0: something about run 1",
                                                      "mug/seed 0: something about run 2"]
