"""Hostile inputs, each with its expected outcome (docs/reliability.md): a one-line error, a
warning, or a correct result; never a traceback, a hang or a silent wrong answer."""

import copy
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh

from hostile import WRAP_KEYS, interrupting, make_wraps_doc, refused
from hostile import write_doc as _write
from posecom import budget
from posecom.errors import ConfigError, DataError, MeshError, ResourceError
from posecom.io import read_wraps, write_json
from posecom.session.explore import SessionSettings
from posecom.wrapping.planner import plan_wrap

NAN = float("nan")


@pytest.fixture(scope="module")
def wraps_doc(scene_objects):
    return make_wraps_doc(scene_objects)


# --------------------------------------------------------------------------- run: refusals
RUN = ("run", "--object", "sphere", "--no-figures")
HUGE = "-0.5,0.5,-0.5,0.5,0,0.5"


@pytest.mark.parametrize(("args", "fragments"), [
    (("--seed", -1), ("seed must be an integer in 0..",)),
    (("--seed", 2**32), ("seed must be an integer",)),
    (("--seed", "one"), ("Invalid value for '--seed'", "--help")),
    (("--skin-noise", "nan", 0), ("position std", "finite")),
    (("--skin-noise", 0, "nan"), ("normal std", "finite")),
    (("--skin-noise", -0.001, 0), (">= 0",)),
    (("--skin-noise", 0, 10), ("radians",)),
    (("--grid-step", 0.0002), ("grid points", "GB", "--grid-step")),
    (("--grid-step", 0), ("grid step",)),
    (("--grid-step", "nan"), ("grid step",)),
    (("--grid-step", 0.1), ("grid step 0.1 m is coarser than 0.02 m",)),
    (("--region", HUGE), ("grid points", "min", "smaller --region")),
    # 7,601 region points: within the local GPIS's budget, but not the grid
    (("--region", HUGE, "--prior", "zero"), ("grid points", "smaller --region")),
    (("--region", "0,0.1"), ("six numbers",)),
    (("--region", "0,0.1,0,0.1,0.05,0"), ("min < max",)),
    (("--region", "nan,0.1,0,0.1,0,0.1"), ("finite",)),
    (("--max-wraps", 1), ("below the initial planes (4)", "--max-wraps >= 4")),
    (("--max-wraps", 0), ("max wraps",)),
    (("--initial", 0), ("initial planes",)),
    (("--initial", 50), ("--initial 50 is more than the 48 candidate wraps",)),
    (("--offset", 0.5), ("offset 0.5 m", "--offset <=")),
    (("--offset", -0.005), ("offset must be a positive",)),
    (("--offset", 0), ("offset must be a positive",)),
    (("--region", "paper", "--offset", 0.03), ("smallest side (0.08 m)",)),
    (("--threshold", "nan"), ("threshold",)),
    (("--threshold", -1), ("threshold",)),
    (("--threshold", 5), ("threshold must be below 1, got 5", "at most 1", "every plane")),
    (("--threshold", 1), ("threshold must be below 1, got 1",)),
    (("--planes", 0), ("plane count",)),
    (("--planes", 100000), ("training points forecast", "--max-wraps")),
    (("--scale", 0, "--mesh", "x.stl"), ("either --object or --mesh",)),
    (("--strategy", "best"), ("Invalid value for '--strategy'",)),
    (("--no-such-option",), ("No such option",)),
    (("--region", -0.5, 0.5, -0.5, 0.5, 0, 0.5), ("join the values", "--region=-0.5")),
])
def test_run_refuses(run, tmp_path, args, fragments):
    out = tmp_path / "r"
    refused(run(*RUN, "--out", out, *args), *fragments)
    assert not (out / "session.json").exists()  # refused before any work


def test_run_refuses_quickly(run, tmp_path):
    start = time.perf_counter()
    for args in (("--grid-step", 0.0002), ("--region", HUGE), ("--planes", 100000)):
        refused(run(*RUN, "--out", tmp_path / "r", *args))
    assert time.perf_counter() - start < 10


@pytest.mark.parametrize(("object_args", "fragments"), [
    (("--object", "teapot"), ("unknown object",)),
    (("--mesh", "/no/such.stl"), ("not found",)),
])
def test_run_refuses_the_object(run, tmp_path, object_args, fragments):
    refused(run("run", *object_args, "--out", tmp_path / "r"), *fragments)


def _mesh_file(tmp_path, name, vertices, faces):
    path = tmp_path / name
    trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces), process=False).export(path)
    return path


