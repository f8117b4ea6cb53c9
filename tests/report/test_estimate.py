import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh

from posecom.gpis.surface import Isosurface
from posecom.report.estimate import (
    plot_elevation,
    plot_estimate,
    plot_estimate_series,
    read_estimate_ply,
    std_colors,
    write_estimate_ply,
)

REGION = np.array([[0.04, 0.16], [-0.01, 0.11], [0.0, 0.1]])


def make_isosurface(subdivisions=2, std=None, empty=False):
    """A 4 cm icosphere resting above the table, std linear in x from 0 to 1 by default."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.04)
    vertices = sphere.vertices + np.array([0.1, 0.05, 0.05])
    faces = sphere.faces.astype(np.int64)
    if std is None:
        x = vertices[:, 0]
        std = (x - x.min()) / np.ptp(x)
    std = np.broadcast_to(np.asarray(std, dtype=np.float64), (len(vertices),)).copy()
    if empty:
        vertices, faces, std = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0)
    return Isosurface(vertices=vertices, faces=faces, std=std, grid_mean=np.zeros((2, 2, 2)),
                      region=REGION.copy(), step=0.004, spacing=np.full(3, 0.004))


def ply_header(path):
    data = path.read_bytes()
    return data[:data.index(b"end_header")].decode("ascii").splitlines()


def color_counts(path):
    """Numbers of clearly blue-dominant and red-dominant pixels of a PNG."""
    rgb = mpimg.imread(path)[..., :3].astype(np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = (b > 0.4) & (b > r + 0.25) & (b > g + 0.25)
    red = (r > 0.4) & (r > g + 0.25) & (r > b + 0.25)
    return int(blue.sum()), int(red.sum())


def test_ply_round_trip_is_exact(tmp_path):
    surface = make_isosurface()
    path = tmp_path / "estimate.ply"
    write_estimate_ply(surface, path)
    vertices, faces, std = read_estimate_ply(path)
    np.testing.assert_array_equal(vertices, surface.vertices)
    np.testing.assert_array_equal(faces, surface.faces)
    np.testing.assert_array_equal(std, surface.std)


def test_ply_header_declares_counts_and_std(tmp_path):
    surface = make_isosurface()
    path = tmp_path / "estimate.ply"
    write_estimate_ply(surface, path)
    header = ply_header(path)
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    assert f"element vertex {len(surface.vertices)}" in header
    assert f"element face {len(surface.faces)}" in header
    assert "property double std" in header
    assert {"property uchar red", "property uchar green", "property uchar blue"} <= set(header)
    # The file is exactly header + 35 bytes per vertex (4 doubles, 3 uchars) + 13 bytes per face.
    body = path.stat().st_size - len("\n".join(header + ["end_header"]).encode()) - 1
    assert body == 35 * len(surface.vertices) + 13 * len(surface.faces)


def test_ply_is_readable_by_trimesh_with_uncertainty_colors(tmp_path):
    surface = make_isosurface()
    path = tmp_path / "estimate.ply"
    write_estimate_ply(surface, path)
    mesh = trimesh.load(path, process=False)
    np.testing.assert_allclose(mesh.vertices, surface.vertices)
    np.testing.assert_array_equal(mesh.faces, surface.faces)
    colors = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(int)
    r, g, b = colors[np.argmin(surface.std)]
    assert b > r + 100 and b > g
    r, g, b = colors[np.argmax(surface.std)]
    assert r > b + 100 and r > g
    np.testing.assert_array_equal(colors, std_colors(surface.std))


def test_std_colors_clip_to_the_scale():
    colors = std_colors([0.0, 0.5, 2.0], vmin=0.0, vmax=1.0).astype(int)
    assert colors.shape == (3, 3) and colors.dtype == int
    np.testing.assert_array_equal(colors[2], std_colors([1.0], vmax=1.0)[0])
    assert colors[0, 2] > colors[0, 0] and colors[2, 0] > colors[2, 2]


def test_empty_isosurface_writes_a_valid_empty_ply(tmp_path):
    path = tmp_path / "empty.ply"
    write_estimate_ply(make_isosurface(empty=True), path)
    header = ply_header(path)
    assert "element vertex 0" in header and "element face 0" in header
    vertices, faces, std = read_estimate_ply(path)
    assert vertices.shape == (0, 3) and faces.shape == (0, 3) and std.shape == (0,)


def test_ply_rejects_bad_faces(tmp_path):
    surface = make_isosurface()
    bad = Isosurface(vertices=surface.vertices, faces=surface.faces + len(surface.vertices),
                     std=surface.std, grid_mean=surface.grid_mean, region=surface.region,
                     step=surface.step, spacing=surface.spacing)
    with pytest.raises(ValueError, match="face indices"):
        write_estimate_ply(bad, tmp_path / "bad.ply")


def test_plot_estimate_shows_low_std_blue_and_high_std_red(tmp_path):
    gradient = tmp_path / "gradient.png"
    plot_estimate(make_isosurface(), gradient, title="std linear in x", vmax=1.0)
    assert gradient.stat().st_size > 10_000
    blue, red = color_counts(gradient)
    # The colorbar has a fixed share of both; a uniform std shows the rest of the image.
    low, high = tmp_path / "low.png", tmp_path / "high.png"
    plot_estimate(make_isosurface(std=0.0), low, vmax=1.0)
    plot_estimate(make_isosurface(std=1.0), high, vmax=1.0)
    low_blue, low_red = color_counts(low)
    high_blue, high_red = color_counts(high)
    assert red > low_red + 2000 and blue > high_blue + 800
    assert low_blue > blue + 2000 and high_red > red + 2000


def test_fixed_vmax_shares_the_color_scale(tmp_path):
    wide = tmp_path / "wide.png"
    plot_estimate(make_isosurface(), wide, vmax=10.0)
    tight = tmp_path / "tight.png"
    plot_estimate(make_isosurface(), tight, vmax=1.0)
    # On a 0-10 scale a std of at most 1 is all blue: the red left is the colorbar's.
    assert color_counts(wide)[1] < color_counts(tight)[1] / 2


def test_plot_estimate_with_points_and_views(tmp_path):
    surface = make_isosurface()
    rng = np.random.default_rng(0)
    points = surface.vertices[rng.choice(len(surface.vertices), 40)]
    kinds = np.array(["contact"] * 20 + ["arm"] * 10 + ["above"] * 5 + ["below"] * 5)
    path = tmp_path / "points.png"
    plot_estimate(surface, path, points=points, point_kinds=kinds, views=((25, -60), (25, 120)))
    height, width = mpimg.imread(path).shape[:2]
    assert width > 1.5 * height
    with pytest.raises(ValueError, match="one kind per point"):
        plot_estimate(surface, tmp_path / "bad.png", points=points, point_kinds=kinds[:3])


def test_empty_isosurface_plots_without_raising(tmp_path):
    path = tmp_path / "empty.png"
    plot_estimate(make_isosurface(empty=True), path, points=np.zeros((2, 3)),
                  point_kinds=["contact", "arm"])
    assert path.stat().st_size > 10_000


def test_series_and_elevation_write_files(tmp_path):
    series = tmp_path / "series.png"
    plot_estimate_series([make_isosurface(1), make_isosurface(2), make_isosurface(empty=True)],
                         ["(a) 2 wraps", "(b) 4 wraps", "(c) 6 wraps"], series)
    height, width = mpimg.imread(series).shape[:2]
    assert width > 2.5 * height
    with pytest.raises(ValueError, match="one label per isosurface"):
        plot_estimate_series([make_isosurface()], ["a", "b"], tmp_path / "bad.png")
    surface = make_isosurface()
    elevation = tmp_path / "elevation.png"
    plot_elevation(surface.vertices, surface.faces, elevation, title="sphere")
    assert elevation.stat().st_size > 10_000
    blue, red = color_counts(elevation)
    assert red < 500  # viridis has no red
    plot_elevation(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), tmp_path / "none.png")
    assert (tmp_path / "none.png").exists()
