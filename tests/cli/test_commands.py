import json

import numpy as np
import pytest


def test_objects_lists_the_six(run):
    result = run("objects")
    assert result.exit_code == 0
    for name in ("bottle", "apple", "sphere", "bunny", "pentagon", "vase"):
        assert name in result.output


def test_wrap_one_plane_writes_the_schema(run, tmp_path):
    out = tmp_path / "out"
    result = run("wrap", "--object", "sphere", "--plane", 2, "--direction", "ccw", "--out", out)
    assert result.exit_code == 0, result.output
    assert "complete" in result.output
    doc = json.loads((out / "wraps.json").read_text())
    assert doc["robot"]["radius"] == 0.0025
    assert np.array(doc["robot"]["base"]).shape == (4, 4)
    assert doc["object"]["name"] == "sphere"
    assert np.array(doc["object"]["transform"]).shape == (4, 4)
    (w,) = doc["wraps"]
    assert w["plane"]["index"] == 2 and w["direction"] == "ccw"
    assert set(w) >= {"status", "reason", "initial_config", "final_config", "trajectory",
                      "contacts", "arm_points", "time_ms"}
    assert np.array(w["final_config"]).shape == (4, 3)
    assert np.array(w["trajectory"]).shape[1:] == (4, 3)
    assert set(w["contacts"][0]) >= {"point", "normal", "tangent", "section"}
    assert (out / "wrap_2_ccw.png").stat().st_size > 10_000


def test_wrap_user_mesh_with_placement(run, tmp_path):
    import trimesh

    box = trimesh.creation.box([60.0, 70.0, 50.0])  # millimetres, y-up, off centre
    box.apply_translation([300.0, 0.0, 100.0])
    path = tmp_path / "box.stl"
    box.export(path)
    out = tmp_path / "o"
    result = run("wrap", "--mesh", path, "--scale", 0.001, "--y-up", "--recentre",
                 "--plane", 3, "--direction", "cw", "--out", out, "--no-figures")
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "wraps.json").read_text())
    T = np.array(doc["object"]["transform"])
    # The transform takes the source mesh into the world: scale 0.001 and standing on z = 0.
    world = box.vertices @ T[:3, :3].T + T[:3, 3]
    assert world[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert np.ptp(world[:, 2]) == pytest.approx(0.070)  # the y extent became the height


@pytest.mark.parametrize(("args", "message"), [
    (("wrap", "--object", "teapot", "--all"), "unknown object"),
    (("wrap", "--mesh", "/no/such.stl", "--all"), "not found"),
    (("wrap", "--object", "apple"), "choose the wraps"),
    (("wrap", "--object", "apple", "--plane", 9), "--plane must be"),
    (("wrap", "--object", "apple", "--all", "--config", "nope"), "neither a preset"),
    (("wrap", "--object", "apple", "--all", "--tilt-max", 120), "<= 90 (degrees"),
    (("run", "--directions", "ccw,up"), "wrap directions must be distinct, among ccw, cw, "
                                        "cw-low; got ccw, up"),
    (("run", "--directions", "cw,cw"), "wrap directions must be distinct"),
])
def test_bad_input_is_one_line_and_non_zero(run, args, message):
    result = run(*args)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]


def test_far_away_mesh_is_refused(run, tmp_path):
    import trimesh

    box = trimesh.creation.box([0.05, 0.05, 0.05])
    box.apply_translation([10.0, 10.0, 0.025])
    path = tmp_path / "far.stl"
    box.export(path)
    result = run("wrap", "--mesh", path, "--all", "--keep-position")
    assert result.exit_code == 2 and "out of reach" in result.output


@pytest.mark.parametrize("factor, unit, fix", [(1000.0, "millimetres", "--scale 0.001"),
                                               (100.0, "centimetres", "--scale 0.01"),
                                               (1 / 0.0254, "inches", "--scale 0.0254")])
def test_a_mesh_in_other_units_is_refused_with_its_scale(run, tmp_path, factor, unit, fix):
    """An 8 cm box written in mm (or cm) is refused in one line that names the --scale that
    makes it 8 cm; with that scale the same file runs."""
    import trimesh

    box = trimesh.creation.box([0.08, 0.06, 0.1])
    box.apply_scale(factor)
    path = tmp_path / f"box_{unit}.stl"
    box.export(path)
    result = run("run", "--mesh", path, "--max-wraps", 4, "--no-figures", "--out", tmp_path / "a")
    assert result.exit_code == 2, result.output
    assert f"{unit} needs {fix}" in result.output
    assert len(result.output.strip().splitlines()) == 1
    kept = run("run", "--mesh", path, "--keep-position", "--out", tmp_path / "k")
    assert kept.exit_code == 2 and f"{unit} needs {fix}" in kept.output
    scaled = run("run", "--mesh", path, *fix.split(), "--max-wraps", 4, "--no-figures",
                 "--out", tmp_path / "b")
    assert scaled.exit_code == 0, scaled.output


