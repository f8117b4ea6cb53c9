"""SurfaceDistance against the brute-force reference and closed forms."""

import numpy as np
import pytest
import trimesh

from posecom.errors import MeshError
from posecom.scene.geometry import (
    SurfaceDistance,
    closest_points_bruteforce,
    revolve,
    triangle_normals,
)


def random_soup(seed, n_vertices=40, n_faces=60):
    """A random, non-manifold triangle soup in the unit cube (no repeated index in a face)."""
    rng = np.random.default_rng(seed)
    v = rng.random((n_vertices, 3))
    f = np.array([rng.choice(n_vertices, 3, replace=False) for _ in range(n_faces)])
    return v, f


def bumpy_sphere(seed):
    """A closed icosphere with randomly perturbed vertices."""
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(subdivisions=2)
    return m.vertices * rng.uniform(0.8, 1.2, (len(m.vertices), 1)), m.faces


def point_triangle_distance(p, tri):
    """Distance from points (m, 3) to one triangle (3, 3), by the brute-force reference."""
    return closest_points_bruteforce(tri, [[0, 1, 2]], p)[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("mesh", ["soup", "sphere"])
def test_matches_bruteforce(seed, mesh):
    v, f = random_soup(seed) if mesh == "soup" else bumpy_sphere(seed)
    rng = np.random.default_rng(100 + seed)
    points = rng.uniform(-1.5, 1.5, (400, 3)) if mesh == "sphere" else rng.uniform(-0.3, 1.3,
                                                                                   (400, 3))
    d, c, face = SurfaceDistance(v, f).query(points)
    d_ref, c_ref, _ = closest_points_bruteforce(v, f, points)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-10)
    # the reported closest point is at the reported distance and lies on the reported face
    np.testing.assert_allclose(np.linalg.norm(c - points, axis=1), d, rtol=0, atol=1e-10)
    on_face = [point_triangle_distance(c[i:i + 1], v[f[face[i]]])[0] for i in range(len(c))]
    np.testing.assert_allclose(on_face, 0.0, atol=1e-10)
    # closest points are unique for generic points, so they agree with the reference
    np.testing.assert_allclose(c, c_ref, rtol=0, atol=1e-9)


def test_bruteforce_regions_on_one_triangle():
    """Ericson's seven regions, each checked against a hand-computed closest point."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    points = np.array([[-1, -1, 1], [2, -0.5, 0], [-0.5, 2, 3], [0.5, -1, 0], [-1, 0.5, 0],
                       [1, 1, 0], [0.2, 0.3, -2]], dtype=float)
    expected = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0, 0], [0, 0.5, 0],
                         [0.5, 0.5, 0], [0.2, 0.3, 0]], dtype=float)
    d, c, _ = closest_points_bruteforce(tri, [[0, 1, 2]], points)
    np.testing.assert_allclose(c, expected, atol=1e-15)
    np.testing.assert_allclose(d, np.linalg.norm(points - expected, axis=1), atol=1e-15)


def box_distance(p, half):
    """Closed-form unsigned distance from points to the surface of an axis-aligned box."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = -np.max(q, axis=1)
    return np.where(np.any(q > 0, axis=1), outside, inside)


def test_unit_cube_closed_form():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    sd = SurfaceDistance(box.vertices, box.faces)
    rng = np.random.default_rng(5)
    points = rng.uniform(-2, 2, (2000, 3))
    np.testing.assert_allclose(sd.distance(points), box_distance(points, 0.5), atol=1e-12)
    # face, edge and corner regions explicitly
    d, c, _ = sd.query([[0.2, 0.1, 1.5], [1.5, 1.5, 0.0], [1.5, 1.5, 1.5], [0.0, 0.0, 0.1]])
    np.testing.assert_allclose(d, [1.0, np.sqrt(2.0), np.sqrt(3.0), 0.4], atol=1e-12)
    np.testing.assert_allclose(c[2], [0.5, 0.5, 0.5], atol=1e-12)


def test_icosphere_within_polygonal_error():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    sd = SurfaceDistance(sphere.vertices, sphere.faces)
    tri = sphere.triangles
    inradius = np.min(np.abs(np.sum(sd.face_normals * tri[:, 0], axis=1)))
    assert 0.99 < inradius < 1.0
    rng = np.random.default_rng(6)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rho = rng.uniform(1.05, 3.0, 500)
    d = sd.distance(u * rho[:, None])
    assert np.all(d >= rho - 1.0 - 1e-12)
    assert np.all(d <= rho - inradius + 1e-12)


def test_face_normals_unit_and_outward():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    sd = SurfaceDistance(sphere.vertices, sphere.faces)
    n = sd.face_normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(n * sphere.triangles_center, axis=1) > 0)
    np.testing.assert_allclose(n, sphere.face_normals, atol=1e-12)
    zero = triangle_normals([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]])
    np.testing.assert_array_equal(zero, 0.0)


def test_empty_and_bad_queries():
    box = trimesh.creation.box()
    sd = SurfaceDistance(box.vertices, box.faces)
    d, c, f = sd.query(np.zeros((0, 3)))
    assert d.shape == (0,) and c.shape == (0, 3) and f.shape == (0,) and f.dtype == np.int64
    assert sd.min_distance(np.zeros((0, 3))) == np.inf
    assert sd.distance(np.zeros((0, 3))).shape == (0,)
    for bad in ([1.0, 2.0, 3.0], np.zeros((4, 2)), [[np.nan, 0.0, 0.0]]):
        with pytest.raises(ValueError, match="Expected"):
            sd.query(bad)


