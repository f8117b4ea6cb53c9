"""benchmarks/bench_precision.py: its table's line, on a training set small enough for CI.

``benchmarks/`` is not a package: the module is loaded from its file.
"""

import numpy as np

from benchmark_module import load_benchmark as _load


def test_a_line_reports_the_precision_the_fit_ended_in():
    """A well-conditioned T (sigma_n 0.1 against sigma_f 0.5) stays single and is within 1e-5
    of double; the synthetic T at sigma_n's floor falls back to double, off by nothing."""
    bench = _load("bench_precision")
    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 0.1, (400, 3))
    y = rng.choice([-1.0, 0.0, 1.0], 400)  # the queries lie near the y = 0 rows
    line = bench.row(X, y, np.log([0.5, 0.01, 0.1]), n=100, repeats=1).split()
    assert line[0] == "400" and line[-1] == "single"
    assert 0 < float(line[-3]) < 1e-5 and float(line[-2]) < 1e-5
    line = bench.row(*bench.synthetic_set(600), n=100, repeats=1).split()
    assert line[-1] == "double" and float(line[-3]) == float(line[-2]) == 0.0
