import json
import shlex

import numpy as np
import pytest

from posecom.report.estimate import read_estimate_ply


def test_run_writes_every_output(run, tmp_path):
    out = tmp_path / "r"
    result = run("run", "--object", "pentagon", "--max-wraps", 5, "--out", out,
                 "--save-iterations", "--region", "paper", "--prior", "zero")
    assert result.exit_code == 0, result.output
    assert "stopped: max wraps after 5 wraps" in result.output
    doc = json.loads((out / "session.json").read_text())
    assert doc["settings"]["seed"] == 0 and doc["settings"]["threshold"] == 0.15
    assert doc["wrap_set"]["planes"] == 6 and doc["wrap_set"]["directions"] == ["ccw", "cw"]
    assert np.allclose(np.degrees(doc["wrap_set"]["tilts"]), np.linspace(10, 50, 6))
    assert doc["robot"]["n_sections"] == 4 and doc["object"]["name"] == "pentagon"
    its = doc["iterations"]
    assert [it["why"] for it in its] == ["initial"] * 4 + ["active"]
    for it in its:
        assert set(it["hyperparameters"]) == {"sigma_f", "length_scale", "sigma_n"}
        assert np.isfinite(it["log_marginal_likelihood"])
        assert set(it["points"]) == {"contact", "arm", "above", "below", "region", "free"}
        assert it["points"]["region"] == 116  # the paper's region, walls and ceiling
        assert len(it["uncertainties"]) == 12 - it["iteration"]
    assert its[3]["chosen"]["plane"] == its[4]["plane"]["index"].__str__() + \
        its[4]["plane"]["direction"]
    wrap_set = json.loads((out / "wraps.json").read_text())["wrap_set"]  # for posecom estimate
    assert [f"{e['index']}{e['direction']}" for e in wrap_set] == [
        f"{i}{d}" for i in range(6) for d in ("ccw", "cw")]
    points = np.load(out / "points.npz")
    assert points["X"].shape == (len(points["y"]), 3)
    assert sum(its[-1]["points"].values()) == len(points["y"])
    assert set(points["kind"].tolist()) <= {"contact", "arm", "above", "below", "region", "free"}
    assert points["wrap"].max() == 4
    assert np.all(points["wrap"][points["kind"] == "region"] == -1)
    vertices, faces, std = read_estimate_ply(out / "estimate.ply")
    assert len(vertices) > 100 and len(std) == len(vertices) and np.all(std >= 0)
    assert len(list((out / "iterations").glob("estimate_*.ply"))) == 5
    assert (out / "figures" / "estimate_05.png").exists()
    assert len(list((out / "figures").glob("wrap_*.png"))) == 5


def test_run_ends_with_the_command_that_scores_it(run, tmp_path):
    """The last line of ``posecom run`` is the ``posecom evaluate`` of its folder, and that
    command scores the run."""
    out = tmp_path / "a run"  # a space, quoted in the command
    result = run("run", "--object", "sphere", "--max-wraps", 4, "--out", out, "--no-figures",
                 "--region", "paper")
    assert result.exit_code == 0, result.output
    last = result.output.strip().splitlines()[-1]
    prefix = "score it against the true object: posecom "
    assert last.startswith(prefix), last
    scored = run(*shlex.split(last[len(prefix):]))
    assert scored.exit_code == 0, scored.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["wraps"] == 4 and 0.0 <= metrics["f5"] <= 1.0


def test_same_seed_same_files(run, tmp_path):
    for name in ("a", "b"):
        result = run("run", "--object", "bunny", "--max-wraps", 6, "--no-figures",
                     "--out", tmp_path / name)
        assert result.exit_code == 0, result.output
    assert (tmp_path / "a" / "points.npz").read_bytes() == \
        (tmp_path / "b" / "points.npz").read_bytes()

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items()
                    if not (k.endswith("_s") or k.endswith("_ms"))}
        return [strip(v) for v in d] if isinstance(d, list) else d

    a, b = (json.loads((tmp_path / n / "session.json").read_text()) for n in ("a", "b"))
    assert strip(a) == strip(b)


