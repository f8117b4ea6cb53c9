"""The bench's report.html from a bench folder (made here from a few synthetic runs)."""

import json
import re

from posecom.evaluation.bench import write_reports
from posecom.evaluation.evaluate import RunScore
from posecom.report.bench_page import write_bench_report


def _score(method, seed, f5, noise=(0.0, 0.0), arm=True):
    curve = [{"motions": k, "points": 60 * k, "chamfer_mm": 5.0 / k, "f2": f / 2, "f5": f,
              "f10": min(1.0, f + 0.1), "reach_f5": f, "iou": f * 0.9}
             for k, f in zip(range(1, 5), (0.3, 0.6, 0.8, f5), strict=True)]
    checkpoints = [{"wraps": 4, "wrap_distance": 0.2, "iou": 0.7, "f5": f5}] * 3
    return RunScore("sphere", method, seed, arm, noise, 4, "max wraps", 100, 40, 120.0, curve,
                    checkpoints, 1.0)


def test_bench_report_draws_every_run_and_the_tables(tmp_path, default_spec):
    scores = [_score("active", 0, 0.95), _score("active", 1, 0.93), _score("random", 0, 0.7),
              _score("active", 0, 0.9, noise=(0.001, 0.1))]
    write_reports(scores, tmp_path, default_spec)
    path, size = write_bench_report(tmp_path)
    text = path.read_text()
    assert size == path.stat().st_size and not re.search(r"<script[^>]+src=", text)
    data = json.loads(re.search(r'id="posecom-data">(.*?)</script>', text, re.S).group(1))
    charts = {c["id"]: c for c in data["charts"]}
    assert set(charts) == {"curve-sphere", "noise"}
    lines = charts["curve-sphere"]["traces"]
    assert len(lines) == 3  # the noise-free runs, one line each
    assert [t["y"][-1] for t in lines] == [0.95, 0.93, 0.7]
    assert [t["showlegend"] for t in lines] == [True, False, True]  # one entry per method
    noise = charts["noise"]["traces"][0]
    assert noise["x"] == [0.0, 1.0] and noise["y"] == [0.94, 0.9]
    assert "Table 1" in text and "Accuracy of the final estimates" in text
    assert "<td>0.94 ± 0.01</td>" in text  # F@5mm of active over its two seeds
