"""Built-in objects, mesh loading and placement checks."""

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from posecom.errors import ConfigError, MeshError, MissingDependencyError
from posecom.scene import objects
from posecom.scene.objects import (
    BUILTIN_OBJECTS,
    DEFAULT_OBJECT,
    SceneObject,
    builtin_object,
    export_object,
    fit_limits,
    list_objects,
    load_mesh,
    place_on_table,
)
from posecom.scene.placement import check_placement

HAS_PYBULLET = importlib.util.find_spec("pybullet_data") is not None
NEEDS_PYBULLET = pytest.mark.skipif(not HAS_PYBULLET, reason='pybullet not installed: '
                                    'pip install "posecom[bunny]" to test the bunny')
STANFORD = Path(__file__).resolve().parents[3] / "shared" / "meshes" / "stanford-bunny.obj"
if not STANFORD.is_file():
    STANFORD = Path("/work/shared/meshes/stanford-bunny.obj")
WATERTIGHT = ("sphere", "bottle", "pentagon", "vase", "apple")
AVAILABLE = [n for n in BUILTIN_OBJECTS if n != "bunny" or HAS_PYBULLET]
TOL = 1e-12


@pytest.fixture(scope="module")
def builtins():
    return {name: builtin_object(name) for name in AVAILABLE}


def assert_within_limits(obj):
    lo, hi, max_height = fit_limits()
    b = obj.bounds
    assert np.all(np.isfinite(obj.vertices))
    assert abs(b[0, 2]) <= TOL, f"{obj.name} min z {b[0, 2]}"
    assert np.all(b[0, :2] >= lo - TOL) and np.all(b[1, :2] <= hi + TOL), b
    assert b[1, 2] - b[0, 2] <= max_height + TOL
    assert np.min(np.linalg.norm(obj.vertices, axis=1)) >= 0.02


def test_names_and_default():
    assert BUILTIN_OBJECTS == ("bottle", "apple", "sphere", "bunny", "pentagon", "vase")
    assert DEFAULT_OBJECT == "apple"
    lo, hi, h = fit_limits()
    np.testing.assert_allclose([*lo, *hi, h], [0.02, 0.02, 0.08, 0.08, 0.075])
    with pytest.raises(ConfigError, match="bottle, apple, sphere, bunny, pentagon, vase"):
        builtin_object("teapot")


@pytest.mark.parametrize("name", AVAILABLE)
def test_builtin_stands_on_table_within_limits(builtins, name):
    obj = builtins[name]
    assert isinstance(obj, SceneObject) and obj.name == name and obj.source == f"builtin:{name}"
    assert_within_limits(obj)
    assert len(obj.faces) >= 900 and obj.description
    centre = (obj.bounds[0, :2] + obj.bounds[1, :2]) / 2
    np.testing.assert_allclose(centre, [0.05, 0.05], atol=0.004)
    assert obj.extents.shape == (3,) and obj.bounds.shape == (2, 3)
    assert obj.transform.shape == (4, 4) and not obj.transform.flags.writeable
    assert obj.distance is obj.distance  # built once, cached
    np.testing.assert_array_equal(obj.distance.vertices, obj.vertices)


@pytest.mark.parametrize("name", WATERTIGHT)
def test_closed_builtins_are_watertight(builtins, name):
    mesh = builtins[name].mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0  # outward normals


def test_sizes_are_as_specified(builtins):
    sphere = builtins["sphere"]
    np.testing.assert_allclose(sphere.extents, 0.06, atol=1e-9)
    r = np.linalg.norm(sphere.vertices - [0.05, 0.05, 0.03], axis=1)
    np.testing.assert_allclose(r, 0.03, atol=1e-12)
    np.testing.assert_allclose(builtins["pentagon"].extents[2], 0.06, atol=1e-12)
    circum = np.hypot(*(builtins["pentagon"].vertices[:, :2] - 0.05).T)
    assert circum.max() == pytest.approx(0.03, abs=1e-12)
    assert builtins["bottle"].extents[2] == pytest.approx(0.075)
    assert 0.05 <= builtins["apple"].extents[2] <= 0.07