def _box(extents=(0.04, 0.04, 0.04)):
    return trimesh.creation.box(extents=extents)


@pytest.mark.parametrize(("make", "fragments"), [
    (lambda t: _mesh_file(t, "tri.stl", [[0, 0, 0], [0.05, 0, 0.01], [0, 0.05, 0.02]],
                          [[0, 1, 2]]), ("1 face(s)", "bounds no volume")),
    (lambda t: _mesh_file(t, "quad.obj", [[0, 0, 0], [0.05, 0, 0.01], [0.05, 0.05, 0.02],
                                          [0, 0.05, 0.01]], [[0, 1, 2], [0, 2, 3]]),
     ("bounds no volume",)),
    (lambda t: _mesh_file(t, "grid.obj", *_tilted_grid()), ("is flat",)),
    (lambda t: ((t / "empty.stl").write_bytes(b""), t / "empty.stl")[1], ("empty",)),
    (lambda t: _mesh_file(t, "mm.stl", _box((40, 40, 40)).vertices, _box().faces),
     ("a file in millimetres needs --scale 0.001",)),
])
def test_run_refuses_a_mesh(run, tmp_path, make, fragments):
    refused(run("run", "--mesh", make(tmp_path), "--out", tmp_path / "r"), *fragments)


def _tilted_grid(n=6):
    u, v = np.meshgrid(np.linspace(0, 0.05, n), np.linspace(0, 0.05, n), indexing="ij")
    vertices = np.column_stack([u.ravel(), v.ravel(), 0.3 * u.ravel() + 0.2 * v.ravel()])
    faces = [[i * n + j, i * n + j + 1, (i + 1) * n + j] for i in range(n - 1)
             for j in range(n - 1)]
    return vertices, faces


def test_inverted_mesh_is_turned_outward_with_a_warning(tmp_path):
    from posecom.errors import MeshWarning
    from posecom.scene.objects import load_mesh

    box = _box()
    path = _mesh_file(tmp_path, "inside_out.obj", box.vertices, box.faces[:, ::-1])
    with pytest.warns(MeshWarning, match="turned them outward"):
        obj = load_mesh(path)
    assert obj.mesh.is_watertight and obj.mesh.volume > 0


@pytest.mark.parametrize(("toml", "fragments"), [
    ("taxel_spacing = 1e-6\n", ("600,000 taxels", "taxel_spacing >=")),
    ("kappa_max = -1\n", ("kappa_max must be a positive",)),
    ("wheels = 3\n", ("unknown key(s) wheels",)),
    ("n_sections = 5.5\n", ("n_sections",)),
    ("kappa_max = true\n", ("kappa_max must be a positive number", "got True")),
    ("n_sections = true\n", ("n_sections must be an integer",)),
    ("name = 5\n", ("name must be a string",)),
    ("[robot\n", ("not valid TOML",)),
])
def test_run_refuses_a_robot_config(run, tmp_path, toml, fragments):
    path = tmp_path / "robot.toml"
    path.write_text(toml)
    refused(run(*RUN, "--config", path, "--out", tmp_path / "r"), *fragments)


def test_run_refuses_a_zero_scale(run, tmp_path):
    path = _mesh_file(tmp_path, "box.stl", _box().vertices, _box().faces)
    refused(run("run", "--mesh", path, "--scale", 0, "--out", tmp_path / "r"), "scale must be")


# --------------------------------------------------------------------------- folders
SMALL_RUN = ("run", "--object", "sphere", "--region", "paper", "--max-wraps", 4, "--no-figures")


def test_a_folder_with_a_run_is_refused_then_overwritten(run, tmp_path):
    out = tmp_path / "r"
    (out / "figures").mkdir(parents=True)
    (out / "session.json").write_text("{}")
    (out / "figures" / "estimate_12.png").write_bytes(b"old")
    (out / "notes.txt").write_text("mine")
    refused(run(*SMALL_RUN, "--out", out), "already holds a run", "--overwrite")
    assert (out / "figures" / "estimate_12.png").exists()  # untouched when refused
    result = run(*SMALL_RUN, "--out", out, "--overwrite")
    assert result.exit_code == 0, result.output
    assert not (out / "figures" / "estimate_12.png").exists()  # the old run's file is gone
    assert (out / "notes.txt").read_text() == "mine"  # not posecom's: kept
    assert len(json.loads((out / "session.json").read_text())["iterations"]) == 4
    assert not (out / ".posecom.lock").exists()
    umask = os.umask(0)
    os.umask(umask)
    for name in ("session.json", "wraps.json", "points.npz", "estimate.ply"):
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~umask, name


