"""``posecom bench``: the evaluation grid, its tables (Markdown and CSV) and plots.

Runs every (object, method, seed) of the grid with
:func:`posecom.evaluation.evaluate.evaluate_run` (and the point-probe baseline where asked), then
writes into the output folder:

- ``table1.md/.csv`` — per object: contact points, arm points, wraps, T_wrap beside the paper's;
- ``table2.md/.csv`` — per object: the mean normalised wrap-configuration distance at the
  checkpoints beside the paper's;
- ``accuracy.md/.csv`` and ``accuracy.png`` — final Chamfer / F-scores / IoU per method, mean
  and spread over seeds, and F-score@5 mm against the number of wraps (or probes);
- ``noise.md/.csv`` and ``noise.png`` — F-score@5 mm against skin noise for one object;
- ``runs.json`` — every run's full record.
"""

import csv
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from ..session.explore import PAPER_METHOD
from .engines import map_jobs
from .evaluate import GroundTruth, RunScore, evaluate_probe, evaluate_run

# Paper Table 1 (contact points, arm points, wraps, T_wrap ms) and Table 2 (wraps, distance).
PAPER_TABLE1 = {"bottle": (143, 150, 12, 135), "apple": (259, 172, 12, 425),
                "sphere": (267, 113, 7, 246), "bunny": (264, 172, 12, 432),
                "pentagon": (141, 167, 12, 132), "vase": (153, 160, 12, 278)}
PAPER_TABLE2 = {"bottle": ((4, 0.31), (8, 0.27), (12, 0.27)),
                "apple": ((4, 0.44), (8, 0.36), (12, 0.28)),
                "sphere": ((4, 0.28), (5, 0.26), (7, 0.24)),
                "bunny": ((6, 0.57), (9, 0.47), (12, 0.31)),
                "pentagon": ((4, 0.34), (8, 0.19), (12, 0.16)),
                "vase": ((6, 0.48), (9, 0.41), (12, 0.31))}
NOISE_LEVELS = ((0.0, 0.0), (0.0005, 0.05), (0.001, 0.1), (0.002, 0.2))

#: The paper's tables are made with the paper's method on the paper's box (the truth's region
#: is the paper's): zero prior mean, the paper's stopping rule, warm fits
#: (:data:`posecom.session.explore.PAPER_METHOD`). The project's defaults off that ground are
#: measured by ``posecom bench --set generality`` (docs/results.md).
PAPER_TABLE_SETTINGS = {k: v for k, v in PAPER_METHOD.items() if k != "region"}


def _digits(x, digits):
    """``x`` to ``digits`` significant digits, without an exponent (1180, not 1.18e+03)."""
    return f"{x:.{digits}g}" if abs(x) < 10 ** digits else f"{x:.0f}"


@dataclasses.dataclass(frozen=True)
class _Stat:
    """The mean and the population standard deviation (ddof 0; None of one value) of a cell:
    ``8.8 ± 0.98`` in Markdown, two numeric columns in CSV (:func:`write_table`)."""

    mean: float
    sd: float | None = None

    def __str__(self):
        return _digits(self.mean, 3) + ("" if self.sd is None else f" ± {_digits(self.sd, 2)}")


def _mean_sd(values):
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return "—"
    sd = float(v.std()) if len(v) > 1 else None
    if sd is not None and sd <= 1e-9 * np.abs(v).max():  # equal values up to rounding
        sd = 0.0
    return _Stat(float(v.mean()), sd)


def _csv_rows(header, rows):
    """The CSV of a table: a :class:`_Stat` column as "<name> mean" and "<name> sd", numbers
    at full precision ("" where a run had none); a repeated name after its column's
    (each "paper" after its column's: "wraps (paper)")."""
    stats = {j for row in rows for j, c in enumerate(row) if isinstance(c, _Stat)}
    names = [f"{header[j - 1]} ({h})" if header.count(h) > 1 and j else h
             for j, h in enumerate(header)]
    out = [[x for j, h in enumerate(names) for x in ((f"{h} mean", f"{h} sd") if j in stats
                                                      else (h,))]]
    for row in rows:
        cells = []
        for j, c in enumerate(row):
            if j not in stats:
                cells.append(c)
            elif isinstance(c, _Stat):
                cells += [c.mean, "" if c.sd is None else c.sd]
            else:
                cells += ["" if c == "—" else c, ""]
        out.append(cells)
    return out


def write_table(path, header, rows):
    """Write ``rows`` as ``path``.md (Markdown) and ``path``.csv (:func:`_csv_rows`)."""
    path = Path(path)
    with open(path.with_suffix(".csv"), "w", newline="") as f:
        csv.writer(f).writerows(_csv_rows(header, rows))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    path.with_suffix(".md").write_text("\n".join(lines) + "\n")


_TRUTHS = {}