def test_apple_has_a_stalk_above_the_top_dimple(builtins):
    apple = builtins["apple"]
    z_top = apple.bounds[1, 2]
    top = apple.vertices[apple.vertices[:, 2] > z_top - 0.003]
    radial = np.hypot(*(top[:, :2] - 0.05).T)
    assert radial.max() < 0.01  # only the thin stalk reaches the top
    assert np.ptp(top[:, 0]) > 0.002  # the stalk is tilted (its tip is off the axis)
    # looking down the axis, the stalk is met first
    hit, t, _ = apple.distance.ray_first_hit([[0.05, 0.05, 0.2]], [[0.0, 0.0, -1.0]])
    assert hit[0] and 0.2 - t[0] > apple.bounds[1, 2] - 0.015


def test_vase_is_hollow_and_open(builtins):
    vase = builtins["vase"]
    cavity = [0.05, 0.05, 0.04]
    r_in = np.hypot(*(vase.vertices[:, :2] - 0.05).T)
    wall_r = np.median(r_in[np.abs(vase.vertices[:, 2] - 0.04) < 0.002])
    inside = vase.distance.contains([cavity, [0.05 + wall_r - 0.0015, 0.05, 0.04]])
    assert inside.tolist() == [False, True]  # the cavity is outside, the wall inside
    hit, t, _ = vase.distance.ray_first_hit([[0.05, 0.05, 0.2]], [[0.0, 0.0, -1.0]])
    assert hit[0] and 0.2 - t[0] < 0.02  # looking down the axis, the floor is seen first
    assert vase.distance.distance([cavity])[0] > 0.01  # room for the arm inside


def test_list_objects_rows():
    rows = list_objects()
    assert [r.name for r in rows] == list(BUILTIN_OBJECTS)
    for row in rows:
        name, description, extents, n_faces = row
        assert description
        if name == "bunny" and not HAS_PYBULLET:
            assert extents is None and "posecom[bunny]" in description
        else:
            assert extents.shape == (3,) and n_faces > 0


@NEEDS_PYBULLET
def test_bunny_from_pybullet(builtins):
    bunny = builtins["bunny"]
    assert bunny.mesh.is_watertight
    # turned z-up: the ears make it taller than wide, and it is longest front to back
    width, length, height = sorted(bunny.extents[:2]) + [bunny.extents[2]]
    assert height > width and length == pytest.approx(0.06)


