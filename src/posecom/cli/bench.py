"""``posecom bench``: the evaluation grid on the local process pool or on Ray (``posecom.cli``).

The command parses, calls :mod:`posecom.evaluation.bench` or
:mod:`posecom.evaluation.generality` and prints; where the runs execute is
:mod:`posecom.evaluation.engines`' (``docs/cluster.md``).
"""

import contextlib
import json
import sys
import time
from pathlib import Path

import click

from ..errors import PosecomError
from ..evaluation.engines import ENGINES
from ..evaluation.runlog import open_run_log

_STRATEGIES = ("active", "random", "sequential", "probe")


@click.command()
@click.option("--objects", default="bottle,apple,sphere,bunny,pentagon,vase",
              show_default="the six built-ins with --set paper; all 24 members with --set "
                           "generality",
              help="Comma-separated built-in objects (--set paper), or members of the "
                   "generality set (--set generality).")
@click.option("--seeds", type=int, default=None,
              help="Seeds 0..N-1 per run; default 5 with --set paper (1 with --quick), 1 with "
                   "--set generality.")
@click.option("--strategies", default="active,random,sequential,probe",
              show_default="active,random,sequential,probe with --set paper; active with "
                           "--set generality",
              help="Comma-separated: active, random, sequential, probe (--set paper); with "
                   "--set generality, any of active, random, sequential to compare.")
@click.option("--noise-object", default="sphere", show_default=True,
              help="Object of the skin-noise robustness curve ('' to skip).")
@click.option("--quick", is_flag=True,
              help="Coarse grid, fewer samples, one seed unless --seeds is given (CI).")
@click.option("--jobs", type=int, default=2, show_default=True,
              help="Worker processes; with --engine ray and no --address, the CPUs of the "
                   "local Ray instance.")
@click.option("--engine", type=click.Choice(ENGINES), default="local", show_default=True,
              help="Where the runs execute: 'local' worker processes, or 'ray' tasks (pip "
                   "install \"posecom[ray]\"; docs/cluster.md). Same tables, timing aside.")
@click.option("--address", metavar="ADDR", default=None,
              help="The Ray cluster to run on (HEAD:6379, or 'auto'); --engine ray only. "
                   "Default: a local Ray instance.")
@click.option("--from-runs", type=click.Path(dir_okay=False), default=None,
              help="Only rewrite the tables and plots from an earlier runs.json.")
@click.option("--set", "test_set", type=click.Choice(["paper", "generality"]), default="paper",
              show_default=True,
              help="'paper': the six objects on the paper's box (Tables 1-2, ablations); "
                   "'generality': 24 objects nobody tuned on, in the default workspace "
                   "(docs/results.md).")
@click.option("--held-out", type=int, default=None, metavar="DRAW",
              help="--set generality: instead of its members, 12 pybullet meshes outside it "
                   "(held-out draw DRAW, 1-40, by the set's rules): objects no one has run.")
@click.option("--out", type=click.Path(file_okay=False), default="results", show_default=True)
@click.option("--resume", is_flag=True,
              help="Continue the interrupted bench in --out (the same options): the runs it "
                   "finished are kept, not run again.")
@click.option("--overwrite", is_flag=True,
              help="Start afresh even if --out holds a bench, interrupted or finished (its "
                   "tables, plots and runs are removed first).")
def bench(objects, seeds, strategies, noise_object, quick, jobs, engine, address, from_runs,
          test_set, held_out, out, resume, overwrite):
    """Evaluate the method against ground truth: Tables 1 and 2, accuracy, ablations.

    Every run is kept in OUT/runs.log.jsonl as it finishes: after a Ctrl-C or a kill, the same
    command with --resume runs only the rest."""
    from ..evaluation.bench import load_scores, run_grid, write_reports
    from ..evaluation.engines import check_engine
    from ..progress import Progress
    from ..robot.spec import get_preset

    check_engine(engine, address)
    if seeds is not None and seeds < 1:
        raise PosecomError(f"--seeds {seeds}: give 1 or more")
    if jobs < 1:
        raise PosecomError(f"--jobs {jobs}: give 1 or more worker processes")
    if resume and overwrite:
        raise PosecomError("--resume keeps the runs in --out, --overwrite drops them: give one")
    if test_set == "generality":
        given = _given(objects=objects, strategies=strategies, noise_object=noise_object,
                       quick=quick, from_runs=from_runs)
        members = _generality_choice(objects if "objects" in given else None, given, held_out)
        kinds = [k for k in strategies.split(",") if k] if "strategies" in given else None
        _bench_generality(out, jobs, 1 if seeds is None else seeds, engine, address, resume,
                          overwrite, members, f"of held-out draw {held_out}" if held_out
                          is not None else "(--objects)" if "objects" in given
                          else "of the generality set", kinds)
        return
    if held_out is not None:
        raise PosecomError("--held-out draws members for --set generality; add --set generality")
    if from_runs:
        write_reports(load_scores(from_runs), out, get_preset("default"))
        _write_bench_report(out)
        click.echo(f"wrote {out}/ from {from_runs}")
        return
    names, methods = _grid_choice(objects, strategies, noise_object)
    seeds = (1 if quick else 5) if seeds is None else seeds
    log = open_run_log(out, {"set": "paper", "objects": names, "methods": methods,
                             "seeds": seeds, "quick": quick, "noise_object": noise_object},
                       resume, overwrite)
    kept = len(log.done)
    if kept:
        click.echo(f"{kept} finished runs kept from {log.path}")
    start = time.perf_counter()
    with _kept_on_interrupt(log), Progress("bench runs", echo=click.echo) as bar:
        scores = run_grid(names, methods, list(range(seeds)), get_preset("default"),
                          quick=quick, noise_object=noise_object or None, echo=bar.step,
                          jobs=jobs, engine=engine, address=address, log=log)
    write_reports(scores, out, get_preset("default"))
    log.remove()
    _write_bench_report(out)
    click.echo(f"{_runs_line(len(scores), kept, 'runs')} in {time.perf_counter() - start:.1f} "
               f"s ({_where(engine, address, jobs)}); wrote {out}/")


