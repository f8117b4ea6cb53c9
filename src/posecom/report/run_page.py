"""``report.html`` of a run folder: the session in 3-D, iteration by iteration.

One self-contained page (plotly.js inlined, :mod:`posecom.report.page`): the estimate after
each wrap coloured by posterior std on the paper's scale (``jet``, 0 to
:data:`posecom.io.session.STD_SCALE`), the training points by kind and the true object as
layers that the legend switches, the wrap's plane and the arm through its trajectory, a
slider and a play button over the iterations, the u of every plane after each iteration with
the chosen plane marked, and the session's numbers. The URL hash selects a view
(``#iteration=3&frame=0&hide=estimate``), so a link (and the browser test) can show one.
"""

import html
import re
from pathlib import Path

import numpy as np

from ..io.wraps import WRAP_DIRECTIONS
from .page import MAX_REPORT_BYTES, asset, check_page_path, render, table, write_page
from .run_data import POINT_KINDS, load_run, plane_polygon

#: Lengths in the page are integers of this many metres (0.1 mm), std of ``STD_UNIT``.
UNIT = 1e-4
STD_UNIT = 1e-3
#: Milliseconds per arm configuration when playing.
FRAME_MS = 120
#: Marker styles of the point layers (the PNG figures' colours); region points start hidden.
POINT_STYLES = {
    "contact": {"label": "contacts", "color": "#e31a1c", "size": 3.5, "symbol": "circle"},
    "arm": {"label": "arm points", "color": "#1f3fbf", "size": 2.5, "symbol": "circle"},
    "above": {"label": "+d points (y = +1)", "color": "#ff7f00", "size": 1.6,
              "symbol": "circle"},
    "below": {"label": "-d points (y = -1)", "color": "#33a02c", "size": 1.6,
              "symbol": "circle"},
    "region": {"label": "region points", "color": "#888888", "size": 1.2, "symbol": "circle",
               "visible": "legendonly"},
    "free": {"label": "free-space points (y = +1)", "color": "#6a3d9a", "size": 1.4,
             "symbol": "square", "visible": "legendonly"},
}


def std_colorscale(steps=11):
    """The paper's colour scale (matplotlib's ``jet``) as plotly colorscale stops."""
    from matplotlib import colormaps

    from .estimate import STD_CMAP

    cmap = colormaps[STD_CMAP]
    out = []
    for t in np.linspace(0.0, 1.0, steps):
        r, g, b, _ = cmap(float(t))
        out.append([round(float(t), 3), f"rgb({round(r * 255)},{round(g * 255)},{round(b * 255)})"])
    return out


def _ints(a, unit):
    return np.round(np.asarray(a, float).reshape(-1) / unit).astype(np.int64).tolist()


def _mesh(vertices, faces, std=None):
    m = {"v": _ints(vertices, UNIT), "f": np.asarray(faces, np.int64).reshape(-1).tolist()}
    if std is not None:
        m["s"] = _ints(np.nan_to_num(std, nan=0.0), STD_UNIT)
    return m


def _polygon_mesh(polygon):
    """A convex polygon (k, 3) as a triangle fan."""
    k = len(polygon)
    return _mesh(polygon, [[0, t, t + 1] for t in range(1, k - 1)])


def _bounds(run, region):
    """Axis ranges of the 3-D view: the data (meshes, contacts, arm points) padded, in the
    region; the whole region when there are no data."""
    parts = [m[0] for m in run.meshes if m is not None and len(m[0])]
    parts += [run.points[k][0] for k in ("contact", "arm") if k in run.points]
    parts += [arm[-1][:1] for arm in run.arms if arm]  # the arm's base point
    if run.truth is not None:
        parts.append(run.truth[0])
    if not parts:
        return region.tolist()
    X = np.concatenate(parts)
    lo, hi = X.min(axis=0), X.max(axis=0)
    pad = 0.15 * max(float(np.max(hi - lo)), 0.01)
    lo, hi = np.maximum(lo - pad, region[:, 0]), np.minimum(hi + pad, region[:, 1])
    return np.stack([lo, np.maximum(hi, lo + 1e-3)], axis=1).round(4).tolist()


