"""Contact normals as gradient observations of the GPIS, against the points at +-d.

Run ``python benchmarks/bench_normals.py`` (``--objects`` for other members, ``--cache DIR``
to keep the sessions' wraps and reuse them, ``--refit`` for the refitted variants, ``--g-scale
0.5 1 2`` for other gradient scales, ``--check`` for the derivative GP's self-checks only).

Per object, one default session (seed 0, the ``default`` robot, :class:`SessionSettings`
defaults: what :func:`posecom.evaluation.generality.score_object` runs; the built-in vase and
bunny from :func:`posecom.scene.builtin_object`, the others from
:func:`posecom.scene.testset_object`).
On its final wraps, every variant below has the same region, 4 mm grid, fitted hull prior
(the default model's), isosurface (supported by the contacts, closed on the table) and scores
(F-score at 5 mm and Chamfer distance against the true mesh's outer surface, 5000 samples).
The variants other than the default are exact GPs (``benchmarks/_derivative_gp.py``) at the
default fit's hyperparameters (sigma_f, l, sigma_n):

- **default**: :func:`posecom.session.explore.assess` on all the wraps, the session's final cold fit
  (its T: contacts y = 0, arm points and the points at +d n, +1, and at -d n, -1);
- **no_below**: T without the points at -d n (``SessionSettings(below_points=False)``);
- **instead**: contacts, arm points and gradient rows grad f = g n at each contact of T, no
  +-d points;
- **beside**: all of T and the gradient rows;
- **no_below_grad**: T without the -d points, and the gradient rows;
- with ``--refit``, **instead_refit** and **beside_refit**: the same rows, (sigma_f, l,
  sigma_n) maximising the derivative model's LML on at most FIT_ROWS rows (L-BFGS-B from the
  default's values, within the session's bounds), then all rows factorised once.

The gradient rows: T's contacts are thinned to 1 mm voxels (their centroids); the wraps'
normals are averaged per voxel the same way and renormalised. g = 1/d (``--g-scale`` s:
g = s/d): the +-1 labels at +-d along n are a step of slope 1/d, and so is the hull prior
clip(s/d, -1, 1) at its surface, so at s = 1 the gradient rows say what the +-d rows say, to
first order. Their noise std is sigma_n g: the value noise over the distance 1/g. At s != 1 the
gradient variants are named with ``@s``.

Prints one Markdown table: object x variant -> F5 / Chamfer (mm) (rows m), then the median,
mean and worst F5 per variant. Progress and times go to stderr. Deterministic: the same
numbers on every run of one code revision (the sessions too); the times vary with the
machine's load. A cache written by another revision of posecom is reused as it is: clear it
after a change to the session.
"""

import argparse
import dataclasses
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _derivative_gp as dgp  # noqa: E402 (benchmarks/ is not a package)

OBJECTS = ("mug", "pb_rand_827", "pb_rand_142", "ellipsoid", "l_block", "cone", "vase", "bunny")
SAMPLES = 5000  # surface samples of the truth and the estimate, as score_object's
BASE_VARIANTS = ("default", "no_below", "instead", "beside", "no_below_grad")
REFIT_VARIANTS = ("instead_refit", "beside_refit")
GRADIENT_VARIANTS = ("instead", "beside", "no_below_grad", *REFIT_VARIANTS)


def get_object(name):
    """The built-in object ``name``, else the generality-set member ``name``."""
    from posecom.scene import BUILTIN_OBJECTS, builtin_object, testset_object

    return builtin_object(name) if name in BUILTIN_OBJECTS else testset_object(name)


def session_record(name, cache=None):
    """One default session (seed 0) on ``name``: its wraps and scores, from ``cache`` if there.

    Returns
    -------
    dict
        ``observations`` (list of WrapObservation), ``settings`` (SessionSettings.to_dict()),
        ``wraps``, ``stop_reason``, ``session_time_s`` (s), ``session_f5``,
        ``session_chamfer_mm`` (mm).
    """
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.session.settings import SessionSettings
    from posecom.simulator.session import simulated_session

    path = None if cache is None else Path(cache) / f"{name}.pkl"
    if path is not None and path.exists():
        return pickle.loads(path.read_bytes())
    obj, spec, settings = get_object(name), get_preset("default"), SessionSettings(seed=0)
    start = time.perf_counter()
    session, _ = simulated_session(obj, spec, settings)
    elapsed = time.perf_counter() - start
    scores = surface_scores(session.isosurfaces_[-1], GroundTruth.of(obj, spec, SAMPLES))
    record = {"name": name, "observations": list(session.observations),
              "settings": settings.to_dict(), "wraps": len(session.iterations),
              "stop_reason": session.stop_reason_, "session_time_s": elapsed,
              "session_f5": float(scores["f5"]),
              "session_chamfer_mm": float(scores["chamfer_mm"])}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(record))
    return record