def test_storage_is_contiguous_and_queries_accept_any_layout():
    box = trimesh.creation.box()
    sd = SurfaceDistance(np.asfortranarray(box.vertices), box.faces.astype(np.int32))
    assert sd.vertices.flags.c_contiguous and sd.vertices.dtype == np.float64
    assert sd.faces.flags.c_contiguous and sd.faces.dtype == np.int64
    assert not sd.vertices.flags.writeable and not sd.faces.flags.writeable
    p = np.random.default_rng(1).uniform(-1, 1, (7, 6))[:, ::2]  # strided view
    np.testing.assert_allclose(sd.distance(p), box_distance(p, 0.5), atol=1e-12)
    assert sd.min_distance(p) == pytest.approx(box_distance(p, 0.5).min(), abs=1e-12)
    assert sd.n_faces == 12


def test_bad_meshes_raise_mesh_error():
    with pytest.raises(MeshError, match="no triangles"):
        SurfaceDistance(np.eye(3), np.zeros((0, 3), dtype=int))
    with pytest.raises(MeshError, match="NaN"):
        SurfaceDistance([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]])
    with pytest.raises(MeshError, match="out of range"):
        SurfaceDistance(np.eye(3), [[0, 1, 3]])


def test_open_mesh_inside_test_and_rays():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    sd = SurfaceDistance(box.vertices, box.faces)
    assert sd.contains([[0, 0, 0], [0.4, -0.4, 0.4], [0.6, 0, 0]]).tolist() == [True, True, False]
    hit, t, face = sd.ray_first_hit([[0, 0, 3.0], [5, 5, 5]], [[0, 0, -1.0], [0, 0, -1.0]])
    assert hit.tolist() == [True, False]
    assert t[0] == pytest.approx(2.5) and t[1] == np.inf and face[1] == -1
    # remove the two top triangles: an open box still answers distances (unsigned)
    top = np.flatnonzero(box.triangles_center[:, 2] > 0.49)
    assert len(top) == 2
    keep = np.setdiff1d(np.arange(12), top)
    open_box = SurfaceDistance(box.vertices, box.faces[keep])
    assert open_box.distance([[0.0, 0.0, 0.4]])[0] == pytest.approx(0.5)  # to the walls
    assert open_box.distance([[0.0, 0.0, 1.0]])[0] == pytest.approx(np.sqrt(0.25 + 0.25))


def test_metre_scale_mesh_matches_bruteforce_and_rays_hit():
    """Millimetre triangles in metres: closest points exact, and no ray hit dropped by libigl's
    absolute determinant bound."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    v = sphere.vertices + [0.05, 0.05, 0.03]
    sd = SurfaceDistance(v, sphere.faces)
    rng = np.random.default_rng(8)
    points = rng.uniform(0.0, 0.1, (60, 3))
    d, c, _ = sd.query(points)
    d_ref, c_ref, _ = closest_points_bruteforce(v, sphere.faces, points, chunk=16)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c, c_ref, rtol=0, atol=1e-12)
    origins = np.column_stack([rng.uniform(0.03, 0.07, (200, 2)), np.full(200, 0.2)])
    scale = rng.uniform(0.01, 10.0, 200)[:, None]  # t is in units of the direction's length
    hit, t, face = sd.ray_first_hit(origins, scale * [0.0, 0.0, -1.0])
    assert hit.all()
    top = origins[:, 2] - t * scale[:, 0]
    exact = 0.03 + np.sqrt(0.03 ** 2 - np.sum((origins[:, :2] - 0.05) ** 2, axis=1))
    np.testing.assert_allclose(top, exact, atol=3e-4)  # within the polygonal error
    assert np.all(top <= exact + 1e-7)
    hit, _, face = sd.ray_first_hit([[0.05, 0.05, 0.2]], [[0.0, 0.0, -1.0]])  # through a vertex
    assert hit[0]
    with pytest.raises(ValueError, match="non-zero"):
        sd.ray_first_hit([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]])


def test_revolve_closed_and_outward():
    profile = [[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [0.5, 2.5], [0.0, 2.5]]
    v, f = revolve(profile, segments=48)
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 0  # outward normals
    assert len(v) == 2 + 3 * 48 and len(f) == 2 * 48 + 2 * 2 * 48
    exact = np.pi * 2.0 + np.pi * 0.5 * (1 + 0.5 + 0.25) / 3  # cylinder + frustum
    assert m.volume == pytest.approx(exact, rel=5e-3)


@pytest.mark.parametrize("mesh", [
    trimesh.creation.icosphere(subdivisions=2, radius=0.03),
    trimesh.creation.box(extents=(0.04, 0.02, 0.06)),
    "hemisphere",  # open: fractional winding numbers near its rim
])
def test_the_inside_test_skips_points_outside_the_box_and_agrees_with_the_sum(mesh):
    """contains() leaves out the points outside the bounding box (their winding number is
    <= 0.5, the surface all on one side of a plane); its answers are those of the full sum."""
    if mesh == "hemisphere":
        sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
        keep = sphere.vertices[sphere.faces].mean(axis=1)[:, 2] > 0
        mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    sd = SurfaceDistance(mesh.vertices, mesh.faces)
    points = np.random.default_rng(0).uniform(-0.06, 0.06, size=(2000, 3))
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    outside = ~np.all((points >= lo) & (points <= hi), axis=1)
    assert 500 < outside.sum() < 1990  # both kinds of point are tried
    full = sd.winding_number(points)
    assert full[outside].max() <= 0.5 + 1e-9
    np.testing.assert_array_equal(sd.contains(points), full > 0.5)