def test_bunny_without_pybullet_says_what_to_install(monkeypatch):
    import builtins as py_builtins

    real_import = py_builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "pybullet_data":
            raise ImportError("No module named 'pybullet_data'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(py_builtins, "__import__", fake_import)
    with pytest.raises(MissingDependencyError, match=r'pip install "posecom\[bunny\]"'):
        builtin_object("bunny")
    row = [r for r in list_objects() if r.name == "bunny"][0]
    assert row.extents is None and "posecom[bunny]" in row.description


# --------------------------------------------------------------------------- load_mesh
def write_box(path, extents=(0.3, 0.5, 0.2), offset=(1.0, -2.0, 0.5)):
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(offset)
    box.export(path)
    return path


@pytest.mark.parametrize("options", [
    {"scale": 0.1},
    {"y_up": True},
    {"fit_region": True},
    {"recentre": True},
    {"y_up": True, "scale": 0.5, "fit_region": True, "recentre": True},
])
def test_transform_round_trip(tmp_path, options):
    path = write_box(tmp_path / "box.ply")
    obj = load_mesh(path, **options)
    source = trimesh.load(path)
    expected = trimesh.transform_points(source.vertices, obj.transform)
    np.testing.assert_allclose(obj.vertices, expected, rtol=0, atol=1e-12)
    assert obj.source == str(path.resolve()) and obj.name == "box"
    if options.get("fit_region") and options.get("recentre"):
        assert_within_limits(obj)
        check_placement(obj)


def test_y_up_turns_the_tall_axis_into_z(tmp_path):
    path = write_box(tmp_path / "tall.obj", extents=(0.02, 0.06, 0.03), offset=(0, 0, 0))
    obj = load_mesh(path, y_up=True)
    np.testing.assert_allclose(obj.extents, [0.02, 0.03, 0.06], atol=1e-12)
    np.testing.assert_allclose(obj.transform[:3, :3] @ [0, 1, 0], [0, 0, 1])


def test_fit_region_scales_to_the_limit_and_recentre_places(tmp_path):
    path = write_box(tmp_path / "small.obj", extents=(0.01, 0.02, 0.005), offset=(3, 3, 3))
    obj = load_mesh(path, fit_region=True, recentre=True, name="tiny")
    assert obj.name == "tiny"
    np.testing.assert_allclose(obj.extents, [0.03, 0.06, 0.015], atol=1e-12)  # y is binding
    np.testing.assert_allclose(obj.bounds, [[0.035, 0.02, 0.0], [0.065, 0.08, 0.015]],
                               atol=1e-12)
    tall = load_mesh(write_box(tmp_path / "tall.stl", extents=(0.01, 0.01, 1.0)),
                     fit_region=True, recentre=True)
    assert tall.extents[2] == pytest.approx(0.075)


def test_load_mesh_places_on_the_table_by_default(tmp_path):
    path = write_box(tmp_path / "box.obj", extents=(0.04, 0.06, 0.03), offset=(1.0, -2.0, 0.5))
    obj = load_mesh(path)
    np.testing.assert_allclose(obj.bounds, [[0.03, 0.02, 0.0], [0.07, 0.08, 0.03]], atol=1e-12)
    raw = load_mesh(path, recentre=False)  # the file's coordinates
    np.testing.assert_allclose(raw.bounds, [[0.98, -2.03, 0.485], [1.02, -1.97, 0.515]],
                               atol=1e-12)


@pytest.mark.parametrize(("extents", "centre"), [
    ((0.06, 0.06, 0.05), (0.05, 0.05)),    # built-in size: (0.05, 0.05) as before
    ((0.10, 0.10, 0.25), (0.07, 0.07)),    # a 10 cm can keeps 2 cm from the base axis
    ((0.02, 0.12, 0.05), (0.05, 0.08)),    # each axis on its own
])
def test_place_on_table(extents, centre):
    v = trimesh.creation.box(extents=extents).vertices + [-0.3, 0.2, -1.0]
    T = place_on_table(v)
    np.testing.assert_array_equal(T[:3, :3], np.eye(3))
    placed = v + T[:3, 3]
    lo, hi = placed.min(axis=0), placed.max(axis=0)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, centre, atol=1e-12)
    assert lo[2] == pytest.approx(0.0, abs=1e-12) and np.all(lo[:2] >= 0.02 - 1e-12)
    for obj in ("bottle", "apple", "sphere", "vase"):  # built-ins: symmetric footprints stay put
        np.testing.assert_allclose(place_on_table(builtin_object(obj).vertices)[:3, 3], 0,
                                   atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        place_on_table(np.zeros((0, 3)))


def test_scene_files_are_concatenated(tmp_path):
    scene = trimesh.Scene([trimesh.creation.box(extents=(0.02, 0.02, 0.02)),
                           trimesh.creation.icosphere(radius=0.01).apply_translation([0.05, 0, 0])])
    path = tmp_path / "two.glb"
    scene.export(path)
    obj = load_mesh(path)
    assert len(obj.faces) == 12 + 1280 and obj.extents[0] == pytest.approx(0.07)


def test_duplicates_and_unreferenced_vertices_are_cleaned_silently(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 9 9 9\nv 0 0 0\n"
            "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 2 3 4\nf 6 3 2\n")
    path = tmp_path / "dirty.obj"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obj = load_mesh(path)
    assert len(obj.vertices) == 4 and len(obj.faces) == 4
    assert obj.mesh.is_watertight


@pytest.mark.parametrize(("name", "content", "message"), [
    ("empty.obj", "", "empty"),
    ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n", "NaN"),
    ("cloud.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    ("cloud.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                  "property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
     "no faces"),
    ("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n", "degenerate"),
    ("junk.xyz123", "hello", "cannot read"),
])
def test_bad_files_raise_one_line_mesh_errors(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(MeshError, match=message) as info:
        load_mesh(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_missing_file_and_bad_scale(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "nope.stl")
    path = write_box(tmp_path / "box.stl")
    for scale in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="scale"):
            load_mesh(path, scale=scale)


# --------------------------------------------------------------------------- placement
def placed_box(tmp_path, extents, offset, name="box.stl"):
    """A box where the file puts it (``recentre=False``), to test placements that fail."""
    return load_mesh(write_box(tmp_path / name, extents=extents, offset=offset), recentre=False)


def test_check_placement(tmp_path, builtins):
    for obj in builtins.values():
        assert check_placement(obj) > 0.02
    far = placed_box(tmp_path, (0.04, 0.04, 0.04), (10.05, 0.05, 0.02))
    with pytest.raises(MeshError, match="out of reach.*4 cm across and stands too far: "
                                        "--recentre"):
        check_placement(far)  # a tabletop size, not a matter of units
    huge = placed_box(tmp_path, (0.5, 0.5, 0.8), (10.05, 0.05, 0.4), name="huge.stl")
    with pytest.raises(MeshError, match="out of reach.*a file in inches needs --scale"):
        check_placement(huge)
    straddling = placed_box(tmp_path, (0.04, 0.04, 0.04), (0.0, 0.0, 0.02))
    with pytest.raises(MeshError, match="intersects"):
        check_placement(straddling)
    enclosing = placed_box(tmp_path, (0.2, 0.2, 0.2), (0.0, 0.0, 0.1))
    with pytest.raises(MeshError, match="intersects"):  # base deep inside: distance alone is 0.09
        check_placement(enclosing, base_point=(0.0, 0.0, 0.09), clearance=0.01)
    near = placed_box(tmp_path, (0.02, 0.02, 0.02), (0.02, 0.0, 0.01))
    with pytest.raises(MeshError, match="within 0.02 m"):
        check_placement(near)
    below = placed_box(tmp_path, (0.04, 0.04, 0.04), (0.05, 0.05, -0.03))
    with pytest.raises(MeshError, match="below the table.*--recentre"):
        check_placement(below)
    assert check_placement(load_mesh(write_box(tmp_path / "b.stl", (0.04, 0.04, 0.04),
                                               (0.05, 0.05, -0.03)), recentre=True)) > 0.02


# --------------------------------------------------------------------------- export
@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_export_round_trip(tmp_path, builtins, suffix):
    obj = builtins["apple"]
    path = tmp_path / f"apple{suffix}"
    export_object(obj, path)
    back = load_mesh(path, recentre=False)
    assert len(back.faces) == len(obj.faces)
    atol = 1e-12 if suffix == ".obj" else 1e-8  # binary STL and PLY store float32
    assert len(back.vertices) == len(obj.vertices)
    gap, _ = cKDTree(obj.vertices).query(back.vertices)
    assert gap.max() <= atol
    gap, _ = cKDTree(back.vertices).query(obj.vertices)
    assert gap.max() <= atol


def test_export_bad_extension(tmp_path, builtins):
    with pytest.raises(MeshError, match="cannot write"):
        export_object(builtins["sphere"], tmp_path / "sphere.nope")


@pytest.mark.skipif(not STANFORD.is_file(), reason=f"Stanford bunny test mesh not found at "
                    f"{STANFORD} (shared/meshes); the product does not need it")
def test_stanford_bunny_fits():
    obj = load_mesh(STANFORD, y_up=True, fit_region=True, recentre=True)
    assert len(obj.faces) > 60_000 and not obj.mesh.is_watertight
    assert_within_limits(obj)
    assert obj.extents[2] > 0.05  # upright: ears up, height close to its length
    check_placement(obj)
    assert objects.SurfaceDistance is type(obj.distance)