def contact_normals(observations, contacts, voxel):
    """The unit normal at each of T's contact rows: the wraps' normals averaged per voxel.

    T's contacts are the centroids of the wraps' contacts per voxel of side ``voxel`` (m)
    (:func:`posecom.gpis.data.thin`); the same grouping of the normals, renormalised, gives
    one normal per row, matched to ``contacts`` (k, 3) by position. Raises if a row of
    ``contacts`` is not such a centroid (the thinning rule changed).
    """
    from scipy.spatial import cKDTree

    P = np.concatenate([np.asarray(o.contact_points, float).reshape(-1, 3) for o in observations])
    N = np.concatenate([np.asarray(o.contact_normals, float).reshape(-1, 3)
                        for o in observations])
    if voxel:
        _, group = np.unique(np.floor(P / voxel).astype(np.int64), axis=0, return_inverse=True)
        group = group.reshape(-1)
        count = np.bincount(group)
        P = np.column_stack([np.bincount(group, P[:, j]) for j in range(3)]) / count[:, None]
        N = np.column_stack([np.bincount(group, N[:, j]) for j in range(3)])
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    distance, index = cKDTree(P).query(contacts)
    if len(P) != len(contacts) or distance.max() > 1e-12:
        raise RuntimeError("T's contacts are not the wraps' contacts thinned per voxel")
    return N[index]


def variant_rows(T, T_nb, normals, g):
    """(Xv, yv, Xg, Gg) of each fixed-hyperparameter variant but the default, at scale g."""
    values = np.isin(T.kind, ("contact", "arm", "region"))
    contacts = T.X[T.kind == "contact"]
    G = g * normals
    return {"no_below": (T_nb.X, T_nb.y, None, None),
            "instead": (T.X[values], T.y[values], contacts, G),
            "beside": (T.X, T.y, contacts, G),
            "no_below_grad": (T_nb.X, T_nb.y, contacts, G)}


def score_model(model, settings, support, truth):
    """F5, Chamfer (mm) and the isosurface's seconds of an estimator on the session's grid."""
    from posecom.evaluation.evaluate import surface_scores
    from posecom.gpis.surface import extract_isosurface

    start = time.perf_counter()
    iso = extract_isosurface(model, np.array(settings.region), settings.grid_step,
                             support=support, vertex_std=False, closed_floor=settings.table)
    elapsed = time.perf_counter() - start
    scores = surface_scores(iso, truth)
    return {"f5": float(scores["f5"]), "chamfer_mm": float(scores["chamfer_mm"]),
            "iso_s": elapsed}


def fit_variant(rows, hyper, prior, settings, g, refit):
    """The derivative GP of one variant at ``hyper`` (or refitted), with its fit seconds."""
    from threadpoolctl import threadpool_limits

    from posecom.session.settings import FIT_ROWS

    info = {}
    with threadpool_limits(limits=1, user_api="blas"):  # as the GPIS fit: small LAPACK calls
        start = time.perf_counter()
        if refit:
            hyper, info = dgp.refit_hyperparameters(rows, prior, hyper, settings.bounds, g,
                                                    FIT_ROWS)
        model = dgp.DerivativeGP(*hyper, hyper[2] * g, prior).fit(*rows)
        info.update(fit_s=time.perf_counter() - start, hyper=hyper, m=model.m_)
    return model, info


def compare_object(name, cache=None, refit=False, g_scales=(1.0,), echo=None):
    """Every variant on the final wraps of ``name``'s session: {variant: scores}.

    Returns
    -------
    dict
        ``object``, ``wraps``, ``contacts``, ``session_f5`` and ``variants``: per name a
        dict of ``f5``, ``chamfer_mm`` (mm), ``m`` (rows), ``fit_s``, ``iso_s`` (s).
    """
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.session.explore import assess, session_training_set
    from posecom.session.settings import SessionSettings

    rec = session_record(name, cache)
    settings = SessionSettings.from_dict(rec["settings"])
    obs, d = rec["observations"], settings.offset
    truth = GroundTruth.of(get_object(name), get_preset("default"), SAMPLES)
    a = assess(obs, [], settings, vertex_std=False)
    T, model = a.training_set, a.model
    scores = surface_scores(a.isosurface, truth)
    out = {"default": {"f5": float(scores["f5"]), "chamfer_mm": float(scores["chamfer_mm"]),
                       "m": len(T), "fit_s": a.fit_time_s, "iso_s": a.query_time_s,
                       "model": type(model).__name__}}
    T_nb = session_training_set(obs, dataclasses.replace(settings, below_points=False))
    if len(T_nb) != np.count_nonzero(T.kind != "below"):
        raise RuntimeError("below_points=False is not T without its 'below' rows")
    support = T.X[T.kind == "contact"]
    normals = contact_normals(obs, support, settings.thin)
    hyper = (model.sigma_f_, model.length_scale_, model.sigma_n_)
    for s in g_scales:
        rows = variant_rows(T, T_nb, normals, s / d)
        if refit:
            rows.update(instead_refit=rows["instead"], beside_refit=rows["beside"])
        for key, r in rows.items():
            if key == "no_below" and s != g_scales[0]:
                continue  # no gradient rows: the same at every scale
            gp, info = fit_variant(r, hyper, model.prior_, settings, s / d, key.endswith("_refit"))
            label = key if s == 1.0 or key == "no_below" else f"{key}@{s:g}"
            out[label] = {**score_model(gp, settings, support, truth), **info}
            if echo:
                echo(f"  {name} {label}: F5 {out[label]['f5']:.3f} CD "
                     f"{out[label]['chamfer_mm']:.2f} mm, m {info['m']}, fit "
                     f"{info['fit_s']:.1f} s, isosurface {out[label]['iso_s']:.1f} s")
    return {"object": name, "wraps": rec["wraps"], "contacts": len(support),
            "session_f5": rec["session_f5"], "variants": out}


