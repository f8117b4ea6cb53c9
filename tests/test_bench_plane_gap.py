"""benchmarks/bench_plane_gap.py: its table's line on one object (the wraps the same)."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "benchmarks"


def test_the_table_says_the_wraps_are_the_same(capsys, monkeypatch):
    spec = importlib.util.spec_from_file_location("bench_plane_gap", ROOT / "bench_plane_gap.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    monkeypatch.setattr("sys.argv", ["bench_plane_gap.py", "--objects", "apple", "--repeats",
                                     "1"])
    bench.main()
    row = capsys.readouterr().out.strip().splitlines()[-1].split("|")
    assert row[1].strip() == "apple" and row[2].strip() == "12" and row[6].strip() == "yes"
