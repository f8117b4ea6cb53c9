"""Benchmark the factor of all of T in single precision against double (the steering fits).

Run ``python benchmarks/bench_precision.py``. The training set is a session's: the final T
of the default session on a member of the generality set (``--object``, the duck by default;
its residuals from the session's prior mean, and the final fit's hyperparameters), its first
m rows for each m; or, with ``--synthetic``, that of ``bench_gpis.py`` (contacts on an
ellipsoid, +-d points, arm points; hyperparameters fitted on 1,200 rows with the zero prior).
All of T is factorised at those hyperparameters in double and in single precision
(``GPIS(precision=...)``, ``optimize=False``) and the std is predicted at n points near the
surface, as the plane cuts are. Prints the median times over the repeats, their ratio
(double / single, measured in the same run), the largest differences of the mean and the std
from double's, and the precision the fit ended in (single falls back to double where its
residual check fails).
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_gpis import blas_threads, make_training_set  # noqa: E402
from posecom.gpis.model import GPIS  # noqa: E402


def query_points(X, y, n, seed=1):
    """n points within 2 mm of the surface points (y = 0) of the training set."""
    rng = np.random.default_rng(seed)
    surface = X[y == 0]
    return surface[rng.integers(0, len(surface), n)] + rng.normal(0.0, 0.002, (n, 3))


def session_set(name):
    """(X, residual y, theta) of the final fit of the default session on member ``name``."""
    from posecom.robot import get_preset
    from posecom.scene.testset import testset_object
    from posecom.session.explore import SessionSettings
    from posecom.simulator.session import simulated_session

    print(f"running the default session on {name} for its T ...", flush=True)
    session, _ = simulated_session(testset_object(name), get_preset("default"),
                                   SessionSettings())
    g = session.model_
    return g.X_train_, g.y_train_ - g.prior_(g.X_train_), g.theta_


def synthetic_set(m):
    """(X, y, theta) of bench_gpis.py's training set, theta fitted on 1,200 of its rows."""
    X, y = make_training_set(m)
    return X, y, GPIS(fit_subsample=1200).fit(X, y).theta_


def timed(precision, X, y, theta, Q):
    """(fit s, predict-with-std s, model, mean, std) of one factorisation at ``theta``."""
    start = time.perf_counter()
    g = GPIS(optimize=False, precision=precision).fit(X, y, warm_start=tuple(np.exp(theta)))
    fit_s = time.perf_counter() - start
    start = time.perf_counter()
    mean, std = g.predict(Q, return_std=True)
    return fit_s, time.perf_counter() - start, g, mean, std


def row(X, y, theta, n, repeats):
    """The table's line for the training set (X, y) at ``theta`` and n query points."""
    Q = query_points(X, y, n)
    times = {"double": [], "single": []}
    for _ in range(repeats):
        for precision in times:
            *t, g, mean, std = timed(precision, X, y, theta, Q)
            times[precision].append(t)
            if precision == "double":
                ref = mean, std
            else:
                single, dmean, dstd = g, np.abs(mean - ref[0]).max(), np.abs(std - ref[1]).max()
    (fd, pd), (fs, ps) = (np.median(times[p], axis=0) for p in ("double", "single"))
    sf, sn = np.exp(theta[0]), np.exp(theta[2])
    return (f"{len(X):6d} {n:6d} {sf:7.3f} {sn:7.4f} {fd:8.3f} {fs:8.3f} {fd / fs:6.2f} "
            f"{pd:8.3f} {ps:8.3f} {pd / ps:6.2f} {dmean:9.1e} {dstd:9.1e} "
            f"{'single' if single.L_.dtype == np.float32 else 'double':>9}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="pb_duck",
                        help="the generality set's member whose session gives T (pb_duck)")
    parser.add_argument("--synthetic", action="store_true",
                        help="bench_gpis.py's training set instead of a session's")
    parser.add_argument("--m", type=int, nargs="+", default=[1500, 2500, 4000],
                        help="rows of T (a session's first m rows; at most all of them)")
    parser.add_argument("--n", type=int, default=1000, help="query points (default 1000)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    source = "synthetic T, zero prior" if args.synthetic else f"the {args.object} session's T"
    with blas_threads(1):
        full = None if args.synthetic else session_set(args.object)
        print(f"{source}; median of {args.repeats}; one BLAS thread; differences from "
              f"double, units of y")
        print(f"{'m':>6} {'n':>6} {'sigma_f':>7} {'sigma_n':>7} {'fit d s':>8} "
              f"{'fit s s':>8} {'ratio':>6} {'std d s':>8} {'std s s':>8} {'ratio':>6} "
              f"{'|d mean|':>9} {'|d std|':>9} {'precision':>9}")
        for m in args.m:
            X, y, theta = synthetic_set(m) if full is None else (full[0][:m], full[1][:m],
                                                                 full[2])
            print(row(X, y, theta, args.n, args.repeats), flush=True)


if __name__ == "__main__":
    main()
