"""benchmarks/bench_plane_gap.py: its table's line on one object (the wraps the same)."""

from benchmark_module import load_benchmark


def test_the_table_says_the_wraps_are_the_same(capsys, monkeypatch):
    bench = load_benchmark("bench_plane_gap")
    monkeypatch.setattr("sys.argv", ["bench_plane_gap.py", "--objects", "apple", "--repeats",
                                     "1"])
    bench.main()
    row = capsys.readouterr().out.strip().splitlines()[-1].split("|")
    assert row[1].strip() == "apple" and row[2].strip() == "12" and row[6].strip() == "yes"
