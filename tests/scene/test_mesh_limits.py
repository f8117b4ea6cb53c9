"""A mesh of too many faces is refused before the work on it; exports leave no partial file."""

import os

import numpy as np
import pytest
import trimesh

from posecom import budget
from posecom.errors import ConfigError, MeshError, ResourceError
from posecom.scene import objects
from posecom.scene.objects import (
    EXPORT_FORMATS,
    builtin_object,
    export_object,
    list_objects,
    load_mesh,
)

ICO = trimesh.creation.icosphere(subdivisions=2, radius=0.03)  # 320 faces


@pytest.fixture()
def limit(monkeypatch):
    """Set the face limit (no POSECOM_MAX_FACES from the environment)."""
    monkeypatch.delenv("POSECOM_MAX_FACES", raising=False)
    return lambda n: monkeypatch.setattr(budget, "MAX_MESH_FACES", n)


@pytest.mark.parametrize(("name", "file_type"), [
    ("s.ply", "ply"), ("a.ply", "ply_ascii"), ("s.stl", "stl"), ("a.stl", "stl_ascii"),
    ("s.obj", "obj"), ("s.off", "off")])
def test_the_face_count_is_read_from_the_file(tmp_path, name, file_type):
    path = tmp_path / name
    if file_type == "ply_ascii":
        path.write_bytes(trimesh.exchange.ply.export_ply(ICO, encoding="ascii"))
    else:
        ICO.export(path, file_type=file_type)
    assert budget.file_face_count(path) == 320


def test_formats_without_a_cheap_count_give_none(tmp_path):
    ICO.export(tmp_path / "s.glb")
    assert budget.file_face_count(tmp_path / "s.glb") is None


def test_an_obj_scan_counts_across_chunk_boundaries(tmp_path):
    path = tmp_path / "s.obj"
    ICO.export(path)
    for chunk in (1, 2, 3, 7, 1000):
        assert budget._count_marks(path, b"\nf ", chunk=chunk) == 320


@pytest.mark.parametrize("suffix", [".ply", ".stl", ".obj", ".off"])
def test_a_mesh_over_the_limit_is_refused_before_trimesh_reads_it(tmp_path, monkeypatch, limit,
                                                                  suffix):
    path = tmp_path / f"big{suffix}"
    ICO.export(path)
    limit(100)

    def not_read(*args, **kwargs):
        raise AssertionError("trimesh.load was called")

    monkeypatch.setattr(objects.trimesh, "load", not_read)
    with pytest.raises(ResourceError) as err:
        load_mesh(path)
    message = str(err.value)
    assert isinstance(err.value, ConfigError) and "\n" not in message
    for fragment in (f"mesh file {path} has 320 faces", "above the limit of 100",
                     "simplify_quadric_decimation", "MeshLab or Blender",
                     "POSECOM_MAX_FACES=320"):
        assert fragment in message, message


def test_other_formats_are_refused_right_after_reading(tmp_path, monkeypatch, limit):
    path = tmp_path / "big.glb"
    ICO.export(path)
    limit(100)

    def not_cleaned(*args, **kwargs):
        raise AssertionError("the mesh was cleaned")

    monkeypatch.setattr(objects, "_clean", not_cleaned)
    with pytest.raises(ResourceError, match="has 320 faces, above the limit of 100"):
        load_mesh(path)


def test_polygons_are_counted_as_the_triangles_they_make(tmp_path, limit):
    path = tmp_path / "cube.obj"  # 6 quads: 6 face lines, 12 triangles
    v = np.array([[x, y, z] for x in (0, 0.04) for y in (0, 0.04) for z in (0, 0.04)])
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    path.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v)
                    + "".join(f"f {a} {b} {c} {d}\n" for a, b, c, d in quads))
    assert budget.file_face_count(path) == 6
    limit(10)
    with pytest.raises(ResourceError, match="has 12 faces, above the limit of 10"):
        load_mesh(path)
    limit(12)
    assert len(load_mesh(path).faces) == 12


def test_the_limit_is_set_by_the_environment(tmp_path, monkeypatch):
    path = tmp_path / "s.ply"
    ICO.export(path)
    monkeypatch.setenv("POSECOM_MAX_FACES", "320")
    assert len(load_mesh(path).faces) == 320
    monkeypatch.setenv("POSECOM_MAX_FACES", "319")
    with pytest.raises(ResourceError, match="above the limit of 319"):
        load_mesh(path)
    monkeypatch.setenv("POSECOM_MAX_FACES", "1e6")
    with pytest.raises(ConfigError, match="POSECOM_MAX_FACES must be a whole number.*'1e6'"):
        load_mesh(path)


def test_the_default_limit_is_far_above_the_built_in_objects(monkeypatch):
    monkeypatch.delenv("POSECOM_MAX_FACES", raising=False)
    assert budget.max_mesh_faces() == 1_000_000
    largest = max(row.n_faces for row in list_objects() if row.n_faces is not None)
    assert largest > 5_000 and 50 * largest < budget.max_mesh_faces()


# --------------------------------------------------------------------------- export
@pytest.fixture(scope="module")
def vase():
    return builtin_object("vase")


@pytest.mark.parametrize("suffix", EXPORT_FORMATS)
def test_every_listed_format_is_written_and_reads_back(tmp_path, vase, suffix):
    path = tmp_path / f"vase{suffix}"
    export_object(vase, path)
    back = trimesh.load(path, force="mesh")
    assert len(back.faces) == len(vase.faces) == 9344
    np.testing.assert_allclose(back.bounds, vase.bounds, atol=1e-6)
    assert os.listdir(tmp_path) == [path.name]  # no temporary file left


@pytest.mark.parametrize(("name", "what"), [
    ("vase.xyz", ".xyz is not a mesh format posecom writes"),
    ("vase", "no extension"), ("vase.3mf", ".3mf is not a mesh format posecom writes"),
    ("vase.gltf", ".gltf is not a mesh format posecom writes")])
def test_an_unwritable_format_is_refused_before_a_file_exists(tmp_path, vase, name, what):
    with pytest.raises(MeshError) as err:
        export_object(vase, tmp_path / name)
    assert str(err.value) == (f"cannot write {tmp_path / name} ({what}); name the file with one "
                              f"of .stl, .obj, .ply, .off, .glb")
    assert os.listdir(tmp_path) == []


def test_a_failed_write_leaves_the_old_file_and_no_other(tmp_path, monkeypatch, vase):
    path = tmp_path / "vase.stl"
    path.write_text("old")

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", disk_full)  # (the module that writes uses os.replace)
    with pytest.raises(MeshError, match=r"cannot write .*vase.stl \(No space left on device\)"):
        export_object(vase, path)
    assert os.listdir(tmp_path) == ["vase.stl"] and path.read_text() == "old"


def test_a_missing_folder_is_named(tmp_path, vase):
    with pytest.raises(MeshError, match="No such file or directory.*writable folder"):
        export_object(vase, tmp_path / "no" / "vase.stl")
    assert os.listdir(tmp_path) == []