def variant_order(refit, g_scales):
    """Column order: the default, no_below, then the gradient variants per scale."""
    keys = ["default", "no_below"]
    for s in g_scales:
        for key in (*BASE_VARIANTS[2:], *(REFIT_VARIANTS if refit else ())):
            keys.append(key if s == 1.0 else f"{key}@{s:g}")
    return keys


def markdown_table(results, keys):
    """The table: one row per object, F5 / Chamfer mm (m) per variant; median, mean, worst."""
    lines = ["| object | wraps | contacts | " + " | ".join(keys) + " |",
             "|---|---:|---:|" + "---|" * len(keys)]
    for r in results:
        v = r["variants"]
        cells = [f"{v[k]['f5']:.3f} / {v[k]['chamfer_mm']:.2f} ({v[k]['m']})" for k in keys]
        lines.append(f"| {r['object']} | {r['wraps']} | {r['contacts']} | "
                     + " | ".join(cells) + " |")
    f5 = {k: np.array([r["variants"][k]["f5"] for r in results]) for k in keys}
    names = [r["object"] for r in results]
    lines.append("| **median F5** | | | " + " | ".join(f"{np.median(f5[k]):.3f}" for k in keys)
                 + " |")
    lines.append("| **mean F5** | | | " + " | ".join(f"{f5[k].mean():.3f}" for k in keys) + " |")
    lines.append("| **worst F5** | | | " + " | ".join(
        f"{f5[k].min():.3f} ({names[int(f5[k].argmin())]})" for k in keys) + " |")
    return "\n".join(lines)


def run_checks(echo):
    """The derivative GP's self-checks; True if all pass."""
    from posecom.gpis.prior import HullMean, SphereMean, ZeroMean

    checks = [("mean gradient = finite differences (zero prior)",
               lambda: dgp.check_mean_gradient(prior=ZeroMean())),
              ("mean gradient = finite differences (sphere prior)",
               lambda: dgp.check_mean_gradient(prior=SphereMean())),
              ("mean gradient = finite differences (hull prior)",
               lambda: dgp.check_mean_gradient(prior=HullMean(table=0.0))),
              ("no gradient rows = GPIS.predict (mean, std, grid, LML) to 1e-8",
               dgp.check_equals_gpis),
              ("predict_grid = predict with gradient rows to 1e-10",
               dgp.check_grid_equals_predict)]
    ok = True
    for title, check in checks:
        try:
            echo(f"ok    {title}: largest difference {check():.2e}")
        except AssertionError as err:
            ok = False
            echo(f"FAIL  {title}: {err}")
    return ok


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS))
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder of the sessions' wraps (NAME.pkl): written, then reused")
    parser.add_argument("--refit", action="store_true",
                        help="also instead_refit and beside_refit")
    parser.add_argument("--check", action="store_true",
                        help="run the derivative GP's self-checks and exit")
    parser.add_argument("--g-scale", type=float, nargs="+", default=[1.0],
                        help="scales s of the gradient rows, g = s / d (default 1)")
    args = parser.parse_args(argv)
    if args.check:
        return 0 if run_checks(print) else 1
    g_scales = tuple(args.g_scale)

    def echo(text):
        print(text, file=sys.stderr, flush=True)

    results, start = [], time.perf_counter()
    for name in args.objects:
        t0 = time.perf_counter()
        results.append(compare_object(name, args.cache, args.refit, g_scales, echo))
        echo(f"{name}: {time.perf_counter() - t0:.0f} s (session F5 "
             f"{results[-1]['session_f5']:.3f})")
    print(markdown_table(results, variant_order(args.refit, g_scales)))
    echo(f"total {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