def _given(**values):
    """The names of the options among ``values`` that differ from their defaults (given, on
    the command line or by a caller of the command)."""
    params = {p.name: p for p in bench.params}
    return {name for name, value in values.items()
            if (bool(value) if getattr(params[name], "is_flag", False)  # a flag: set or not
                else value != params[name].default)}


def _generality_choice(objects, given, held_out=None):
    """The generality set's members of ``--objects`` (all without it) or the held-out draw; the
    paper set's options among ``given`` are refused, not ignored."""
    from ..scene.testset import check_members, held_out_set

    paper_only = [f"--{n.replace('_', '-')}" for n in ("noise_object", "quick", "from_runs")
                  if n in given]
    if paper_only:
        raise PosecomError(f"{', '.join(paper_only)}: options of --set paper; --set generality "
                           f"runs one full session per member (--objects chooses members)")
    if held_out is not None:
        if objects is not None:
            raise PosecomError("--objects and --held-out both choose the members: give one")
        return held_out_set(held_out)
    return check_members(None if objects is None else [o for o in objects.split(",") if o])


def _grid_choice(objects, strategies, noise_object=""):
    """The objects and methods of ``--objects`` and ``--strategies``, checked (each once), and
    ``--noise-object`` before any run is made."""
    from ..scene.objects import BUILTIN_OBJECTS

    names = [o for o in objects.split(",") if o]
    bad = [o for o in [*names, noise_object] if o and o not in BUILTIN_OBJECTS]
    methods = [m for m in strategies.split(",") if m]
    wrong = [m for m in methods if m not in _STRATEGIES]
    if bad or not names:
        raise PosecomError(f"unknown object(s): {', '.join(bad) or '(none)'}; the built-in "
                           f"objects: {', '.join(BUILTIN_OBJECTS)} (--set generality for others)")
    if wrong or not methods:
        raise PosecomError(f"unknown strategy(ies): {', '.join(wrong) or '(none)'}; "
                           f"strategies: {', '.join(_STRATEGIES)}")
    for option, given in (("--objects", names), ("--strategies", methods)):
        if len(set(given)) < len(given):
            raise PosecomError(f"{option} {','.join(given)}: give each once")
    return names, methods


def _runs_line(total, kept, noun):
    """"24 sessions", or "24 sessions (6 kept from the log, 18 run now)" after a resume."""
    return f"{total} {noun}" + (f" ({kept} kept from the log, {total - kept} run now)"
                                if kept else "")


@contextlib.contextmanager
def _kept_on_interrupt(log):
    """A Ctrl-C says where the finished runs are and how to go on (exit status 130)."""
    try:
        yield
    except KeyboardInterrupt:
        click.echo(f"\ninterrupted: {len(log.done)} finished runs kept in {log.path}; the same "
                   "command with --resume runs the rest", err=True)
        sys.exit(130)


def _where(engine, address, jobs):
    """Where the runs went, in words."""
    if engine == "local":
        return f"{jobs} local jobs"
    return f"Ray at {address}" if address else f"local Ray instance, {jobs} CPUs"


def _write_bench_report(out):
    """The bench folder's report.html (posecom.report.bench_page)."""
    from ..report.bench_page import write_bench_report

    path, size = write_bench_report(out)
    click.echo(f"wrote {path} ({size / 2**20:.1f} MB)")


def _bench_generality(out, jobs, seeds, engine, address, resume, overwrite, names, which,
                      strategies=None):
    """``posecom bench --set generality``: the test set's table (docs/results.md) of the
    members ``names`` of ``which`` (the set, or a held-out draw), per strategy if given."""
    from ..evaluation.generality import check_strategies, run_set, write_table

    if strategies is not None:
        check_strategies(strategies)
    log = open_run_log(out, {"set": "generality", "objects": names, "seeds": seeds,
                             **({} if strategies is None else {"strategies": strategies})},
                       resume, overwrite)
    click.echo(f"{len(names)} objects {which} x {seeds} seed(s)"
               + ("" if strategies is None else f" x {len(strategies)} strategies") + ", default "
               f"settings, {_where(engine, address, jobs)}"
               + (f"; {len(log.done)} sessions kept from {log.path}" if log.done else ""))
    start, kept = time.perf_counter(), len(log.done)
    with _kept_on_interrupt(log):
        rows = run_set(names, jobs=jobs, echo=click.echo,
                       seed=0 if seeds == 1 else range(seeds), engine=engine,
                       address=address, log=log, strategies=strategies)
    out = Path(out)
    (out / "generality.json").write_text(json.dumps(rows, indent=1))
    log.remove()
    text = write_table(rows, out / "generality.md")
    click.echo(text.strip().splitlines()[-1])
    click.echo(f"{_runs_line(len(rows), kept, 'sessions')} in "
               f"{time.perf_counter() - start:.0f} s; wrote {out / 'generality.md'}")