def test_a_folder_in_use_is_refused(run, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".posecom.lock").write_text(json.dumps({"pid": alive.pid, "command": "run"}))
        refused(run(*SMALL_RUN, "--out", out), f"in use by posecom run (pid {alive.pid}")
    finally:
        alive.kill()
        alive.wait()


def test_a_stale_lock_is_taken_over(run, tmp_path, wraps_doc):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out, data = tmp_path / "e", tmp_path / "w.json"
    out.mkdir()
    data.write_text(json.dumps(wraps_doc))
    (out / ".posecom.lock").write_text(json.dumps({"pid": dead.pid, "command": "run"}))
    result = run("estimate", "--data", data, "--out", out, "--no-figures")
    assert result.exit_code == 0, result.output
    assert (out / "estimate.ply").exists() and not (out / ".posecom.lock").exists()


def test_output_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        write_json(tmp_path / "a.json", {"a": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o640


def test_overwrite_never_deletes_the_data_it_reads(run, tmp_path, wraps_doc):
    out = tmp_path / "w"
    out.mkdir()
    (out / "wraps.json").write_text(json.dumps(wraps_doc))
    refused(run("estimate", "--data", out / "wraps.json", "--out", out, "--overwrite"),
            "--overwrite would clear")
    assert (out / "wraps.json").exists()


# --------------------------------------------------------------------------- interruption
def _interrupt_on_wrap(monkeypatch, n):
    import posecom.simulator.session as simulate

    monkeypatch.setattr(simulate, "plan_wrap", interrupting(plan_wrap, n))


def test_sigint_keeps_the_wraps_and_writes_their_estimate(run, tmp_path, monkeypatch):
    from posecom.report.estimate import read_estimate_ply

    _interrupt_on_wrap(monkeypatch, 5)  # the first wrap after the 4 initial ones
    out = tmp_path / "r"
    result = run(*SMALL_RUN[:-3], "--max-wraps", 8, "--no-figures", "--out", out)
    assert result.exit_code == 130, result.output
    assert "Traceback" not in result.output
    assert result.output.strip().splitlines()[-1].startswith("interrupted after 4 wraps")
    assert len(json.loads((out / "wraps.json").read_text())["wraps"]) == 4
    session = json.loads((out / "session.json").read_text())
    assert session["stop_reason"] == "interrupted" and len(session["iterations"]) == 4
    vertices, faces, _ = read_estimate_ply(out / "estimate.ply")
    assert len(vertices) > 100 and len(faces) > 100
    assert not (out / ".posecom.lock").exists()


def test_sigint_while_still_looking_for_the_object(run, tmp_path, monkeypatch):
    """Interrupted after wraps that all missed: no estimate, and a message that says the
    session was looking for the object, not that it is out of reach."""
    import posecom.simulator.session as simulate
    from posecom.scene.geometry import SurfaceDistance

    far = trimesh.creation.icosphere(radius=0.01)
    nothing = SurfaceDistance(far.vertices + 1.0, far.faces)  # 1 m away: every wrap misses
    monkeypatch.setattr(simulate, "plan_wrap", interrupting(
        lambda distance, *args, **kwargs: plan_wrap(nothing, *args, **kwargs), 3))
    out = tmp_path / "r"
    result = run(*SMALL_RUN, "--out", out)
    assert result.exit_code == 130, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("interrupted after 2 wraps, none of which has touched the object")
    assert "--resume" in last and "Traceback" not in result.output
    assert len(json.loads((out / "wraps.json").read_text())["wraps"]) == 2
    assert json.loads((out / "session.json").read_text())["stop_reason"] == "interrupted"


def test_sigint_before_the_first_wrap(run, tmp_path, monkeypatch):
    _interrupt_on_wrap(monkeypatch, 1)
    out = tmp_path / "r"
    result = run(*SMALL_RUN, "--out", out)
    assert result.exit_code == 130 and "nothing to estimate" in result.output
    assert f"posecom run --resume --out {out}" in result.output  # tests/simulator/test_resume
    assert json.loads((out / "session.json").read_text())["stop_reason"] == "interrupted"


def _renderers():
    """Pids of the figure renderer processes alive on this machine."""
    pids = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                if b"posecom.report.figure_queue" in f.read():
                    pids.append(int(entry))
        except (OSError, ValueError):
            continue
    return pids


@pytest.mark.slow
@pytest.mark.parametrize("figures", [False, True])
def test_a_real_sigint_ends_the_process_cleanly(tmp_path, figures):
    import signal

    before = set(_renderers())  # another posecom on the machine may have its own
    out = tmp_path / "r"
    # The workspace's candidates, the signal after the first wrap: some 30 wraps, seconds of
    # margin on a loaded machine (12 wraps on the paper's box could end before it came). The
    # child gets SIGINT's default action back: a suite started in the background (`cmd &` in
    # a script) ignores SIGINT, and its children would inherit that.
    proc = subprocess.Popen([sys.executable, "-c", "from posecom.cli import main; main()",
                             "run", "--object", "sphere", "--max-wraps", "32", "--out", str(out),
                             *([] if figures else ["--no-figures"])], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.lstrip().startswith("5/" if figures else "1/"):  # figures from the 4th
            proc.send_signal(signal.SIGINT)
            break
    rest = proc.communicate(timeout=120)[0]
    assert proc.returncode == 130, "".join(lines) + rest
    assert "Traceback" not in rest and "interrupted after" in rest
    session = json.loads((out / "session.json").read_text())
    assert session["stop_reason"] == "interrupted"
    assert (out / "estimate.ply").exists()
    if figures:  # the renderer drew the finished iterations and is gone
        numbers = [it["iteration"] for it in session["iterations"]]
        drawn = sorted(int(p.stem[9:]) for p in (out / "figures").glob("estimate_[0-9]*"))
        assert drawn == [n for n in numbers if n >= 4] and drawn
        assert not set(_renderers()) - before


# --------------------------------------------------------------------------- posecom wrap
@pytest.mark.parametrize(("args", "fragments"), [
    (("--all", "--plane", 2), ("--all or --plane 2, not both",)),
    (("--all", "--tilt-min", -10), ("<= 90 (degrees", "got -10 and 50")),
    (("--all", "--tilt-min", 60, "--tilt-max", 50), ("(degrees", "got 60 and 50")),
    (("--all", "--tilt-max", "nan"), ("(degrees",)),
    (("--all", "--planes", 0), ("--planes must be a positive",)),
    (("--plane", -1), ("--plane must be in 0..5",)),
    (("--direction", "up"), ("Invalid value for '--direction'",)),
])
def test_wrap_refuses(run, tmp_path, args, fragments):
    refused(run("wrap", "--object", "sphere", "--out", tmp_path / "w", *args), *fragments)


def test_wrap_with_the_paper_robot_says_it_touched_nothing(run, tmp_path):
    result = run("wrap", "--object", "sphere", "--plane", 2, "--direction", "ccw", "--config",
                 "paper", "--no-figures", "--out", tmp_path / "w")
    assert result.exit_code == 0 and "warning: no wrap touched the object" in result.output


def test_wrap_writes_a_folder_per_object_and_keeps_it(run, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ("wrap", "--plane", 2, "--direction", "ccw", "--no-figures")
    for name in ("sphere", "apple"):
        assert run(*args, "--object", name).exit_code == 0
        assert (tmp_path / "out" / name / "wraps.json").exists()
    refused(run(*args, "--object", "sphere"), "already holds a run")
    assert run(*args, "--object", "sphere", "--overwrite").exit_code == 0


# --------------------------------------------------------------------------- evaluate
def test_evaluate_help_explains_the_metrics(run):
    result = run("evaluate", "--help")
    for word in ("Chamfer", "F-score", "precision", "recall", "IoU", "Table 2", "ground truth"):
        assert word in result.output


def test_evaluate_says_recorded_data_have_no_ground_truth(run, tmp_path, wraps_doc):
    doc = copy.deepcopy(wraps_doc)
    del doc["object"]  # a real robot's file: no simulated object
    path = tmp_path / "real.json"
    path.write_text(json.dumps(doc))
    assert run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures") \
        .exit_code == 0
    line = refused(run("evaluate", tmp_path / "e"), "no ground truth", "recorded data")
    assert "cannot read mesh" not in line


@pytest.mark.parametrize("make", [lambda d: None, lambda d: (d / "session.json").write_text("[]")])
def test_evaluate_refuses_a_folder_that_is_not_a_run(run, tmp_path, make):
    make(tmp_path)
    refused(run("evaluate", tmp_path), "posecom run")


# --------------------------------------------------------------------------- Python API
@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"seed": -1}, "seed must be"),
    ({"seed": 1.5}, "seed must be"),
    ({"max_wraps": 2}, "below the initial planes"),
    ({"offset": 0.5}, "offset 0.5 m"),
    ({"offset": NAN}, "offset must be a positive"),
    ({"grid_step": -1.0}, "grid step"),
])
def test_session_settings_refuse(kwargs, fragment):
    with pytest.raises(ConfigError, match=fragment):
        SessionSettings(**kwargs)


