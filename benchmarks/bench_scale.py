"""Scale: the local-expert and sparse GPIS against the exact one, m = 1 k to 100 k training points.

Run ``python benchmarks/bench_scale.py`` (``--m 1000,4000`` for fewer sizes, ``--exact-max``
for the largest m the exact GPIS is run on, 10 000 by default, ``--models local,sparse`` the
approximate models, one row each). One row per m and model:

- the training set: a built-in object scaled by k = sqrt(m / m_1) (a larger object, the same
  skin), wrapped on plane sections every 2 cm in three families, contacts every 2 mm along
  each section with the mesh's normal (an ideal wrap: every section point touches), then the
  session's T rules (:func:`posecom.gpis.data.training_set`: +-d points, consistent offsets,
  the table, 1 mm thinning). The region is the contacts' box grown by 2 cm (from the data, not
  the mesh);
- **the model** (``local``: :class:`posecom.gpis.local.LocalGPIS`, ``sparse``:
  :class:`posecom.gpis.sparse.SparseGPIS`): cold fit (hyperparameters on a subsample, then the
  experts or the inducing points), incremental update (the fit on T without its last wrap, then
  the last wrap added), the queries of a steering step (the mean on the grid and the
  isosurface; the std on every wrapping plane's cut), "update + query" their sum (the goal's
  figure), the std on every isosurface vertex (the final estimate's colours), peak memory of
  the process (``ru_maxrss``; each model runs in a fresh process);
- **exact** (m <= ``--exact-max``): the same cold fit and queries (all three) with the exact
  GPIS, and the accuracy of the model against it on the same T: the largest and the
  99th-percentile |mean difference| at the exact isosurface's vertices, F-score@5 mm of each
  against the true mesh, and the F-score@5 mm of the model's estimate against the exact one.

Prints a Markdown table (docs/scale.md); times are medians over ``--repeats``.
"""

import argparse
import concurrent.futures
import multiprocessing
import resource
import statistics
import time

import numpy as np

OBJECT = "bottle"
PLANE_SPACING = 0.02  # m between parallel wrapping planes
CONTACT_SPACING = 0.002  # m between contacts along a section (the default skin's taxels)
GRID_STEP = 0.004
GOALS = "m = 20 k: update + query <= 10 s; m = 100 k: <= 60 s and <= 4 GB"


def section_wraps(mesh, spacing=PLANE_SPACING, along=CONTACT_SPACING):
    """WrapObservations of ideal wraps on the mesh's plane sections (x, y and z families)."""
    import igl

    from posecom.gpis.data import WrapObservation

    lo, hi = mesh.bounds
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    wraps = []
    for axis in (2, 0, 1):
        normal = np.eye(3)[axis]
        for c in np.arange(lo[axis] + spacing / 2, hi[axis], spacing):
            origin = mesh.centroid.copy()
            origin[axis] = c
            section = mesh.section(plane_origin=origin, plane_normal=normal)
            if section is None:
                continue
            points = []
            for line in section.discrete:
                s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]
                q = np.arange(0.0, s[-1], along)
                points.append(np.column_stack([np.interp(q, s, line[:, k]) for k in range(3)]))
            points = np.concatenate(points)
            _, face, closest = igl.point_mesh_squared_distance(points, v, f)
            wraps.append(WrapObservation(len(wraps), "ccw", origin, normal, closest,
                                         mesh.face_normals[face], np.zeros((0, 3)), True))
    return wraps


def scaled_object(k):
    """The bench object scaled by ``k`` about its foot (it still stands on the table)."""
    from posecom.scene.objects import builtin_object

    mesh = builtin_object(OBJECT).mesh.copy()
    foot = mesh.bounds[0].copy()
    foot[:2] = mesh.centroid[:2]
    mesh.apply_translation(-foot)
    mesh.apply_scale(k)
    mesh.apply_translation(foot)
    return mesh


def problem(m):
    """(mesh, wraps, settings) of about m rows of T (module docstring)."""
    from posecom.session.explore import session_training_set
    from posecom.session.settings import SessionSettings

    base = len(session_training_set(section_wraps(scaled_object(1.0)), SessionSettings()))
    k = float(np.sqrt(m / base))
    mesh = scaled_object(k)
    wraps = section_wraps(mesh)
    X = np.concatenate([w.contact_points for w in wraps])
    region = np.column_stack([X.min(0) - 0.02, X.max(0) + 0.02])
    region[2, 0] = 0.0
    return mesh, wraps, SessionSettings(region=region.tolist())


