import csv
import json

import numpy as np


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def number(text):
    return float(str(text).split(" ")[0])


def test_bench_quick_tables(run, tmp_path):
    out = tmp_path / "results"
    result = run("bench", "--quick", "--objects", "sphere", "--noise-object", "sphere",
                 "--jobs", 1, "--out", out)
    assert result.exit_code == 0, result.output
    (t1,) = read_csv(out / "table1.csv")
    assert t1["object"] == "sphere"
    # a mean and its sd in two numeric columns (no sd of one seed); "paper" after its column
    assert t1["wraps sd"] == "" and float(t1["wraps (paper)"]) == 7
    assert 50 <= number(t1["contact points mean"]) <= 600
    assert 20 <= number(t1["arm points mean"]) <= 300  # 12 wraps of 10-25 arm points
    assert 4 <= number(t1["wraps mean"]) <= 12
    assert 0 < number(t1["T_wrap ms mean"]) < 500
    (t2,) = read_csv(out / "table2.csv")
    for model in ("model 1", "model 2", "final"):
        assert 0 <= number(t2[f"{model} distance mean"]) <= 1
    rows = {r["method"]: r for r in read_csv(out / "accuracy.csv")}
    assert set(rows) == {"active", "active (no arm points)", "random", "sequential", "probe"}
    for r in rows.values():
        assert 0 <= number(r["F@5mm mean"]) <= 1 and 0 <= number(r["IoU mean"]) <= 1
        assert number(r["Chamfer mm mean"]) > 0
    assert number(rows["active"]["F@5mm mean"]) > 0.8  # the sphere is easy: the method must get it
    runs = json.loads((out / "runs.json").read_text())
    full = [r for r in runs if r["method"] == "active" and r["arm_points"] and not any(r["noise"])]
    ablation = [r for r in runs if r["method"] == "active" and not r["arm_points"]]
    assert full and ablation
    assert all(r["arm_point_count"] > 0 for r in full)
    assert all(r["arm_point_count"] == 0 for r in ablation)
    # every session's record carries its final estimate's unsupported share; the probe's none
    assert all(0.0 <= r["unsupported"] <= 1.0 for r in runs if r["method"] != "probe")
    assert all(r["unsupported"] is None for r in runs if r["method"] == "probe")
    noise = read_csv(out / "noise.csv")
    assert len(noise) == 4 and number(noise[0]["position std mm"]) == 0
    assert np.all([0 <= number(r["F@5mm mean"]) <= 1 for r in noise])
    assert (out / "accuracy.png").stat().st_size > 10_000


def test_evaluate_a_run(run, tmp_path):
    out = tmp_path / "r"
    assert run("run", "--object", "sphere", "--out", out, "--no-figures", "--region", "paper",
               "--prior", "zero", "--stop", "paper").exit_code == 0
    result = run("evaluate", out)
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["chamfer_mm"] < 2 and metrics["f5"] > 0.9 and 0.8 < metrics["iou"] <= 1
    assert 0 <= metrics["wrap_distance"] < 0.2
    assert run("evaluate", tmp_path / "nothing").exit_code == 2


def test_table_cells_have_no_exponent():
    """Point counts beside each other read alike: 1185 ± 5 and 787, not 1.18e+03 and 787."""
    from posecom.evaluation.bench import _mean_sd

    assert str(_mean_sd([1180, 1190])) == "1185 ± 5"
    assert str(_mean_sd([787])) == "787"
    assert str(_mean_sd([0.9123, 0.95])) == "0.931 ± 0.019"
    assert _mean_sd([None, float("nan")]) == "—"
    # the population sd (ddof 0), and equal values up to rounding are equal
    assert _mean_sd([10, 9, 9, 9, 7]).sd == np.std([10, 9, 9, 9, 7]) and str(
        _mean_sd([10, 9, 9, 9, 7])) == "8.8 ± 0.98"
    assert str(_mean_sd([0.967, 0.967 + 2e-16])) == "0.967 ± 0"


def test_a_csv_holds_means_and_sds_as_numbers_and_names_every_column_once(tmp_path):
    from posecom.evaluation.bench import _mean_sd, write_table

    write_table(tmp_path / "t", ["object", "wraps", "paper", "points", "paper"],
                [["a", _mean_sd([10, 9, 9, 9, 7]), 12, _mean_sd([]), 150],
                 ["b", _mean_sd([4]), 7, _mean_sd([100, 120]), 113]])
    a, b = read_csv(tmp_path / "t.csv")
    assert list(a) == ["object", "wraps mean", "wraps sd", "wraps (paper)", "points mean",
                       "points sd", "points (paper)"]
    assert float(a["wraps mean"]) == 8.8 and float(a["wraps sd"]) == np.std([10, 9, 9, 9, 7])
    assert (a["points mean"], a["points sd"], b["wraps sd"]) == ("", "", "")
    assert (tmp_path / "t.md").read_text().splitlines()[2] == "| a | 8.8 ± 0.98 | 12 | — | 150 |"
