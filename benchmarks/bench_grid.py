"""The GPIS mean on the isosurface grid: the separable product against the pointwise sum.

Run ``python benchmarks/bench_grid.py`` (``--m 1000,3000`` for other sizes, ``--repeats``).
One row per (model, m, grid): the training set is an ellipsoid's T (contacts and their +-d
points) with a sphere prior (so the GP carries the rest), fitted once with fixed
hyperparameters (l = 2 cm, a session's); the grids are those of a session on the workspace
region (20 x 20 x 30 cm): the steering grid (8 mm, 26 k points) and the final one (4 mm,
197 k points). Columns:

- **grid**: ``predict_grid`` (:mod:`posecom.gpis.gridsum`), the path ``extract_isosurface``
  takes;
- **cutoff**: ``predict_mean`` at 1e-4 (the path before it: pointwise, rows far from the data
  skipped);
- **pointwise**: ``predict`` on every grid point (the reference);
- the ratios in the same run, and the largest |difference| from the reference.

Times are medians over ``--repeats`` on whatever else the machine runs (a shared 2-core
machine: quote medians).
"""

import argparse
import statistics
import time

import numpy as np

HYPER = (0.5, 0.02, 0.02)
CENTRE = np.array([0.10, 0.10, 0.06])
SEMI = np.array([0.05, 0.04, 0.06])
D = 0.005


def ellipsoid_set(n, seed=0):
    """(X, y) of T (the session's rule, :func:`posecom.gpis.data.training_set`) of n contacts
    spread over an ellipsoid, as one wrap with the surface normals."""
    from posecom.gpis.data import WrapObservation, training_set

    directions = np.random.default_rng(seed).normal(size=(n, 3))
    contacts = CENTRE + SEMI * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    normals = (contacts - CENTRE) / SEMI ** 2
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    wrap = WrapObservation(0, "ccw", CENTRE, np.array([0.0, 0.0, 1.0]), contacts, normals,
                           np.zeros((0, 3)), False)
    T = training_set([wrap], offset=D)
    return T.X, T.y


def timed(func, repeats):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = func()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def row(name, model, m, step, repeats):
    from posecom.gpis.gridsum import grid_point_array
    from posecom.gpis.surface import grid_axes
    from posecom.region import WORKSPACE_REGION

    axes = grid_axes(WORKSPACE_REGION, step)
    points = grid_point_array(axes)
    shape = tuple(a.size for a in axes)
    t_grid, grid = timed(lambda: model.predict_grid(axes), repeats)
    t_cut, cut = timed(lambda: model.predict_mean(points, 1e-4).reshape(shape), repeats)
    t_ref, ref = timed(lambda: model.predict(points).reshape(shape), repeats)
    return (f"| {name} | {m} | {step * 1e3:.0f} mm ({points.shape[0] // 1000} k) | "
            f"{t_grid:.3f} | {t_cut:.2f} | {t_ref:.2f} | {t_cut / t_grid:.0f}x | "
            f"{t_ref / t_grid:.0f}x | {np.abs(grid - ref).max():.1e} | "
            f"{np.abs(cut - ref).max():.1e} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", default="1000,3000,6000", help="training rows, comma-separated")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    from posecom.gpis import GPIS, LocalGPIS

    print("| model | m | grid | grid (s) | cutoff (s) | pointwise (s) | cutoff / grid | "
          "pointwise / grid | grid error | cutoff error |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in (int(v) for v in args.m.split(",")):
        X, y = ellipsoid_set(m // 3)
        models = [("exact", GPIS(optimize=False, prior="sphere"))]
        if m >= 3000:
            models.append(("local", LocalGPIS(optimize=False, prior="sphere")))
        for name, model in models:
            model.fit(X, y, warm_start=HYPER)
            for step in (0.008, 0.004):
                print(row(name, model, len(X), step, args.repeats), flush=True)


if __name__ == "__main__":
    main()
