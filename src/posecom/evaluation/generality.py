"""Score simulated sessions on the generality test set (:mod:`posecom.scene.testset`).

:func:`score_object` runs one session on the simulated robot and scores its final estimate
against the true mesh (:func:`posecom.evaluation.evaluate.surface_scores`); :func:`run_set`
does it for a list of members (and seeds) in worker processes or Ray tasks
(:mod:`posecom.evaluation.engines`), and :func:`write_table` writes the Markdown table with a
summary line. Session settings are passed straight through to
:class:`~posecom.session.settings.SessionSettings`, so this module needs to know none of
them.
"""

import math
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError, PosecomError

__all__ = ["COLUMNS", "EARLY_F5", "check_strategies", "format_table", "run_set", "score_object",
           "strategy_table", "summary", "write_table"]

#: Keys of every row, in table order.
COLUMNS = ("object", "extents_cm", "wraps", "stop_reason", "f5", "chamfer_mm", "time_s")
#: F-score@5 mm below which a session that stopped on its threshold counts as stopped early.
EARLY_F5 = 0.80
_HEADER = ("object", "extents (cm)", "wraps", "stop reason", "F-score@5 mm", "Chamfer (mm)",
           "F-score@5 mm, reachable part", "unsupported %", "time (s)")


def score_object(obj, settings_kwargs, seed=0, spec=None, planes_factory=None, samples=5000,
                 strategy=None):
    """Run one simulated session on ``obj`` and score its final estimate.

    Parameters
    ----------
    obj : SceneObject
        The placed object (world frame, m).
    settings_kwargs : dict
        Keyword arguments of :class:`~posecom.session.explore.SessionSettings` except ``seed``.
    seed : int
        The session's seed.
    spec : RobotSpec, optional
        The robot; the ``"default"`` preset if omitted.
    planes_factory : callable, optional
        ``planes_factory(spec, region) -> list of WrapPlane``, ``region`` the settings' (3, 2)
        query region (m); the default wrap set if omitted.
    samples : int
        Surface samples of the true mesh and of the estimate.
    strategy : Strategy, optional
        A strategy object of one's own (:mod:`posecom.session.strategies`) in place of
        ``settings_kwargs["strategy"]``, the built-in one it names.

    Returns
    -------
    dict
        The :data:`COLUMNS`: ``extents_cm`` (3,) tuple (cm), ``wraps`` made, ``stop_reason``
        (``"error: <message>"`` when a PosecomError stopped the session; then ``f5`` is 0 and
        ``chamfer_mm`` NaN), ``f5`` in [0, 1], ``chamfer_mm`` (mm) and ``time_s``, the session's
        wall time (s); plus ``f2``, ``f10`` and ``reach_f5`` (F-score@5 mm on the part of the
        true surface within 5 mm of a contact of some wrap of the default candidate set of the
        session's region on the true mesh, docs/metrics.md, "The reachable part") and
        ``unsupported``, the final estimate's share far from every contact
        (:mod:`posecom.session.support`).
    """
    from ..robot.spec import get_preset
    from ..session.explore import SessionSettings
    from ..simulator.session import simulated_session
    from .evaluate import GroundTruth, surface_scores

    if "seed" in settings_kwargs:
        raise ValueError("pass the seed as score_object(..., seed=...), not in settings_kwargs")
    row = _blank_row(obj.name, tuple(float(e) for e in np.round(obj.extents * 100, 1)))
    start = time.perf_counter()
    try:
        spec = get_preset("default") if spec is None else spec
        settings = SessionSettings(seed=seed, **settings_kwargs)
        planes = None if planes_factory is None else planes_factory(spec, np.asarray(
            settings.region, dtype=np.float64))
        session, _ = simulated_session(obj, spec, settings, planes=planes, strategy=strategy)
        row["time_s"] = time.perf_counter() - start
        row["wraps"], row["stop_reason"] = len(session.iterations), session.stop_reason_
        row["unsupported"] = session.unsupported_share_  # the low-confidence flag's share
        truth = GroundTruth.of(obj, spec, samples, region=settings.region)  # the session's wraps
        scores = surface_scores(session.isosurfaces_[-1], truth)
    except PosecomError as err:
        row["time_s"] = time.perf_counter() - start
        row["stop_reason"] = f"error: {err}"
        return row
    row.update({k: float(scores[k]) for k in ("f5", "chamfer_mm", "f2", "f10", "reach_f5")})
    return row


def _blank_row(name, extents_cm, stop_reason=""):
    """A row before (or without) a session: no wraps, F-scores 0, Chamfer NaN."""
    return {"object": name, "extents_cm": extents_cm, "wraps": 0, "stop_reason": stop_reason,
            "f5": 0.0, "chamfer_mm": math.nan, "time_s": 0.0, "f2": 0.0, "f10": 0.0,
            "reach_f5": 0.0}


