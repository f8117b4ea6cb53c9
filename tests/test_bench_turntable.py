"""benchmarks/bench_turntable.py's summary: a session the turntable refused is counted apart,
not scored as F5 0 (the module is loaded from its file: ``benchmarks/`` is not a package)."""

from benchmark_module import load_benchmark


def _bench():
    return load_benchmark("bench_turntable")


def _row(f5, stop="max wraps", wraps=32, time_s=10.0):
    return {"f5": f5, "stop": stop, "wraps": wraps, "time_s": time_s}


def test_the_summary_leaves_the_refused_out_of_the_median_and_minimum():
    summary = _bench()._summary
    rows = [_row(0.9), _row(0.8, wraps=30, time_s=20.0), _row(1.0),
            _row(0.0, stop="error: does not fit the query region", wraps=0, time_s=0.1)]
    assert summary(rows) == ("3 sessions: median F5 0.900, minimum 0.800; median wraps 32.0, "
                             "median time 10.0 s, total 40 s; 1 refused")
    assert summary(rows[:3]).endswith("total 40 s")
    assert summary(rows[3:]) == "no session ran; 1 refused"