def _plane_keys(iterations):
    """Every candidate plane's key, in plane order (index, then ccw before cw)."""
    keys = {f"{it['plane']['index']}{it['plane']['direction']}" for it in iterations}
    for it in iterations:
        keys.update(it.get("uncertainties", {}))

    def order(key):
        m = re.fullmatch(r"(\d+)(" + "|".join(map(re.escape, WRAP_DIRECTIONS)) + ")", key)
        return (int(m.group(1)), WRAP_DIRECTIONS.index(m.group(2))) if m else (10**9, key)

    return sorted(keys, key=order)


def _iteration(it, mesh, plane, arm, total, threshold):
    """The page's record of one iteration."""
    h = it["hyperparameters"]
    key = f"{it['plane']['index']}{it['plane']['direction']}"
    chosen = (it.get("chosen") or {}).get("plane")
    u = {k: (None if v is None else round(float(v), 5))
         for k, v in it.get("uncertainties", {}).items()}
    p = it["points"]
    fit = ("no fit (no contact yet)" if h["sigma_f"] is None else
           f"sigma_f {h['sigma_f']:.3f}, l {h['length_scale'] * 1e3:.1f} mm, sigma_n "
           f"{h['sigma_n']:.3f}")
    info = (f"{fit}; {sum(p.values())} points ({p['contact']} contacts, "
            f"{p['arm']} arm); fit {it['fit_time_s']:.2f} s, wrap {it['wrap_time_ms']:.0f} ms"
            + (f"; continue: {it['continue_reason']}" if it.get("continue_reason") else ""))
    return {"number": it["iteration"], "label": f"wrap {it['iteration']}/{total}: plane {key} "
            f"({it['why']}, {it['status']})",
            "info": info, "mesh": None if mesh is None else _mesh(*mesh),
            "plane": None if plane is None else _polygon_mesh(plane),
            "arm": [[_ints(a[:, i], UNIT) for i in range(3)] for a in arm], "u": u,
            "chosen": chosen, "stop_level": (None if h["sigma_f"] is None
                                            else round(threshold * h["sigma_f"], 5)),
            "chart_title": f"u per plane after wrap {it['iteration']}"
                           + (f" (next: {chosen})" if chosen else "")}


def _wraps(session):
    """Wraps of the session: the last iteration's number (recorded data: one iteration)."""
    its = session["iterations"]
    return its[-1]["iteration"] if its else 0


def _summary(run):
    """(label, value) rows of the session's numbers."""
    s, its = run.session, run.session["iterations"]
    st = s.get("settings", {})
    chosen = (its[-1].get("chosen") or {}).get("plane") if its else None
    stop = s.get("stop_reason") or (f"none: wrap {chosen} next" if chosen else "none")
    rows = [("object", f"{s.get('object', {}).get('name', '?')} "
                       f"({s.get('object', {}).get('source', '?')})"),
            ("wraps", _wraps(s)), ("stop reason", stop)]
    if its and its[-1].get("continue_reason"):
        rows.append(("not known because", its[-1]["continue_reason"]))
    if s.get("unsupported_share") is not None:  # the low-confidence flag's measure
        from ..session.support import UNSUPPORTED_SHARE

        rows.append(("surface far from every contact", f"{100 * s['unsupported_share']:.1f} % "
                     f"(low confidence above {100 * UNSUPPORTED_SHARE:g} %)"))
    if s.get("low_confidence"):
        rows.append(("low confidence", s["low_confidence"]))
    rows += [("strategy", st.get("strategy", "-")), ("seed", st.get("seed", "-")),
             ("prior / stop rule", f"{st.get('prior', '-')} / {st.get('stop', '-')}"),
             ("threshold", st.get("threshold", "-")),
             ("region (m)", " x ".join(f"[{a:g}, {b:g}]" for a, b in st.get("region", [])))]
    if its:
        h, p = its[-1]["hyperparameters"], its[-1]["points"]
        rows += [("final sigma_f / l / sigma_n", f"{h['sigma_f']:.3f} / "
                  f"{h['length_scale'] * 1e3:.1f} mm / {h['sigma_n']:.3f}"),
                 ("points", ", ".join(f"{v} {k}" for k, v in p.items())),
                 ("wrap time (total)", f"{sum(i['wrap_time_ms'] for i in its) / 1e3:.2f} s"),
                 ("fit time (total)", f"{sum(i['fit_time_s'] for i in its):.2f} s"),
                 ("query time (total)", f"{sum(i['query_time_s'] for i in its):.2f} s")]
    if s.get("error"):
        rows.append(("error", s["error"]))
    return rows + _metric_rows(run.metrics)


