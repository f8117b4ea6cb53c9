"""What a new-user trial found on the command line: each case ends as one line, nothing left."""

import os

import pytest
import trimesh

from posecom import budget


def one_error(result):
    """The single ``error:`` line of a refused command (exit status 2)."""
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    return lines[0]


@pytest.mark.parametrize(("name", "what"), [
    ("vase.xyz", ".xyz is not a mesh format posecom writes"), ("vase", "no extension")])
def test_export_to_a_format_it_cannot_write_leaves_no_file(run, tmp_path, name, what):
    line = one_error(run("objects", "--export", "vase", tmp_path / name))
    assert line == (f"error: cannot write {tmp_path / name} ({what}); name the file with one of "
                    f".stl, .obj, .ply, .off, .glb")
    assert os.listdir(tmp_path) == []


def test_export_of_an_unknown_object_lists_the_built_ins(run, tmp_path):
    line = one_error(run("objects", "--export", "teapot", tmp_path / "t.stl"))
    assert line == ("error: unknown object 'teapot'; --export takes a built-in object: bottle, "
                    "apple, sphere, bunny, pentagon, vase")
    assert os.listdir(tmp_path) == []


def test_export_to_off_writes_the_placed_mesh(run, tmp_path):
    path = tmp_path / "vase.off"
    result = run("objects", "--export", "vase", path)
    assert result.exit_code == 0 and result.output == f"wrote {path}\n"
    mesh = trimesh.load(path)
    assert len(mesh.faces) == 9344 and mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("direction", "header"), [(("--direction", "ccw"), "; 1 wrap -> "),
                                                   ((), "; 2 wraps -> ")])
def test_wrap_counts_its_wraps_in_words(run, tmp_path, direction, header):
    out = tmp_path / "w"
    result = run("wrap", "--object", "sphere", "--plane", 2, *direction, "--no-figures",
                 "--out", out)
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert first.endswith(f"{header}{out}/") and "1 wraps" not in first, first


def test_a_robot_file_in_millimetres_is_blamed_not_the_object(run, tmp_path):
    config = tmp_path / "robot.toml"
    config.write_text("radius = 2.5\n")
    line = one_error(run("wrap", "--object", "apple", "--plane", 2, "--config", config,
                         "--no-figures", "--out", tmp_path / "w"))
    assert line.startswith(f"error: {config}: radius 2.5 m is not a continuum arm's (plausible "
                           f"0.0005 to 0.05 m"), line
    assert "intersects" not in line and not (tmp_path / "w").exists()


def test_a_mesh_over_the_face_limit_is_refused_in_one_line(run, tmp_path, monkeypatch):
    monkeypatch.delenv("POSECOM_MAX_FACES", raising=False)
    monkeypatch.setattr(budget, "MAX_MESH_FACES", 1000)
    path = tmp_path / "big.ply"
    trimesh.creation.icosphere(subdivisions=3, radius=0.03).export(path)  # 1,280 faces
    line = one_error(run("wrap", "--mesh", path, "--plane", 2, "--direction", "ccw",
                         "--no-figures", "--out", tmp_path / "w"))
    assert line.startswith(f"error: mesh file {path} has 1,280 faces, above the limit of 1,000 ")
    assert line.endswith("or raise the limit with POSECOM_MAX_FACES=1280")
    assert not (tmp_path / "w").exists()
    monkeypatch.setenv("POSECOM_MAX_FACES", "1280")
    result = run("wrap", "--mesh", path, "--plane", 2, "--direction", "ccw", "--no-figures",
                 "--out", tmp_path / "w")
    assert result.exit_code == 0 and "1/1 complete" in result.output, result.output