def _one(item, spec, grid_step, samples, quick):
    """One run of the grid (module level, so worker processes can run it)."""
    name, method, seed, arm, noise = item
    if name not in _TRUTHS:  # once per object and process
        from ..scene.objects import builtin_object

        _TRUTHS[name] = GroundTruth.of(builtin_object(name), spec, samples)
    if method == "probe":
        return evaluate_probe(_TRUTHS[name], seed=seed, grid_step=grid_step, samples=samples,
                              quick=quick)
    return evaluate_run(_TRUTHS[name], method, seed, arm, noise, grid_step=grid_step,
                        samples=samples, **PAPER_TABLE_SETTINGS)


def run_grid(objects, methods, seeds, spec, quick=False, noise_object=None, echo=print,
             arm_ablation=True, jobs=1, engine="local", address=None, log=None):
    """Every run of the grid, in plan order (RunScore each); ``jobs`` worker processes, or
    Ray tasks with ``engine="ray"`` (:func:`posecom.evaluation.engines.map_jobs`: same scores).

    With a ``log`` (:class:`posecom.evaluation.runlog.RunLog`) each run is recorded as it
    finishes and the runs it holds already are not run again (``posecom bench --resume``)."""
    grid_step = 0.006 if quick else None
    samples = 2000 if quick else 5000
    plan = [(o, m, s, True, (0.0, 0.0)) for o in objects for m in methods for s in seeds]
    if arm_ablation:
        plan += [(o, "active", s, False, (0.0, 0.0)) for o in objects for s in seeds]
    if noise_object:
        plan += [(noise_object, "active", s, True, n) for n in NOISE_LEVELS[1:] for s in seeds]
    start = time.perf_counter()
    names = [_run_name(*p) for p in plan]
    done = {} if log is None else log.done
    scores = [score_from_dict(done[n]) if n in done else None for n in names]
    todo = [i for i, n in enumerate(names) if n not in done]

    def report(j, score):
        i = todo[j]
        name, method, seed, arm, noise = plan[i]
        scores[i] = score
        if log is not None:
            log.add(names[i], score.to_dict())
        last = score.curve[-1] if score.curve else {}
        count = sum(s is not None for s in scores)
        echo(f"[{count:>3}/{len(plan)}] {name:<9} {method:<10} seed {seed} "
             f"{'arm' if arm else 'no-arm':<6} noise {noise[0] * 1e3:.1f} mm "
             f"{noise[1]:.2f} rad: {score.wraps:>3} motions, F@5mm "
             f"{last.get('f5', float('nan')):.3f}, {score.time_s:5.1f} s "
             f"(total {time.perf_counter() - start:6.1f} s)")

    map_jobs(_one, [(plan[i], spec, grid_step, samples, quick) for i in todo], jobs, report,
             engine=engine, address=address, names=[names[i] for i in todo])
    return scores


def _run_name(name, method, seed, arm, noise):
    """A grid run in words, for the error of one that fails: ``sphere/active/seed 0``."""
    extra = "" if arm else "/no arm points"
    if any(noise):
        extra += f"/noise {noise[0] * 1e3:g} mm {noise[1]:g} rad"
    return f"{name}/{method}/seed {seed}{extra}"