def _metric_rows(m):
    if not m:
        return [("metrics", "no ground truth scored (posecom evaluate RUN_DIR, then "
                            "posecom report RUN_DIR)")]
    rows = [("Chamfer", f"{m['chamfer_mm']:.2f} mm"),
            ("F-score @2/5/10 mm", f"{m['f2']:.3f} / {m['f5']:.3f} / {m['f10']:.3f}")]
    if "iou" not in m:
        return rows + [("metrics", f"quick: {m['samples']} samples per surface; posecom "
                                   f"evaluate RUN_DIR adds IoU, the reachable part, Table 2")]
    return rows + [("IoU", f"{m['iou']:.3f}"),
                   ("reachable F-score @5 mm", f"{m['reach_f5']:.3f}"),
                   ("wrap-configuration distance", f"{m['wrap_distance']:.3f}")]


def run_payload(run):
    """The page's JSON data of a :class:`~posecom.report.run_data.RunData`."""
    from ..io.session import STD_SCALE

    s = run.session
    region = np.asarray(s["settings"]["region"], float)
    its = s["iterations"]
    threshold = float(s["settings"].get("threshold", 0.15))
    bounds = _bounds(run, region)
    planes = [plane_polygon(point, normal, bounds) for point, normal in run.planes]
    points = {k: {"x": _ints(X[:, 0], UNIT), "y": _ints(X[:, 1], UNIT),
                  "z": _ints(X[:, 2], UNIT), "wrap": w.astype(np.int64).tolist()}
              for k, (X, w) in run.points.items() if k in POINT_KINDS}
    return {"unit": UNIT, "std_unit": STD_UNIT, "vmax": STD_SCALE, "frame_ms": FRAME_MS,
            "colorscale": std_colorscale(), "bounds": bounds,
            "points": points, "point_styles": POINT_STYLES,
            "truth": None if run.truth is None else _mesh(*run.truth),
            "plane_keys": _plane_keys(its),
            "iterations": [_iteration(it, m, p, a, _wraps(s), threshold)
                           for it, m, p, a in zip(its, run.meshes, planes, run.arms,
                                                  strict=True)]}


def _body(run, title):
    notes = run.notes + ["layers: click a legend entry to switch it; drag to turn, scroll to "
                         "zoom; the URL hash selects a view (#iteration=3&hide=truth)"]
    return (f"<header><h1>{html.escape(title)}</h1><div id=\"controls\">"
            f"<button id=\"play\">play</button><input id=\"iteration\" type=\"range\" "
            f"min=\"1\" max=\"1\" step=\"1\" value=\"1\"><span id=\"iteration-label\"></span>"
            f"</div></header><main><div id=\"scene\"></div><div id=\"side\">"
            f"<div id=\"uchart\"></div><div id=\"iteration-info\" class=\"note\"></div>"
            f"{table(_summary(run))}</div></main><section class=\"note\">"
            + "<br>".join(html.escape(n) for n in notes) + "</section>")


def write_run_report(run_dir, path=None, step=None):
    """Write ``report.html`` of a run folder.

    Parameters
    ----------
    run_dir : str or Path
        A ``posecom run`` / ``posecom estimate`` folder.
    path : str or Path, optional
        Output file; default ``run_dir/report.html``.
    step : callable, optional
        ``step(text)`` before each slow part (progress display).

    Returns
    -------
    path : Path
    size : int
        Bytes written; a page over :data:`MAX_REPORT_BYTES` says so in its notes.
    """
    path = check_page_path(Path(run_dir) / "report.html" if path is None else path)
    run = load_run(run_dir, step)  # the path checked first: a refusal before the slow part
    name = run.session.get("object", {}).get("name", "run")
    title = f"posecom: {name}, {_wraps(run.session)} wraps"
    if step:
        step("page")
    text = render(title, _body(run, title), run_payload(run), asset("viewer.js"))
    if len(text.encode("utf-8")) > MAX_REPORT_BYTES:
        run.notes.append(f"this page is over its {MAX_REPORT_BYTES // 2**20} MB budget")
        text = render(title, _body(run, title), run_payload(run), asset("viewer.js"))
    return path, write_page(path, text)