def test_estimate_from_recorded_wraps(run, tmp_path):
    """posecom wrap records its wrap set (6 planes x 2 directions); posecom estimate on two of
    its wraps recommends among the 10 others, with no warning that the wraps are off the set."""
    result = run("wrap", "--object", "sphere", "--plane", 2, "--out", tmp_path / "w",
                 "--no-figures")
    assert result.exit_code == 0, result.output
    document = json.loads((tmp_path / "w" / "wraps.json").read_text())
    assert [(e["index"], e["direction"]) for e in document["wrap_set"]] == [
        (i, d) for i in range(6) for d in ("ccw", "cw")]
    result = run("estimate", "--data", tmp_path / "w" / "wraps.json", "--out", tmp_path / "e",
                 "--no-figures")
    assert result.exit_code == 0, result.output
    assert "next plane:" in result.output and "off their plane" not in result.output
    assert "lie outside" not in result.output  # arm points beyond the region are the arm's
    assert "deg from plane" not in result.output
    doc = json.loads((tmp_path / "e" / "session.json").read_text())
    (it,) = doc["iterations"]
    assert sorted(it["uncertainties"]) == sorted(f"{i}{d}" for i in range(6) for d in
                                                 ("ccw", "cw") if i != 2)
    assert it["chosen"]["plane"] in it["uncertainties"]
    assert (tmp_path / "e" / "estimate.ply").exists()
    # --planes chooses the set instead: the workspace's 16, which the wraps are not on
    result = run("estimate", "--data", tmp_path / "w" / "wraps.json", "--out", tmp_path / "g",
                 "--no-figures", "--planes", 16)
    assert "deg from plane" in result.output
    # Points outside the region stay data but do not grow it: a warning, the region kept.
    result = run("estimate", "--data", tmp_path / "w" / "wraps.json", "--out", tmp_path / "f",
                 "--region", "0.03,0.07,0.03,0.07,0,0.05", "--no-figures")
    assert "recorded contacts lie outside the query region" in result.output
    doc = json.loads((tmp_path / "f" / "session.json").read_text())
    assert doc["settings"]["region"] == [[0.03, 0.07], [0.03, 0.07], [0.0, 0.05]]


@pytest.mark.parametrize(("content", "message"), [
    ("{not json", "not valid JSON"),
    ('{"wraps": []}', "format: missing"),
    ('{"format": "posecom.wraps/1", "wraps": []}', "wraps: no wraps"),
    ('{"format": "posecom.wraps/1", "wraps": [{"direction": "ccw"}]}',
     "wraps[0].plane: missing"),
])
def test_malformed_data_is_one_line(run, tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    result = run("estimate", "--data", path, "--out", tmp_path / "e")
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_no_contacts_keeps_the_record(run, tmp_path):
    data = {"format": "posecom.wraps/1",
            "wraps": [{"plane": {"index": 0, "normal": [0, 0, 1]}, "direction": "ccw",
                       "contacts": [], "arm_points": [[0.05, 0.05, 0.05]]}]}
    path = tmp_path / "none.json"
    path.write_text(json.dumps(data))
    result = run("estimate", "--data", path, "--out", tmp_path / "e")
    assert result.exit_code == 2 and "no contact points" in result.output
    doc = json.loads((tmp_path / "e" / "session.json").read_text())
    assert "no contact points" in doc["error"]


def test_bad_session_values_are_one_line(run, tmp_path):
    for args, message in ((("--threshold", -1), "threshold"), (("--grid-step", 0), "grid step"),
                          (("--initial", 0), "initial planes")):
        result = run("run", "--object", "sphere", "--out", tmp_path / "x", *args)
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and message in lines[0]


def test_user_region_is_used_and_checked(run, tmp_path):
    result = run("run", "--object", "sphere", "--out", tmp_path / "r", "--no-figures",
                 "--max-wraps", 4, "--region", "0,0.12,0,0.12,0,0.1", "--region-points")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "r" / "session.json").read_text())
    assert doc["settings"]["region"] == [[0.0, 0.12], [0.0, 0.12], [0.0, 0.1]]
    # 7 x 7 x 6 grid nodes every 2 cm, less the 5 x 5 inner columns' 5 nodes under the ceiling
    assert doc["iterations"][-1]["points"]["region"] == 7 * 7 * 6 - 5 * 5 * 5
    result = run("run", "--object", "sphere", "--out", tmp_path / "x", "--no-region-points",
                 "--max-wraps", 4, "--no-figures", "--region", "paper", "--prior", "zero")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "x" / "session.json").read_text())
    assert doc["settings"]["region_points"] is False
    assert doc["iterations"][-1]["points"]["region"] == 0
    for region, message in (("0,0.1,0,0.1,0,0.05", "does not fit the query region"),
                            ("0,0.1,0,0.1,0.05,0", "min < max")):
        result = run("run", "--object", "sphere", "--out", tmp_path / "y", "--region", region)
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and message in lines[0]


def test_no_surface_in_the_region_keeps_what_was_done(run, tmp_path, monkeypatch):
    import posecom.session.explore as explore
    from posecom.gpis.surface import Isosurface

    def nothing(model, region, step, support=None, vertex_std=True, closed_floor=False):
        return Isosurface(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros(0),
                          np.zeros((2, 2, 2)), np.asarray(region), step, np.full(3, step))

    monkeypatch.setattr(explore, "extract_isosurface", nothing)
    out = tmp_path / "r"
    result = run("run", "--object", "sphere", "--max-wraps", 4, "--out", out, "--no-figures")
    assert result.exit_code == 2
    assert result.output.strip().splitlines()[-1].startswith("error:")
    assert "no surface" in result.output
    doc = json.loads((out / "session.json").read_text())
    assert len(doc["iterations"]) == 4 and "no surface" in doc["error"]
    assert (out / "points.npz").exists() and (out / "estimate.ply").exists()


