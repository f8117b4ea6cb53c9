"""Benchmark the GPIS fit and predict against scikit-learn's GaussianProcessRegressor.

Run ``python benchmarks/bench_gpis.py --m 1000 --repeats 5``. The training set imitates the
paper's T: contact points on an ellipsoid (y = 0), generated points at +-d n (y = +1 / -1,
d = 5 mm) and arm points on a surrounding shell (y = +1). Prints median wall times over the
repeats, the process CPU time (above the wall time when BLAS uses several threads), the log
marginal likelihood each fit reached and its LML evaluations (Cholesky factorisations) and
Hessians, for both of our optimizers (``newton``, the default, and ``L-BFGS-B``).
"""

import argparse
import contextlib
import importlib.util
import time
import warnings

import numpy as np

from posecom.gpis.model import DEFAULT_BOUNDS, GPIS

CENTRE = np.array([0.05, 0.05, 0.04])
SEMI_AXES = np.array([0.03, 0.025, 0.02])
OFFSET = 0.005


def make_training_set(m, seed=0):
    """Return (X, y) of about ``m`` points: 3 per contact point plus ~10 % arm points."""
    rng = np.random.default_rng(seed)
    n_arm = m // 10
    n_contact = (m - n_arm) // 3
    n_arm = m - 3 * n_contact
    u = rng.normal(size=(n_contact, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    surface = CENTRE + SEMI_AXES * u
    normal = (surface - CENTRE) / SEMI_AXES**2  # gradient of the ellipsoid's implicit function
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    w = rng.normal(size=(n_arm, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    arm = CENTRE + (SEMI_AXES + 0.012) * w
    X = np.vstack([surface, surface + OFFSET * normal, surface - OFFSET * normal, arm])
    y = np.concatenate([np.zeros(n_contact), np.ones(n_contact), -np.ones(n_contact),
                        np.ones(n_arm)])
    return X, y


def sklearn_gpr(n_restarts, random_state=0):
    """A GaussianProcessRegressor with the same model, start and bounds as GPIS()."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    (f_lo, f_hi), (l_lo, l_hi), (n_lo, n_hi) = DEFAULT_BOUNDS
    g = GPIS()
    kernel = (ConstantKernel(g.sigma_f**2, (f_lo**2, f_hi**2))
              * RBF(g.length_scale, (l_lo, l_hi))
              + WhiteKernel(g.sigma_n**2, (n_lo**2, n_hi**2)))
    return GaussianProcessRegressor(kernel, alpha=0.0, n_restarts_optimizer=n_restarts,
                                    random_state=random_state)


def blas_threads(n):
    """Context limiting BLAS to ``n`` threads (threadpoolctl), or doing nothing if n is None."""
    if n is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=n, user_api="blas")


def timed(fn, repeats):
    """Return (median wall seconds, median CPU seconds of this process, last result)."""
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu)), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--m", type=int, default=1000, help="training points (default 1000)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per timing (default 5)")
    parser.add_argument("--queries", type=int, default=5000, help="predict points (default 5000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-sklearn", action="store_true", help="skip the scikit-learn fit")
    args = parser.parse_args(argv)

    X, y = make_training_set(args.m, args.seed)
    m = X.shape[0]
    rng = np.random.default_rng(args.seed + 1)
    keep = np.sort(rng.permutation(m)[: int(0.9 * m)])
    previous = GPIS().fit(X[keep], y[keep])

    rows, times = [], {}
    for optimizer in ("newton", "L-BFGS-B"):
        t_cold, c_cold, cold = timed(lambda o=optimizer: GPIS(optimizer=o).fit(X, y),
                                     args.repeats)
        rows.append((f"ours cold ({optimizer}), 1 + {cold.n_restarts} starts", t_cold, c_cold,
                     cold.log_marginal_likelihood_value_, cold.n_fev_, cold.n_hev_))
        t_warm, c_warm, warm = timed(
            lambda o=optimizer: GPIS(optimizer=o).fit(X, y, warm_start=previous), args.repeats)
        rows.append((f"ours warm ({optimizer}), from a fit on 90 % of T", t_warm, c_warm,
                     warm.log_marginal_likelihood_value_, warm.n_fev_, warm.n_hev_))
        times[optimizer] = t_cold, t_warm, cold
    t_cold, t_warm, cold = times["newton"]
    ratios = [("L-BFGS-B warm / newton warm (ours)", times["L-BFGS-B"][1] / t_warm)]
    if not args.no_sklearn:
        settings = [(None, "default BLAS threads")]
        if importlib.util.find_spec("threadpoolctl") is not None:
            settings.append((1, "1 BLAS thread"))
        for threads, label in settings:
            with warnings.catch_warnings(), blas_threads(threads):
                warnings.simplefilter("ignore")  # bound warnings of sklearn's kernels
                t_sk, c_sk, sk = timed(lambda: sklearn_gpr(cold.n_restarts).fit(X, y),
                                       args.repeats)
            rows.append((f"sklearn cold, {label}", t_sk, c_sk, sk.log_marginal_likelihood_value_,
                         None, None))
            ratios.append((f"sklearn cold ({label}) / ours cold (newton)", t_sk / t_cold))
            ratios.append((f"sklearn cold ({label}) / ours warm (newton)", t_sk / t_warm))

    queries = rng.uniform(CENTRE - 0.05, CENTRE + 0.05, size=(args.queries, 3))
    t_pred, c_pred, _ = timed(lambda: cold.predict(queries, return_std=True), args.repeats)

    w = 66  # width of the first column
    print(f"GPIS benchmark: m = {m} training points, median of {args.repeats} repeats "
          f"(ours fits on 1 BLAS thread, predict on the default)")
    print(f"{'case':<{w}} {'wall (s)':>9} {'CPU (s)':>9} {'LML':>12} {'LML evals':>10} "
          f"{'Hessians':>9}")
    for name, t, c, lml, nfev, nhev in rows:
        evals = "" if nfev is None else str(nfev)
        hess = "" if nhev is None else str(nhev)
        print(f"{name:<{w}} {t:>9.3f} {c:>9.3f} {lml:>12.4f} {evals:>10} {hess:>9}")
    print(f"{f'predict(return_std=True), {args.queries} pts':<{w}} {t_pred:>9.3f} {c_pred:>9.3f}")
    for name, ratio in ratios:
        print(f"{'ratio ' + name:<{w}} {ratio:>9.2f}")
    print(f"fitted (ours cold, newton): sigma_f = {cold.sigma_f_:.4g}, "
          f"l = {cold.length_scale_:.4g} m, sigma_n = {cold.sigma_n_:.4g}")


if __name__ == "__main__":
    main()