def test_a_scale_that_makes_a_metre_file_too_large_is_told_to_go(run, tmp_path):
    import trimesh

    path = tmp_path / "box.stl"
    trimesh.creation.box([0.117, 0.08, 0.09]).export(path)
    result = run("run", "--mesh", path, "--scale", 10, "--out", tmp_path / "a")
    assert result.exit_code == 2
    assert ("with --scale 10; the file itself is 11.7 cm across: drop --scale"
            in result.output), result.output
    assert "needs --scale" not in result.output and "larger --region" not in result.output


def test_export(run, tmp_path):
    import trimesh

    path = tmp_path / "vase.stl"
    result = run("objects", "--export", "vase", path)
    assert result.exit_code == 0
    mesh = trimesh.load(path)
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-6)


def test_regions_by_name_and_by_numbers():
    from posecom.region import PAPER_REGION, WORKSPACE_REGION, resolve_region

    np.testing.assert_array_equal(resolve_region(None), WORKSPACE_REGION)
    np.testing.assert_array_equal(resolve_region("paper"), PAPER_REGION)
    np.testing.assert_array_equal(resolve_region("0,0.1, 0,0.2 0 0.3"),
                                  [[0, 0.1], [0, 0.2], [0, 0.3]])
    for bad, message in (("box", "must be one of"), ("0,1,0,1", "six numbers"),
                         ("0,1,0,1,1,0", "min < max")):
        with pytest.raises(ValueError, match=message):
            resolve_region(bad)


def test_two_meshes_of_different_sizes_get_the_same_region(run, tmp_path):
    # The region is part of the setup, never computed from the object (issue: a real robot's
    # user does not know the object's bounds).
    import json

    import trimesh

    regions = []
    for height in (0.08, 0.20):
        path = tmp_path / f"cyl{height}.stl"
        trimesh.creation.cylinder(radius=0.03, height=height, sections=32).export(path)
        out = tmp_path / f"r{height}"
        result = run("run", "--mesh", path, "--max-wraps", 4, "--no-figures", "--out", out)
        assert result.exit_code == 0, result.output
        regions.append(json.loads((out / "session.json").read_text())["settings"]["region"])
    assert regions[0] == regions[1] == [[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]]


@pytest.mark.parametrize(("directions", "count"), [(None, 48), ("ccw,cw", 32)])
def test_the_wrap_directions_make_the_candidates(run, tmp_path, directions, count):
    # Three directions on every plane of the workspace by default; the paper's two on request.
    import json

    extra = () if directions is None else ("--directions", directions)
    out = tmp_path / "r"
    result = run("run", "--object", "sphere", "--max-wraps", 4, "--no-figures",
                 "--out", out,
                 *extra)
    assert result.exit_code == 0, result.output
    assert f"{count} candidate wraps" in result.output
    state = json.loads((out / "state.json").read_text())
    assert len(state["explorer"]["candidates"]) == count


def test_a_ctrl_c_in_estimate_is_one_line_and_status_130(run, tmp_path, monkeypatch):
    """`estimate` keeps nothing of its own to save (its input is the recorded wraps): a
    Ctrl-C says so in one line, exit status 130, no traceback."""
    import posecom.session.explore as explore

    made = run("run", "--object", "sphere", "--max-wraps", 4, "--no-figures",
               "--out", tmp_path / "r")
    assert made.exit_code == 0, made.output

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(explore, "estimate_recorded", interrupted)
    result = run("estimate", "--data", tmp_path / "r" / "wraps.json", "--out", tmp_path / "e")
    assert result.exit_code == 130
    assert result.output.strip().splitlines()[-1] == "error: interrupted"
    assert "Traceback" not in result.output


def test_run_says_what_mesh_it_read_and_where_it_stands(run, tmp_path):
    """A --mesh run first says what was read (faces, open or closed), its size and its place:
    an open box (two triangles missing) is named an open surface, a closed one is not."""
    import trimesh

    box = trimesh.creation.box([0.08, 0.06, 0.1])
    for name, faces in (("closed", box.faces), ("open", box.faces[2:])):
        path = tmp_path / f"{name}.stl"
        trimesh.Trimesh(box.vertices, faces).export(path)
        result = run("run", "--mesh", path, "--max-wraps", 4, "--no-figures",
                     "--out", tmp_path / name)
        assert result.exit_code == 0, result.output
        first = result.output.splitlines()[0]
        assert first.startswith(f"mesh {name}: {len(faces)} faces from {name}.stl"), first
        assert ("an open surface" in first) == (name == "open")
        assert "8.0 x 6.0 x 10.0 cm" in first


def test_a_reader_that_leaves_early_ends_the_command_quietly():
    """``posecom objects | head -0``: the pipe closed before the output is written ends the
    command with SIGPIPE's status and nothing on stderr (not "error: Broken pipe")."""
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "from posecom.cli import main; main()",
                              "objects"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()  # before the child has imported anything, let alone written
    _, err = child.communicate(timeout=120)
    assert child.returncode == 141, err
    assert err.decode().strip() == ""


def test_a_broken_pipe_that_is_not_stdout_is_an_error(run, monkeypatch):
    """A broken pipe of something else (a worker's) is a failure said in one line, not the
    quiet end of a reader that left."""
    import posecom.scene.objects as objects

    def broken():
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(objects, "list_objects", broken)
    result = run("objects")
    assert result.exit_code == 2 and result.output.splitlines()[-1] == "error: Broken pipe"