def test_resource_guards_are_quick_and_name_memory_and_time(default_spec):
    start = time.perf_counter()
    with pytest.raises(ResourceError, match=r"90,000 training points: the exact GPIS needs .* GB "
                                            r"and about .* per fit"):
        budget.check_training_points(90_000, "fix", model="exact")
    budget.check_training_points(40_000, "fix")  # the sparse GPIS takes it
    with pytest.raises(ResourceError, match=r"sparse GPIS needs .* GB"):
        budget.check_training_points(10 ** 8, "fix")
    with pytest.raises(ResourceError, match=r"local-expert GPIS needs .* GB"):
        budget.check_training_points(10 ** 7, "fix", model="local")
    with pytest.raises(ResourceError, match="taxel_spacing >="):
        budget.check_taxels(default_spec.replace(taxel_spacing=1e-6))
    assert time.perf_counter() - start < 1
    budget.check_training_points(1500, "fix")  # a session's size passes
    budget.check_session(default_spec, SessionSettings(), 32)  # the defaults pass


def test_region_points_are_counted_as_made():
    from posecom.gpis.data import REGION_POINT_SPACING, region_points

    for region in ([[0, 0.1], [0, 0.1], [0, 0.08]], [[0, 0.12], [0, 0.12], [0, 0.1]],
                   [[-0.1, 0.1], [0, 0.05], [0, 0.3]]):
        assert budget.region_point_count(region, REGION_POINT_SPACING) == \
            len(region_points(region))