def test_skin_noise_changes_the_contacts_reproducibly(run, tmp_path):
    args = ("run", "--object", "sphere", "--max-wraps", 4, "--no-figures")
    for name, noise in (("clean", ("0", "0")), ("a", ("0.001", "0.05")), ("b", ("0.001", "0.05"))):
        result = run(*args, "--skin-noise", *noise, "--out", tmp_path / name)
        assert result.exit_code == 0, result.output
    clean, a, b = (np.load(tmp_path / n / "points.npz") for n in ("clean", "a", "b"))
    # Contacts keep their order and number; the generated points that contradict a noisy
    # contact are dropped, so the rest of T may differ in length.
    offset = np.linalg.norm(a["X"][a["kind"] == "contact"]
                            - clean["X"][clean["kind"] == "contact"], axis=1)
    assert 0.0005 < np.median(offset) < 0.003  # ~ sqrt(3) * 1 mm for 3-D Gaussian noise
    np.testing.assert_array_equal(a["X"], b["X"])
    doc = json.loads((tmp_path / "a" / "session.json").read_text())
    assert doc["skin_noise"] == {"position_std": 0.001, "normal_std": 0.05}


@pytest.mark.slow  # a wrap, an estimate and a 12-wrap session: ~5 s
def test_an_estimate_far_from_its_contacts_says_it_is_low_confidence(run, tmp_path):
    """One wrap of the sphere: most of the estimate is the prior's guess, and the result says
    so (session.json and a warning); a run on the apple's wraps to its stop does not."""
    from posecom.session import UNSUPPORTED_SHARE

    assert run("wrap", "--object", "sphere", "--plane", 2, "--out", tmp_path / "w",
               "--no-figures").exit_code == 0
    result = run("estimate", "--data", tmp_path / "w" / "wraps.json", "--out", tmp_path / "e",
                 "--no-figures")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "e" / "session.json").read_text())
    assert doc["unsupported_share"] > UNSUPPORTED_SHARE
    assert doc["low_confidence"].startswith(f"{100 * doc['unsupported_share']:.1f} % of the ")
    assert f"warning: low confidence: {doc['low_confidence']}" in result.output
    result = run("run", "--object", "apple", "--region", "paper", "--out", tmp_path / "r",
                 "--no-figures")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "r" / "session.json").read_text())
    assert 0.0 <= doc["unsupported_share"] <= UNSUPPORTED_SHARE and doc["low_confidence"] == ""
    assert "low confidence" not in result.output


def test_estimate_of_every_plane_says_why_it_is_not_known(run, tmp_path):
    """With no plane left to recommend, `posecom estimate` says why the estimate is not known,
    as `posecom run` does at such a stop (and records it in session.json)."""
    assert run("wrap", "--object", "apple", "--all", "--out", tmp_path / "w",
               "--no-figures").exit_code == 0
    result = run("estimate", "--data", tmp_path / "w" / "wraps.json", "--out", tmp_path / "e",
                 "--no-figures")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "e" / "session.json").read_text())
    reason = doc["iterations"][-1]["continue_reason"]
    assert doc["stop_reason"] == "planes exhausted" and reason
    assert f"warning: the estimate is not known to be complete: {reason}" in result.output


def test_a_wrap_off_the_files_own_wrap_set_is_told_to_fix_the_file(run, tmp_path):
    """With the file's own wrap_set, a wrap whose plane is not the set's is told to fix the
    file (not to give --planes/--region, which would replace the set)."""
    assert run("wrap", "--object", "sphere", "--plane", 2, "--out", tmp_path / "w",
               "--no-figures").exit_code == 0
    path = tmp_path / "w" / "wraps.json"
    document = json.loads(path.read_text())
    n = np.array(document["wraps"][0]["plane"]["normal"])
    turn = np.radians(10.0)  # 10 deg about x
    rot = np.array([[1, 0, 0], [0, np.cos(turn), -np.sin(turn)], [0, np.sin(turn), np.cos(turn)]])
    document["wraps"][0]["plane"]["normal"] = (rot @ n).tolist()
    document["wraps"][0]["plane"]["tilt"] = float(np.arccos(abs((rot @ n)[2])))  # consistent
    path.write_text(json.dumps(document))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures")
    assert result.exit_code == 0, result.output
    assert "of the wrap set: the recommendation assumes the set's planes; fix the wrap's " \
           "plane or the file's wrap_set" in result.output


def test_estimate_on_a_runs_wraps_says_when_its_settings_are_not_the_runs(run, tmp_path):
    """`posecom estimate` on a run's wraps.json with other settings than the run's is not the
    run's estimate, and says so; with the run's options it does not (and records the data's
    absolute path, as a run does its mesh's)."""
    assert run("run", "--object", "sphere", "--region", "paper", "--max-wraps", 5,
               "--no-figures", "--out", tmp_path / "r").exit_code == 0
    data = tmp_path / "r" / "wraps.json"
    other = run("estimate", "--data", data, "--out", tmp_path / "e1", "--no-figures")
    assert other.exit_code == 0, other.output
    assert ("made with other region (its session.json): this estimate is not the run's"
            in other.output)
    same = run("estimate", "--data", data, "--out", tmp_path / "e2", "--no-figures",
               "--region", "paper")
    assert same.exit_code == 0 and "is a run's" not in same.output, same.output
    doc = json.loads((tmp_path / "e2" / "session.json").read_text())
    assert doc["data"] == str(data.resolve())