def _score_named(name, settings_kwargs, seed, spec, planes_factory, strategy=None):
    """Build the member ``name`` and score it (module level, so worker processes can run it);
    ``strategy`` a strategy object of one's own, if not the settings' built-in one."""
    from ..scene.testset import testset_object

    tag = {"seed": seed, "strategy": settings_kwargs.get("strategy", "active")
           if strategy is None else strategy.name}
    try:
        obj = testset_object(name)
    except PosecomError as err:
        return dict(_blank_row(name, (math.nan,) * 3, f"error: {err}"), **tag)
    return dict(score_object(obj, settings_kwargs, seed, spec, planes_factory,
                             strategy=strategy), **tag)


def run_set(names, jobs=2, echo=print, seed=0, spec=None, planes_factory=None, engine="local",
            address=None, log=None, strategies=None, **settings_kwargs):
    """Score a session on each member of the test set, in ``jobs`` worker processes.

    Parameters
    ----------
    names : sequence of str
        Members (:func:`posecom.scene.testset.generality_set`).
    jobs : int
        Worker processes (1 runs in this process).
    echo : callable or None
        Called with one line per finished session.
    seed : int or sequence of int
        The sessions' seed; with a sequence, every member is run once per seed.
    spec, planes_factory
        As in :func:`score_object`; with ``jobs > 1`` or Ray, ``planes_factory`` must be
        picklable (a module-level function).
    engine, address
        Where the sessions run: ``"local"`` processes or ``"ray"`` tasks
        (:func:`posecom.evaluation.engines.map_jobs`); the rows are the same, ``time_s`` aside.
    log : RunLog, optional
        Records each row as its session finishes; the rows it holds already are not run again
        (:mod:`posecom.evaluation.runlog`, ``posecom bench --resume``).
    strategies : sequence of str or Strategy, optional
        Run every member and seed once per strategy (``SessionSettings.strategy``: ``active``,
        ``random``, ``sequential``, or a strategy object of one's own,
        :mod:`posecom.session.strategies`; with ``jobs > 1`` it must be picklable, an instance
        of a module-level class) to compare them (:func:`strategy_table`, by ``name``); the
        settings' strategy if None.
    **settings_kwargs
        Passed to :class:`~posecom.session.explore.SessionSettings` unchanged.

    Returns
    -------
    list of dict
        One row per name, seed and strategy (member by member, then seed, then strategy), in
        the order of ``names``: :func:`score_object`'s keys, the row's ``seed`` and
        ``strategy``.

    Raises
    ------
    ConfigError
        For a name that is not a member, before any session runs.
    """
    from ..scene.testset import check_members
    from .engines import map_jobs

    names = check_members(list(names))
    seeds = [seed] if isinstance(seed, int | np.integer) else list(seed)
    kinds = [None] if strategies is None else check_strategies(strategies)
    plan = [(n, s, k) for n in names for s in seeds for k in kinds]
    runs = [f"{n}/seed {s}" + ("" if k is None else f"/{_name(k)}") for n, s, k in plan]
    done = {} if log is None else log.done
    rows = [dict(done[r], extents_cm=tuple(done[r]["extents_cm"])) if r in done else None
            for r in runs]
    todo = [i for i, r in enumerate(runs) if r not in done]
    start = time.perf_counter()

    def label(name, seed, kind):
        return (name + (f" seed {seed}" if len(seeds) > 1 else "")
                + (f" {_name(kind)}" if len(kinds) > 1 else ""))

    width = max([14] + [len(label(*p)) for p in plan])

    def report(j, row):
        i = todo[j]
        rows[i] = row
        if log is not None:
            log.add(runs[i], row)
        if echo is not None:
            count = sum(r is not None for r in rows)
            which = label(row["object"], row["seed"], row.get("strategy"))
            echo(f"[{count:>2}/{len(plan)}] {which:<{width}} {row['wraps']:>2} wraps, "
                 f"{row['stop_reason']:<16} F@5mm {row['f5']:.3f}, {row['time_s']:5.1f} s "
                 f"(total {time.perf_counter() - start:6.1f} s)")

    jobs_args = [(n, dict(settings_kwargs, strategy=k), s, spec, planes_factory)
                 if isinstance(k, str) else (n, settings_kwargs, s, spec, planes_factory)
                 + (() if k is None else (k,))  # a strategy object of one's own
                 for n, s, k in (plan[i] for i in todo)]
    map_jobs(_score_named, jobs_args, jobs, report, engine=engine, address=address,
             names=[runs[i] for i in todo])
    return rows