def test_a_session_stops_before_a_fit_beyond_the_budget(scene_objects, default_spec,
                                                        monkeypatch):
    from posecom.simulator.session import simulated_session

    monkeypatch.setattr(budget, "max_training_points", lambda model="auto": 100)
    with pytest.raises(ResourceError, match="stopped after 2 wraps"):
        simulated_session(scene_objects("sphere"), default_spec,
                          SessionSettings(region="paper", max_wraps=4))


def test_read_wraps_raises_data_error_only(tmp_path, wraps_doc):
    doc = copy.deepcopy(wraps_doc)
    doc["wraps"][0]["contacts"][3]["point"][0] = NAN
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=r"wraps\[0\]\.contacts\[3\]\.point: NaN"):
        read_wraps(path)
    _, observations = read_wraps(_write(tmp_path / "ok.json", wraps_doc))
    assert [o.key for o in observations] == list(WRAP_KEYS)


def test_a_flat_mesh_is_refused_in_python(tmp_path):
    from posecom.scene.objects import load_mesh

    with pytest.raises(MeshError, match="flat"):
        load_mesh(_mesh_file(tmp_path, "grid.obj", *_tilted_grid()))
    assert math.isfinite(load_mesh(_mesh_file(tmp_path, "box.obj", _box().vertices,
                                              _box().faces)).mesh.volume)


def test_the_readme_examples_keep_their_results_apart():
    """Every `posecom run`/`wrap` line of the README writes its own folder (the quick start's
    runs/apple included), unless it says --overwrite or --resume (which continues one)."""
    import re
    import shlex
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    folders = ["runs/apple"]  # the quick start
    for line in re.findall(r"^posecom (?:run|wrap) .*$", text, flags=re.M):
        words = shlex.split(line.split("#")[0])
        if "--overwrite" in words or "--resume" in words:
            continue
        option = {w: words[i + 1] for i, w in enumerate(words[:-1]) if w.startswith("--")}
        name = option.get("--object") or Path(option.get("--mesh", "apple")).stem
        folders.append(option.get("--out", f"{'runs' if words[1] == 'run' else 'out'}/{name}")
                       .rstrip("/"))
    assert len(folders) > 8 and len(set(folders)) == len(folders), folders


def test_evaluate_an_estimate_counts_its_wraps(run, tmp_path, wraps_doc):
    path = _write(tmp_path / "w.json", wraps_doc)  # simulated wraps: the sphere is known
    assert run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures") \
        .exit_code == 0
    result = run("evaluate", tmp_path / "e")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("sphere: 3 wraps")