@pytest.mark.parametrize("flags", [("--scale", 0.5), ("--y-up",), ("--keep-position",),
                                   ("--fit-region",)])
def test_mesh_placement_options_are_refused_for_a_built_in_object(run, tmp_path, flags):
    """--scale and the other placement options of a --mesh are refused, not ignored, for a
    built-in object (which stands as it is)."""
    for command in (("run", "--max-wraps", 4, "--no-figures"), ("wrap", "--all")):
        result = run(*command, "--object", "apple", *flags, "--out", tmp_path / command[0])
        assert result.exit_code == 2, result.output
        assert f"{flags[0]}: options of a --mesh" in result.output


def test_wrap_refuses_a_start_inside_the_object_as_run_does(run, tmp_path):
    """A robot whose initial configuration lies in the object (kappa_max 50 1/m curls the
    apple's cw starts into it) is refused by wrap as by run, not wrapped from inside."""
    config = tmp_path / "curled.toml"
    config.write_text("kappa_max = 50.0\n")
    for command in (("run", "--max-wraps", 4), ("wrap", "--all")):
        result = run(*command, "--object", "apple", "--config", config, "--no-figures",
                     "--out", tmp_path / command[0])
        assert result.exit_code == 2, result.output
        assert "blocks the arm's initial configuration" in result.output
        assert "use a robot whose initial configuration clears it" in result.output


def test_a_run_whose_reader_leaves_keeps_its_work():
    """``posecom run | head -3``: the run ends quietly with SIGPIPE's status, its folder kept
    as an interrupted run (the finished wraps' estimate, resumable), not half-written."""
    import json
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    out = Path(tempfile.mkdtemp()) / "r"
    child = subprocess.Popen([sys.executable, "-c", "from posecom.cli import main; main()",
                              "run", "--object", "sphere", "--region", "paper", "--no-figures",
                              "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for _ in range(6):  # the header lines and the first wraps' rows
        child.stdout.readline()
    child.stdout.close()
    _, err = child.communicate(timeout=300)
    assert child.returncode == 141, err
    doc = json.loads((out / "session.json").read_text())
    assert doc["stop_reason"] == "interrupted" and doc["error"] is None
    assert (out / "state.json").is_file() and (out / "estimate.ply").is_file()


def test_a_run_on_a_relative_mesh_path_finds_its_truth_from_another_folder(run, tmp_path,
                                                                          monkeypatch):
    import trimesh

    (tmp_path / "work").mkdir()
    trimesh.creation.box(extents=(0.05, 0.04, 0.06)).export(tmp_path / "work" / "box.stl")
    monkeypatch.chdir(tmp_path / "work")
    assert run("run", "--mesh", "box.stl", "--max-wraps", 4, "--no-figures", "--out",
               "r").exit_code == 0
    session = json.loads((tmp_path / "work" / "r" / "session.json").read_text())
    assert session["object"]["source"] == str((tmp_path / "work" / "box.stl").resolve())
    monkeypatch.chdir(tmp_path)
    result = run("evaluate", "work/r")
    assert result.exit_code == 0 and "F-score" in result.output, result.output
    # The mesh gone: one line that says what is missing; the report says what it leaves out.
    (tmp_path / "work" / "box.stl").unlink()
    result = run("evaluate", "work/r")
    assert result.exit_code == 2
    gone = (tmp_path / "work" / "box.stl").resolve()
    assert f"the mesh file {gone}, is not found" in result.output
    assert run("report", "work/r").exit_code == 0
    page = (tmp_path / "work" / "r" / "report.html").read_text()
    assert "the true object is not shown: its mesh file" in page


def test_evaluate_scores_an_estimate_of_wraps_with_only_the_required_fields(run, tmp_path):
    """Recorded wraps hold no arm configurations (docs/wraps-json.md): the truth's wraps are
    then the simulated robot's, made on the true mesh, and the estimate is scored."""
    import trimesh

    trimesh.creation.box(extents=(0.05, 0.04, 0.06)).export(tmp_path / "box.stl")
    assert run("run", "--mesh", tmp_path / "box.stl", "--max-wraps", 4, "--no-figures",
               "--out", tmp_path / "r").exit_code == 0
    doc = json.loads((tmp_path / "r" / "wraps.json").read_text())
    required = ("plane", "direction", "status", "contacts", "arm_points", "swept_points")
    doc["wraps"] = [{k: w[k] for k in required} for w in doc["wraps"]]
    (tmp_path / "minimal.json").write_text(json.dumps(doc))
    assert run("estimate", "--data", tmp_path / "minimal.json", "--no-figures", "--out",
               tmp_path / "e").exit_code == 0
    full, minimal = run("evaluate", tmp_path / "r"), run("evaluate", tmp_path / "e")
    assert minimal.exit_code == 0, minimal.output
    assert json.loads((tmp_path / "e" / "metrics.json").read_text())["f5"] == \
        json.loads((tmp_path / "r" / "metrics.json").read_text())["f5"], (full.output,
                                                                        minimal.output)
