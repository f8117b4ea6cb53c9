"""``report.html`` of a ``posecom bench`` folder: its tables and its curves, interactive.

Reads what :func:`posecom.evaluation.bench.write_reports` wrote (``runs.json`` and the tables' CSV
files) and draws, per object, F-score@5 mm against the robot's motions (wraps or probes) of
every run, coloured by method, and F-score@5 mm against skin noise when the grid has it.
One self-contained page (plotly.js inlined, :mod:`posecom.report.page`).
"""

import html
import json
from pathlib import Path

from .page import asset, render, table, write_page

#: The tables of a bench folder, in page order, with their titles.
TABLES = (("table1", "Table 1: points, wraps and T_wrap beside the paper's"),
          ("table2", "Table 2: wrap-configuration distance beside the paper's"),
          ("accuracy", "Accuracy of the final estimates (mean ± sd over seeds)"),
          ("noise", "Skin-noise robustness"))
_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")


def _label(run):
    no_arm = "" if run["arm_points"] or run["method"] == "probe" else " (no arm points)"
    return run["method"] + no_arm


def _curve_chart(name, runs, colors):
    """F-score@5 mm against motions, one line per run of ``name``."""
    traces, seen = [], set()
    for run in runs:
        if run["object"] != name or any(run["noise"]) or not run["curve"]:
            continue
        label = _label(run)
        traces.append({"type": "scatter", "mode": "lines+markers", "name": label,
                       "legendgroup": label, "showlegend": label not in seen,
                       "x": [c["motions"] for c in run["curve"]],
                       "y": [c["f5"] for c in run["curve"]],
                       "line": {"color": colors[label], "width": 1.5}, "marker": {"size": 4},
                       "hovertemplate": f"{label}, seed {run['seed']}: %{{x}} motions, "
                                        f"F@5mm %{{y:.3f}}<extra></extra>"})
        seen.add(label)
    layout = {"title": {"text": name}, "height": 360, "margin": {"t": 40, "b": 45},
              "xaxis": {"title": {"text": "robot motions (wraps or probes)"}, "type": "log"},
              "yaxis": {"title": {"text": "F-score @ 5 mm"}, "range": [0, 1.04]}}
    return {"id": f"curve-{name}", "traces": traces, "layout": layout}


def _noise_chart(runs):
    """Final F-score@5 mm against the skin's position noise, per object; None without."""
    noisy = [r for r in runs if r["method"] == "active" and r["arm_points"] and r["curve"]]
    traces = []
    for name in dict.fromkeys(r["object"] for r in noisy):
        levels = sorted({tuple(r["noise"]) for r in noisy if r["object"] == name})
        if len(levels) < 2:
            continue
        mine = [[r["curve"][-1]["f5"] for r in noisy if r["object"] == name
                 and tuple(r["noise"]) == lv] for lv in levels]
        traces.append({"type": "scatter", "mode": "lines+markers", "name": name,
                       "x": [1e3 * lv[0] for lv in levels],
                       "y": [sum(v) / len(v) for v in mine]})
    if not traces:
        return None
    layout = {"title": {"text": "skin noise"}, "height": 360,
              "xaxis": {"title": {"text": "contact position noise std (mm)"}},
              "yaxis": {"title": {"text": "final F-score @ 5 mm"}, "range": [0, 1.04]}}
    return {"id": "noise", "traces": traces, "layout": layout}


def _tables(out):
    """The bench's tables as its Markdown files show them (``8.8 ± 0.98``; the CSVs hold the
    mean and the sd apart)."""
    parts = []
    for stem, title in TABLES:
        path = out / f"{stem}.md"
        if path.is_file():
            rows = [[c.strip() for c in line.strip().strip("|").split("|")]
                    for line in path.read_text().splitlines() if line.startswith("|")]
            rows = [r for r in rows if not all(set(c) <= {"-"} for c in r)]  # the rule line
            parts.append(f"<h2>{html.escape(title)}</h2>" + table(rows[1:], rows[0]))
    return "\n".join(parts)


def write_bench_report(out):
    """Write ``out/report.html`` of a bench folder; returns (path, bytes).

    Parameters
    ----------
    out : str or Path
        A folder written by :func:`posecom.evaluation.bench.write_reports` (``runs.json``, tables).
    """
    out = Path(out)
    runs = json.loads((out / "runs.json").read_text())
    labels = list(dict.fromkeys(_label(r) for r in runs))
    colors = {k: _COLORS[i % len(_COLORS)] for i, k in enumerate(labels)}
    names = list(dict.fromkeys(r["object"] for r in runs if not any(r["noise"])))
    charts = [_curve_chart(name, runs, colors) for name in names]
    noise = _noise_chart(runs)
    charts += [noise] if noise else []
    title = f"posecom bench: {len(runs)} runs, {len(names)} objects"
    body = (f"<header><h1>{html.escape(title)}</h1><div class=\"note\">every run's F-score "
            f"@ 5 mm after each motion; click a legend entry to hide a method</div></header>"
            + "".join(f"<div id=\"{c['id']}\" class=\"chart\"></div>" for c in charts)
            + f"<section>{_tables(out)}</section>")
    path = out / "report.html"
    return path, write_page(path, render(title, body, {"charts": charts}, asset("bench.js")))