def write_reports(scores, out, spec):
    """Tables and plots of a grid (the module docstring lists the files); returns ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs.json").write_text(json.dumps([s.to_dict() for s in scores], indent=1))
    base = [s for s in scores if s.method == "active" and s.arm_points and not any(s.noise)]
    objects = list(dict.fromkeys(s.object for s in scores))
    _write_table1(base, objects, out)
    _write_table2(base, objects, out)
    _write_accuracy(scores, objects, out)
    noisy = [s for s in scores if s.method == "active" and s.arm_points]
    if _write_noise(noisy, objects, out):
        _noise_plot(noisy, out)
    _plots(scores, out)
    return out


def _write_table1(base, objects, out):
    """Paper Table 1: contact points, arm points, wraps and T_wrap of the active runs."""
    rows = []
    for name in objects:
        mine = [s for s in base if s.object == name]
        if not mine:
            continue
        pc, pa, pw, pt = PAPER_TABLE1[name]
        rows.append([name, _mean_sd([s.contact_points for s in mine]), pc,
                     _mean_sd([s.arm_point_count for s in mine]), pa,
                     _mean_sd([s.wraps for s in mine]), pw,
                     _mean_sd([s.t_wrap_ms for s in mine]), pt])
    write_table(out / "table1", ["object", "contact points", "paper", "arm points", "paper",
                                 "wraps", "paper", "T_wrap ms", "paper ms"], rows)


def _write_table2(base, objects, out):
    """Paper Table 2: the wrap-configuration distance at the checkpoints of the active runs."""
    rows = []
    for name in objects:
        mine = [s for s in base if s.object == name]
        if not mine:
            continue
        row = [name]
        for k, (wraps, paper) in enumerate(PAPER_TABLE2[name]):
            marks = [s.checkpoints[k] for s in mine if len(s.checkpoints) > k]
            row += [_mean_sd([m["wraps"] for m in marks]),
                    _mean_sd([m["wrap_distance"] for m in marks]), f"{wraps}: {paper}"]
        rows.append(row)
    write_table(out / "table2", ["object"] + [f"{c} {w}" for c in ("model 1", "model 2", "final")
                                              for w in ("wraps", "distance", "paper")], rows)


def _write_accuracy(scores, objects, out):
    """Final accuracy per object and method (with and without arm points), noise-free runs."""
    rows = []
    for name in objects:
        for method in list(dict.fromkeys(s.method for s in scores)):
            for arm in (True, False):
                mine = [s for s in scores if s.object == name and s.method == method
                        and s.arm_points == arm and not any(s.noise)]
                if not mine:
                    continue
                final = [s.curve[-1] for s in mine if s.curve]
                label = method if arm or method == "probe" else method + " (no arm points)"
                rows.append([name, label,
                             _mean_sd([s.wraps for s in mine]),
                             _mean_sd([f["points"] for f in final]),
                             _mean_sd([f["chamfer_mm"] for f in final]),
                             _mean_sd([f["f2"] for f in final]), _mean_sd([f["f5"] for f in final]),
                             _mean_sd([f["f10"] for f in final]),
                             _mean_sd([f["reach_f5"] for f in final]),
                             _mean_sd([f["iou"] for f in final]),
                             _mean_sd([s.checkpoints[0]["f5"] for s in mine if s.checkpoints])])
    write_table(out / "accuracy", ["object", "method", "motions", "points", "Chamfer mm", "F@2mm",
                                   "F@5mm", "F@10mm", "F@5mm reachable", "IoU",
                                   "F@5mm at model 1"], rows)


def _write_noise(noisy, objects, out):
    """F-score@5 mm per skin-noise level of each object run at two levels or more; any?"""
    rows = []
    for name in objects:
        levels = sorted({s.noise for s in noisy if s.object == name})
        if len(levels) < 2:
            continue
        for level in levels:
            mine = [s for s in noisy if s.object == name and s.noise == level]
            rows.append([name, level[0] * 1e3, level[1],
                         _mean_sd([s.curve[-1]["f5"] for s in mine])])
    if rows:
        write_table(out / "noise", ["object", "position std mm", "normal std rad", "F@5mm"],
                    rows)
    return bool(rows)


def load_scores(path):
    """The RunScores of an earlier grid's ``runs.json``."""
    return [score_from_dict(d) for d in json.loads(Path(path).read_text())]


def score_from_dict(d):
    """A RunScore from its :meth:`~posecom.evaluation.evaluate.RunScore.to_dict`."""
    return RunScore(**dict(d, noise=tuple(d["noise"])))


def _noise_plot(noisy, out):
    """F-score@5 mm against the skin's position noise (normal noise rises with it)."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is

    fig = Figure(figsize=(4.2, 3.2))
    ax = fig.subplots()
    for name in dict.fromkeys(s.object for s in noisy):
        levels = sorted({s.noise for s in noisy if s.object == name})
        if len(levels) < 2:
            continue
        f5 = [[s.curve[-1]["f5"] for s in noisy if s.object == name and s.noise == lv]
              for lv in levels]
        x = [1e3 * lv[0] for lv in levels]
        ax.errorbar(x, [np.mean(v) for v in f5], yerr=[np.std(v) for v in f5], marker="o",
                    capsize=3, label=name)
    ax.set_xlabel("contact position noise std (mm)\n(normal noise 0.1 rad per mm)")
    ax.set_ylabel("F-score @ 5 mm (final estimate)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "noise.png", dpi=100)


def _plots(scores, out):
    """F-score@5 mm against motions (wraps or probes) and against points, one run a line."""
    import matplotlib
    from matplotlib.figure import Figure

    objects = list(dict.fromkeys(s.object for s in scores if not any(s.noise)))
    keys = sorted({(s.method, s.arm_points) for s in scores})
    colors = {k: matplotlib.colormaps["tab10"](i) for i, k in enumerate(keys)}
    fig = Figure(figsize=(4.2 * len(objects), 7.0))
    axes = fig.subplots(2, len(objects), squeeze=False)
    for col, name in enumerate(objects):
        seen = set()
        for s in scores:
            if s.object != name or any(s.noise) or not s.curve:
                continue
            key = (s.method, s.arm_points)
            no_arm = "" if s.arm_points or s.method == "probe" else " no arm"
            label = None if key in seen else s.method + no_arm
            seen.add(key)
            f5 = [c["f5"] for c in s.curve]
            for row, x in enumerate(([c["motions"] for c in s.curve],
                                     [c["points"] for c in s.curve])):
                axes[row][col].plot(x, f5, color=colors[key], lw=1, alpha=0.8,
                                    label=label if row == 0 else None)
        axes[0][col].set_title(name, fontsize=9)
        axes[0][col].set_xscale("log")
        axes[0][col].set_xlabel("robot motions (wraps or probes)", fontsize=8)
        axes[1][col].set_xlabel("points in T", fontsize=8)
        for row in (0, 1):
            axes[row][col].set_ylim(0, 1.04)  # lines at F = 1 stay visible
    for row in (0, 1):
        axes[row][0].set_ylabel("F-score @ 5 mm")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "accuracy.png", dpi=130)