def check_strategies(strategies):
    """The strategies to compare (a name, or a sequence of names and strategy objects),
    checked: names against the session's built-ins, objects against the protocol
    (:func:`posecom.session.strategies.make_strategy`), and each name once."""
    from ..session.settings import STRATEGIES
    from ..session.strategies import make_strategy

    kinds = [strategies] if isinstance(strategies, str) else list(strategies)
    if "probe" in kinds:
        raise ConfigError("probe is the paper set's point-probe baseline, not a session "
                          f"strategy: --set generality compares {', '.join(STRATEGIES)}")
    bad = [str(k) for k in kinds if isinstance(k, str) and k not in STRATEGIES]
    if bad or not kinds:
        raise ConfigError(f"unknown strategy {', '.join(bad) or '(none given)'}: choose among "
                          f"{', '.join(STRATEGIES)}, or give a strategy object")
    kinds = [k if isinstance(k, str) else make_strategy(k) for k in kinds]
    names = [_name(k) for k in kinds]
    if len(set(names)) < len(names):
        raise ConfigError(f"strategies {', '.join(names)}: each once")
    return kinds


def _name(kind):
    """A strategy's name: a built-in's, or an object's ``name``."""
    return kind if isinstance(kind, str) else kind.name


def _cell(value, digits):
    return "—" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _early(row):
    """Whether a session stopped on its threshold below :data:`EARLY_F5` (stopped early)."""
    return row["stop_reason"] == "threshold" and row["f5"] < EARLY_F5


def _strategy(row):
    return row.get("strategy", "active")  # rows from before the strategies were compared


def _low_confidence(row):
    from ..session.support import low_confidence_reason

    return bool(low_confidence_reason(row.get("unsupported")))


def summary(rows):
    """The summary line: median and minimum F-score@5 mm, early threshold stops (and how many
    of them were flagged low-confidence, :mod:`posecom.session.support`)."""
    f5 = np.array([r["f5"] for r in rows], dtype=np.float64)
    early = [r for r in rows if _early(r)]
    if not len(f5):
        return "No sessions."
    flagged = sum(map(_low_confidence, early))
    low = sum(map(_low_confidence, rows))
    return (f"{len(rows)} sessions: median F-score@5 mm {np.median(f5):.3f}, minimum "
            f"{f5.min():.3f}; {len(early)} stopped on \"threshold\" with F-score@5 mm < "
            f"{EARLY_F5:.2f} ({flagged} of them flagged low-confidence); {low} flagged "
            f"low-confidence in all.")


def strategy_table(rows):
    """Markdown of the strategies compared (one line each): sessions, median and minimum
    F-score@5 mm, median wraps, early threshold stops, results flagged low-confidence."""
    lines = ["| strategy | sessions | median F-score@5 mm | minimum | median wraps | "
             f"\"threshold\" stops < {EARLY_F5:.2f} | low-confidence |", "|---" * 7 + "|"]
    for kind in dict.fromkeys(map(_strategy, rows)):
        mine = [r for r in rows if _strategy(r) == kind]
        f5 = np.array([r["f5"] for r in mine], dtype=np.float64)
        early = sum(map(_early, mine))
        lines.append(f"| {kind} | {len(mine)} | {np.median(f5):.3f} | {f5.min():.3f} | "
                     f"{np.median([r['wraps'] for r in mine]):g} | {early} | "
                     f"{sum(map(_low_confidence, mine))} |")
    return "\n".join(lines) + "\n"


def format_table(rows):
    """Markdown of the rows (:data:`COLUMNS`) and the :func:`summary` line below them; a
    ``seed`` column after the object's when the rows hold more than one seed, a ``strategy``
    column and the :func:`strategy_table` when they hold more than one strategy."""
    seeded = len({r.get("seed") for r in rows}) > 1
    compared = len(set(map(_strategy, rows))) > 1
    header = _HEADER[:1] + ("seed",) * seeded + ("strategy",) * compared + _HEADER[1:]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        ext = " x ".join(_cell(e, 1) for e in r["extents_cm"])
        cells = (r["object"], *((str(r.get("seed")),) * seeded),
                 *((_strategy(r),) * compared), ext, str(r["wraps"]),
                 r["stop_reason"].replace("|", "/"), _cell(r["f5"], 3),
                 _cell(r["chamfer_mm"], 2), _cell(r.get("reach_f5", math.nan), 3),
                 _unsupported_cell(r), _cell(r["time_s"], 1))
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n\n"
    return text + (strategy_table(rows) + "\n" if compared else "") + summary(rows) + "\n"


def _unsupported_cell(row):
    """The unsupported share in percent, bold where it flags the result low-confidence."""
    share = row.get("unsupported")
    cell = _cell(None if share is None else 100.0 * share, 1)
    return f"**{cell}**" if _low_confidence(row) else cell


def write_table(rows, path_md):
    """Write :func:`format_table` of ``rows`` to the Markdown file ``path_md``; returns it."""
    text = format_table(rows)
    Path(path_md).write_text(text)
    return text
