"""report.html of a run folder: self-contained, within budget, the session's numbers."""

import html
import json
import re

import numpy as np
import pytest

from posecom.report.page import MAX_REPORT_BYTES
from posecom.report.run_data import load_run, read_iteration_mesh


def _payload(text):
    data = re.search(r'<script type="application/json" id="posecom-data">(.*?)</script>',
                     text, re.S).group(1)
    return json.loads(data.replace("<\\/", "</"))


def test_run_writes_a_self_contained_report(report_run):
    path = report_run / "report.html"
    text = path.read_text()
    assert path.stat().st_size < MAX_REPORT_BYTES
    # Offline: no script, style or image is fetched (plotly.js is inlined).
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)
    assert "Plotly.newPlot" in text or "newPlot" in text
    assert (report_run / "figures" / "estimate_series.png").is_file()


def test_report_holds_every_iteration_as_recorded(report_run):
    session = json.loads((report_run / "session.json").read_text())
    data = _payload((report_run / "report.html").read_text())
    assert len(data["iterations"]) == len(session["iterations"]) == 5
    for page, record in zip(data["iterations"], session["iterations"], strict=True):
        assert page["number"] == record["iteration"]
        assert page["chosen"] == (record["chosen"] or {}).get("plane")
        for key, u in record["uncertainties"].items():
            assert (page["u"][key] is None) == (u is None)
            if u is not None:
                assert abs(page["u"][key] - u) < 1e-5
        v, f, std, _ = read_iteration_mesh(report_run / "iterations" /
                                           f"mesh_{record['iteration']:02d}.npz")
        assert len(page["mesh"]["v"]) == 3 * len(v) and len(page["mesh"]["f"]) == 3 * len(f)
        assert np.allclose(np.array(page["mesh"]["v"]) * data["unit"], v.reshape(-1),
                           atol=0.6 * data["unit"])
        assert page["plane"] is not None and page["arm"]  # the wrap's plane, the arm's path
    assert data["truth"] is not None  # simulation: the true mesh overlay
    # The page shows the points of the wraps made so far: as many as T had then.
    for record in session["iterations"]:
        for kind in ("contact", "arm", "above"):
            wraps = np.array(data["points"][kind]["wrap"])
            assert np.sum(wraps < record["iteration"]) == record["points"][kind]


def test_report_scores_the_final_estimate_against_the_truth(report_run):
    run = load_run(report_run)
    m = run.metrics
    assert 0.0 < m["chamfer_mm"] < 10.0 and 0.5 < m["f10"] <= 1.0 and m["f2"] <= m["f5"]
    text = (report_run / "report.html").read_text()
    assert f"{m['f2']:.3f} / {m['f5']:.3f} / {m['f10']:.3f}" in text
    assert "stop reason" in text and "max wraps" in text
    session = json.loads((report_run / "session.json").read_text())
    # five wraps leave much of the estimate far from every contact: the page says so
    assert session["unsupported_share"] > 0.05 and session["low_confidence"]
    assert f"<th>low confidence</th><td>{html.escape(session['low_confidence'])}" in text
    assert (f"<th>surface far from every contact</th><td>{100 * session['unsupported_share']:.1f}"
            f" %") in text


def test_report_command_remakes_the_same_page(report_run, run, tmp_path):
    again = tmp_path / "again.html"
    result = run("report", report_run, "--out", again)
    assert result.exit_code == 0, result.output
    assert f"wrote {again}" in result.output
    assert again.read_bytes() == (report_run / "report.html").read_bytes()


def test_report_command_refuses_a_folder_that_is_no_run(run, tmp_path):
    result = run("report", tmp_path)
    assert result.exit_code == 2
    assert "no readable session.json" in result.output


@pytest.mark.parametrize("name, words", [
    ("session.json", "the report is an HTML page"),
    ("missing/page.html", "does not exist; create it"),
    ("mine.html", "exists and is not a posecom report"),
])
def test_report_command_refuses_to_write_over_what_is_not_a_report(report_run, run, tmp_path,
                                                                    name, words):
    # a typo in --out must not turn the run's own data (or the user's file) into HTML
    target = (report_run if name == "session.json" else tmp_path) / name
    if name == "mine.html":
        target.write_text("<!DOCTYPE html><title>my notes</title>")
    before = target.read_bytes() if target.exists() else None
    result = run("report", report_run, "--out", target)
    assert result.exit_code == 2, result.output
    assert words in result.output and "Traceback" not in result.output
    assert (target.read_bytes() if target.exists() else None) == before


def test_report_command_replaces_a_page_it_wrote(report_run, run, tmp_path):
    page = tmp_path / "page.html"
    assert run("report", report_run, "--out", page).exit_code == 0
    page.write_text(page.read_text()[:5000])  # a cut page of its own: still posecom's
    assert run("report", report_run, "--out", page).exit_code == 0
    assert page.read_bytes() == (report_run / "report.html").read_bytes()


def test_an_iteration_before_any_contact_has_no_fit_in_the_report():
    from posecom.report.run_page import _iteration

    it = {"iteration": 1, "plane": {"index": 11, "direction": "cw"}, "why": "initial",
          "status": "partial", "points": {"contact": 0, "arm": 0, "above": 0, "below": 0,
                                          "region": 0},
          "hyperparameters": {"sigma_f": None, "length_scale": None, "sigma_n": None},
          "uncertainties": {"0ccw": None}, "chosen": None, "fit_time_s": 0.0,
          "wrap_time_ms": 12.0, "continue_reason": ""}
    page = _iteration(it, None, None, [], 32, 0.15)
    assert page["info"].startswith("no fit (no contact yet)") and page["stop_level"] is None