def run_model(m, model_name, repeats, probe=None):
    """Fit, update and query one model on the problem of size m (in a fresh process); its mean
    at the ``probe`` points (the exact isosurface's vertices) if given."""
    import dataclasses

    from posecom.budget import check_training_points
    from posecom.errors import ResourceError
    from posecom.session.explore import assess, session_training_set

    mesh, wraps, s = problem(m)
    s = dataclasses.replace(s, gpis=model_name)
    planes = _planes(wraps)
    T = session_training_set(wraps, s)
    try:  # what posecom run and posecom estimate would refuse, the bench does not run either
        if model_name != "exact":  # (the exact GPIS is the reference, run up to --exact-max)
            check_training_points(len(T), "(the bench)", model=model_name)
    except ResourceError as err:
        return {"m": len(T), "refused": str(err)}
    fits, updates, queries, reuse = [], [], [], None  # queries: (grid, cuts, vertices) s
    for _ in range(repeats):
        a = assess(wraps, [], s, vertex_std=False)
        fits.append(a.fit_time_s)
        seconds, iso = _query(a, T, planes, s)
        queries.append(seconds)
        if model_name != "exact":
            before = assess(wraps[:-1], [], s, vertex_std=False).model
            updated = assess(wraps, [], s, previous=before, vertex_std=False)
            updates.append(updated.fit_time_s)
            u = updated.model
            reuse = ((u.n_reused_, u.n_extended_, u.n_factorised_) if model_name == "local"
                     else None)
    out = {"m": len(T), "fit": statistics.median(fits),
           "query": [statistics.median(q) for q in zip(*queries, strict=True)],
           "update": statistics.median(updates) if updates else None,
           "vertices": iso.vertices, "faces": iso.faces, "f5": _f5(iso, mesh),
           # the exact model's mean at its own vertices is not 0 (marching cubes interpolates)
           "mean_at_probe": a.model.predict(iso.vertices if probe is None else probe)}
    if model_name == "local":
        out.update(structure=f"{len(a.model.experts_)} / "
                   f"{max(len(e.X) for e in a.model.experts_.values())} / "
                   f"{a.model.voxel_ * 1e3:.2g}", reuse="{} / {} / {}".format(*reuse))
    elif model_name == "sparse":
        out.update(structure=f"M = {a.model.n_inducing_:,}, {a.model.spacing_ * 1e3:.3g} mm, "
                   f"l = {a.model.length_scale_ * 1e3:.3g} mm", reuse="—")
    out["rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


def _planes(wraps):
    return [(w.plane_point, w.plane_normal) for w in wraps]


def _query(a, T, planes, s):
    """Seconds of the queries of one assessment: (grid mean + isosurface, std on the plane
    cuts, std on every isosurface vertex), and the isosurface."""
    from posecom.gpis.surface import extract_isosurface, plane_uncertainties, vertex_std

    t0 = time.perf_counter()
    iso = extract_isosurface(a.model, np.array(s.region), GRID_STEP,
                             support=T.X[T.kind == "contact"], vertex_std=False,
                             closed_floor=True)
    t1 = time.perf_counter()
    plane_uncertainties(a.model, iso, planes)
    t2 = time.perf_counter()
    vertex_std(a.model, iso.vertices)
    return (t1 - t0, t2 - t1, time.perf_counter() - t2), iso


def _f5(iso, mesh):
    from posecom.evaluation.metrics import mesh_f_score

    if not len(iso.faces):
        return 0.0
    f = mesh_f_score(iso.vertices, iso.faces, np.asarray(mesh.vertices),
                     np.asarray(mesh.faces), thresholds=0.005)
    return float(f.f[0])


def in_fresh_process(fn, *args):
    """``fn(*args)`` in a new process, so its peak memory is its own."""
    ctx = multiprocessing.get_context("fork")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def rows(size, exact_max, repeats, models):
    """The table's rows for the target size ``size``: one per model of ``models``."""
    exact = in_fresh_process(run_model, size, "exact", repeats) if size <= exact_max else None
    probe = None if exact is None else exact["vertices"]
    return [row(in_fresh_process(run_model, size, name, repeats, probe), name, exact)
            for name in models]


def row(local, name, exact):
    """The cells of one model's run ``local`` (against the exact run ``exact``, or None)."""
    from posecom.evaluation.metrics import mesh_f_score

    if "refused" in local:
        return [f"{local['m']:,}", name,
                f"refused: {local['refused'].split(':', 1)[1].strip()}"] + \
            ["—"] * (len(HEADER) - 3)
    grid, cuts, vertices = local["query"]
    cells = [f"{local['m']:,}", name, f"{local['fit']:.2f}", f"{local['update']:.2f}",
             f"{grid:.2f}", f"{cuts:.2f}", f"{local['update'] + grid + cuts:.2f}",
             f"{vertices:.2f}", f"{local['rss'] / 1e9:.2f}", local["structure"],
             local["reuse"], f"{local['f5']:.3f}"]
    if exact is None:
        return cells + ["—"] * 7
    diff = np.abs(local["mean_at_probe"] - exact["mean_at_probe"])
    f = mesh_f_score(local["vertices"], local["faces"], exact["vertices"], exact["faces"],
                     thresholds=0.005)
    return cells + [f"{exact['fit']:.2f}", f"{sum(exact['query']):.2f}",
                    f"{exact['rss'] / 1e9:.2f}",
                    f"{exact['f5']:.3f}", f"{local['f5'] - exact['f5']:+.3f}",
                    f"{diff.max():.3f} / {np.percentile(diff, 99):.4f}", f"{f.f[0]:.3f}"]


HEADER = ["m (T rows)", "model", "fit s", "update s", "grid + isosurface s", "cut std s",
          "update + query s", "vertex std s", "peak GB",
          "experts / largest / voxel mm (local); inducing points (sparse)",
          "reused / extended / new",
          "F5", "exact fit s", "exact query s", "exact peak GB", "exact F5",
          "F5 model - exact", "|mean diff| max / p99", "F5 model vs exact"]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", default="1000,4000,10000,20000,50000,100000",
                        help="Comma-separated target sizes of T.")
    parser.add_argument("--exact-max", type=int, default=10000,
                        help="Largest target m the exact GPIS is run on.")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--models", default="local,sparse",
                        help="Comma-separated approximate models to run (local, sparse).")
    args = parser.parse_args(argv)
    sizes = [int(v) for v in args.m.split(",") if v]
    print(f"# {OBJECT} scaled, sections every {PLANE_SPACING * 100:g} cm, contacts every "
          f"{CONTACT_SPACING * 1e3:g} mm; goals: {GOALS}")
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    models = [v for v in args.models.split(",") if v]
    for size in sizes:
        for cells in rows(size, args.exact_max, args.repeats, models):
            print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
