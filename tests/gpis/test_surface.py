"""Tests of posecom.gpis.surface: grid, isosurface, plane cut and plane uncertainty."""

import numpy as np
import pytest
import trimesh

from posecom.gpis.surface import (
    DEFAULT_GRID_STEP,
    PREDICT_CHUNK,
    Isosurface,
    extract_isosurface,
    grid_points,
    plane_cut,
    plane_uncertainties,
    plane_uncertainty,
)
from posecom.region import DEFAULT_REGION

CENTRE = np.array([0.05, 0.05, 0.04])
RADIUS = 0.03


class FakeSphere:
    """Mean = sign * (|x - c| - r), std = a . x + b; records the calls to ``predict``."""

    def __init__(self, centre=CENTRE, radius=RADIUS, a=(1.0, 2.0, -0.5), b=0.2, sign=1.0):
        self.c = np.asarray(centre, dtype=float)
        self.r = radius
        self.a = np.asarray(a, dtype=float)
        self.b = b
        self.sign = sign
        self.calls = []

    def mean(self, X):
        return self.sign * (np.linalg.norm(X - self.c, axis=1) - self.r)

    def predict(self, X, return_std=False):
        X = np.asarray(X)
        self.calls.append((X.shape[0], return_std))
        m = self.mean(X)
        return (m, X @ self.a + self.b) if return_std else m


class FakeFunction(FakeSphere):
    """Any mean function of the points; std as in FakeSphere."""

    def __init__(self, func, **kw):
        super().__init__(**kw)
        self.func = func

    def mean(self, X):
        return self.func(X)


def signed_volume(vertices, faces):
    t = vertices[faces]
    return np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0


def is_closed(faces):
    """Every edge used exactly twice, once in each direction (closed and consistently wound)."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    return len(directed) == len(edges) and all((b, a) in directed for a, b in directed)


@pytest.fixture(scope="module")
def sphere_iso():
    return extract_isosurface(FakeSphere())


@pytest.fixture(scope="module")
def icosphere():
    return trimesh.creation.icosphere(subdivisions=4, radius=RADIUS).apply_translation(CENTRE)


# ---------------------------------------------------------------- grid and region


def test_grid_default_covers_region_ends():
    points, shape = grid_points(DEFAULT_REGION, DEFAULT_GRID_STEP)
    assert shape == (26, 26, 21)
    assert points.shape == (26 * 26 * 21, 3)
    np.testing.assert_array_equal(points.min(axis=0), DEFAULT_REGION[:, 0])
    np.testing.assert_array_equal(points.max(axis=0), DEFAULT_REGION[:, 1])
    np.testing.assert_array_equal(points[0], DEFAULT_REGION[:, 0])
    np.testing.assert_array_equal(points[-1], DEFAULT_REGION[:, 1])


def test_grid_uneven_step_and_ordering():
    region = np.array([[-0.01, 0.09], [0.0, 0.05], [0.02, 0.03]])
    points, shape = grid_points(region, 0.03)
    assert shape == (5, 3, 2)  # ceil(0.1/0.03)+1, ceil(0.05/0.03)+1, ceil(0.01/0.03)+1
    grid = points.reshape(*shape, 3)
    np.testing.assert_allclose(grid[:, 0, 0, 0], np.linspace(-0.01, 0.09, 5))
    np.testing.assert_allclose(grid[2, :, 1, 1], np.linspace(0.0, 0.05, 3))
    np.testing.assert_array_equal(grid[1, 2, :, 2], [0.02, 0.03])
    spacing = np.diff(grid[:, 0, 0, 0])
    assert np.all(spacing <= 0.03)


@pytest.mark.parametrize("step", [0.0, -0.001, np.nan])
def test_grid_bad_step(step):
    with pytest.raises(ValueError, match="Expected step > 0"):
        grid_points(DEFAULT_REGION, step)


def test_grid_too_many_points():
    with pytest.raises(ValueError, match="grid points"):
        grid_points(DEFAULT_REGION, 1e-5)


def test_sphere_isosurface_geometry(sphere_iso):
    iso = sphere_iso
    assert isinstance(iso, Isosurface) and not iso.empty
    assert iso.faces.dtype.kind == "i" and iso.faces.shape[1] == 3
    assert iso.grid_mean.shape == (26, 26, 21)
    np.testing.assert_allclose(iso.spacing, [0.004, 0.004, 0.004])
    radial_error = np.abs(np.linalg.norm(iso.vertices - CENTRE, axis=1) - RADIUS)
    assert radial_error.max() < iso.step / 10
    volume = signed_volume(iso.vertices, iso.faces)
    assert volume == pytest.approx(4 / 3 * np.pi * RADIUS**3, rel=0.03)
    assert is_closed(iso.faces)


def test_sphere_isosurface_outward_orientation(sphere_iso):
    t = sphere_iso.vertices[sphere_iso.faces]
    normals = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    outward = np.einsum("ij,ij->i", normals, t.mean(axis=1) - CENTRE)
    assert np.all(outward > 0)
    # Mean positive inside (outside negative): normals still point toward increasing mean, inward.
    inverted = extract_isosurface(FakeSphere(sign=-1.0))
    assert signed_volume(inverted.vertices, inverted.faces) < 0


def test_isosurface_predict_calls_chunked():
    est = FakeSphere()
    iso = extract_isosurface(est)
    *grid_calls, vertex_call = est.calls
    assert sum(k for k, _ in grid_calls) == 26 * 26 * 21
    assert all(k <= PREDICT_CHUNK and not with_std for k, with_std in grid_calls)
    assert vertex_call == (iso.vertices.shape[0], True)
    np.testing.assert_allclose(iso.std, iso.vertices @ est.a + est.b, rtol=0, atol=1e-15)


def test_isosurface_off_origin_anisotropic_region():
    centre, radius = np.array([0.31, -0.12, 0.05]), 0.02
    lo, hi = centre - radius - [0.0, 0.004, 0.011] - 0.007, centre + radius + 0.007
    region = np.stack([lo, hi], axis=1)  # extents 0.054, 0.058, 0.065 m
    iso = extract_isosurface(FakeSphere(centre=centre, radius=radius), region, step=0.003)
    np.testing.assert_allclose(iso.spacing, [0.054 / 18, 0.058 / 20, 0.065 / 22])
    assert np.all(iso.vertices >= region[:, 0]) and np.all(iso.vertices <= region[:, 1])
    radial_error = np.abs(np.linalg.norm(iso.vertices - centre, axis=1) - radius)
    assert radial_error.max() < 0.003 / 10
    assert signed_volume(iso.vertices, iso.faces) == pytest.approx(4 / 3 * np.pi * radius**3,
                                                                    rel=0.05)


def test_exact_zeros_on_grid_plane():
    points, _ = grid_points(DEFAULT_REGION, DEFAULT_GRID_STEP)
    z0 = np.unique(points[:, 2])[7]  # a grid value: the whole layer is exactly 0
    iso = extract_isosurface(FakeFunction(lambda X: X[:, 2] - z0))
    assert np.count_nonzero(iso.grid_mean == 0) == 26 * 26
    assert not iso.empty and np.all(np.isfinite(iso.vertices))
    np.testing.assert_allclose(iso.vertices[:, 2], z0, atol=1e-9)
    area = trimesh.Trimesh(iso.vertices, iso.faces, process=False).area
    assert area == pytest.approx(0.1 * 0.1, rel=1e-6)
    assert iso.faces.min() >= 0 and iso.faces.max() < len(iso.vertices)


def test_exact_zeros_plateau_sphere():
    h = 0.004

    def quantised(X):  # rounds to multiples of h: a shell of grid points is exactly 0
        return np.round((np.linalg.norm(X - CENTRE, axis=1) - RADIUS) / h) * h

    iso = extract_isosurface(FakeFunction(quantised))
    assert np.count_nonzero(iso.grid_mean == 0) > 100
    assert not iso.empty and np.all(np.isfinite(iso.std))
    assert is_closed(iso.faces)
    assert signed_volume(iso.vertices, iso.faces) > 0


@pytest.mark.parametrize("func", [
    lambda X: np.ones(len(X)),
    lambda X: -np.ones(len(X)),
    lambda X: np.zeros(len(X)),  # all exactly 0: nudged to outside, no crossing
    lambda X: (X[:, 2] - 0.04) ** 2,  # touches 0 without crossing it
])
def test_no_zero_crossing_gives_empty(func):
    est = FakeFunction(func)
    iso = extract_isosurface(est)
    assert iso.empty
    assert iso.vertices.shape == (0, 3) and iso.faces.shape == (0, 3) and iso.std.shape == (0,)
    assert iso.grid_mean.shape == (26, 26, 21)
    assert np.isnan(plane_uncertainty(est, iso, CENTRE, [0.0, 0.0, 1.0]))
    u, counts = plane_uncertainties(est, iso, [(CENTRE, [1.0, 0.0, 0.0])] * 3)
    assert np.all(np.isnan(u)) and np.array_equal(counts, [0, 0, 0])
    assert all(not with_std for _, with_std in est.calls)


def test_bad_estimator_output():
    class Bad:
        def predict(self, X, return_std=False):
            return np.full(len(X), np.nan)

    with pytest.raises(ValueError, match="finite predicted mean"):
        extract_isosurface(Bad())


# ---------------------------------------------------------------- plane cut


def random_unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("frac", [0.0, 0.4, 0.85])
def test_plane_cut_sphere_closed_form(icosphere, frac):
    rng = np.random.default_rng(int(frac * 100))
    n = random_unit(rng)
    d = frac * RADIUS
    foot = CENTRE + d * n
    spacing = 0.002
    points, lengths = plane_cut(icosphere.vertices, icosphere.faces, foot, n, spacing,
                                return_lengths=True)
    circle = np.sqrt(RADIUS**2 - d**2)
    assert np.all(np.abs((points - foot) @ n) < 1e-9)
    # Cut points lie on chords of the icosphere: inside the circle by at most the mesh's sag.
    # A sample is the centroid of the pieces in one cube of side `spacing`: inside the circle
    # (convex), off it by at most the sag plus the sagitta of a cube's diagonal.
    rho = np.linalg.norm(points - foot, axis=1)
    assert np.all(rho <= circle + 1e-12)
    assert np.all(rho > circle - 2e-4 - (np.sqrt(3) * spacing) ** 2 / (8 * circle))
    length = 2 * np.pi * circle
    assert lengths.sum() == pytest.approx(length, rel=0.01)
    # About one sample per `spacing` of arc: a curve of length L crosses between L / (sqrt(3) s)
    # and sqrt(3) L / s cubes (plus a few where it turns).
    assert length / (np.sqrt(3) * spacing) <= len(points) <= np.sqrt(3) * length / spacing + 8


def test_plane_cut_one_sample_per_cube(icosphere):
    """However short the mesh's segments, a cube gives one sample: the length-weighted centroid
    of its pieces, standing for all of their length."""
    n = np.array([0.0, 0.0, 1.0])
    tri = icosphere.vertices[icosphere.faces]
    d = (tri - CENTRE) @ n
    cut_faces = np.count_nonzero((d.max(axis=1) > 0) & (d.min(axis=1) <= 0))
    fine = plane_cut(icosphere.vertices, icosphere.faces, CENTRE, n, spacing=1e-5)
    assert len(fine) > cut_faces  # pieces of 10 um: many per segment
    points, lengths = plane_cut(icosphere.vertices, icosphere.faces, CENTRE, n, spacing=1.0,
                                return_lengths=True)
    assert points.shape == (1, 3)  # the whole cut lies in one 1 m cube
    assert lengths[0] == pytest.approx(2 * np.pi * RADIUS, rel=0.01)
    np.testing.assert_allclose(points[0], CENTRE, atol=1e-4)  # a great circle's centroid


def test_plane_cut_touching_at_a_vertex_is_finite():
    """A plane through a vertex only (pieces of zero length) still gives finite samples."""
    vertices = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.01], [0.0, 0.01, 0.01]])
    points, lengths = plane_cut(vertices, [[0, 1, 2]], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.002,
                                return_lengths=True)
    np.testing.assert_allclose(points, [[0.0, 0.0, 0.0]], atol=1e-15)
    assert lengths.tolist() == [0.0]


def test_plane_cut_misses(icosphere):
    n = np.array([0.0, 0.6, 0.8])
    points = plane_cut(icosphere.vertices, icosphere.faces, CENTRE + 1.5 * RADIUS * n, n, 0.002)
    assert points.shape == (0, 3)
    empty = plane_cut(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), CENTRE, n, 0.002)
    assert empty.shape == (0, 3)


def test_plane_cut_validation(icosphere):
    with pytest.raises(ValueError, match="unit length"):
        plane_cut(icosphere.vertices, icosphere.faces, CENTRE, [0.0, 0.0, 2.0], 0.002)
    with pytest.raises(ValueError, match="spacing > 0"):
        plane_cut(icosphere.vertices, icosphere.faces, CENTRE, [0.0, 0.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="face indices"):
        plane_cut(icosphere.vertices[:10], icosphere.faces, CENTRE, [0.0, 0.0, 1.0], 0.002)


# ---------------------------------------------------------------- plane uncertainty


@pytest.mark.parametrize("frac", [0.0, 0.5])
def test_plane_uncertainty_linear_std_closed_form(sphere_iso, frac):
    est = FakeSphere()
    rng = np.random.default_rng(7 + int(10 * frac))
    n = random_unit(rng)
    foot = CENTRE + frac * RADIUS * n
    u = plane_uncertainty(est, sphere_iso, foot, n, spacing=0.001)
    # The mean of a linear function over a circle is its value at the centre.
    expected = est.a @ foot + est.b
    assert u == pytest.approx(expected, abs=1e-5)  # u is about 0.3; measured error < 2e-6
    # std is predicted at the cut points themselves, in one call
    assert est.calls[-1][1] is True and len(est.calls) == 1


def test_plane_uncertainty_no_cut_is_nan(sphere_iso):
    n = np.array([1.0, 0.0, 0.0])
    assert np.isnan(plane_uncertainty(FakeSphere(), sphere_iso, CENTRE + 2 * RADIUS * n, n))


def test_plane_uncertainties_batched_equals_single(sphere_iso):
    rng = np.random.default_rng(3)
    planes = [(CENTRE + rng.uniform(-0.9, 0.9) * RADIUS * n, n)
              for n in (random_unit(rng) for _ in range(6))]
    planes.insert(2, (CENTRE + [0.0, 0.0, 2 * RADIUS], np.array([0.0, 0.0, 1.0])))  # misses
    est = FakeSphere()
    u, counts = plane_uncertainties(est, sphere_iso, planes)
    assert len(est.calls) == 1 and est.calls[0] == (counts.sum(), True)
    single = [plane_uncertainty(FakeSphere(), sphere_iso, p, n) for p, n in planes]
    np.testing.assert_allclose(u, single, rtol=1e-12, atol=0)
    assert np.isnan(u[2]) and counts[2] == 0
    assert np.all(np.isfinite(np.delete(u, 2))) and np.all(np.delete(counts, 2) > 0)


# ---------------------------------------------------------------- a real GP


def test_sklearn_gp_isosurface_std_lower_near_data():
    from scipy.spatial import cKDTree
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    rng = np.random.default_rng(0)
    r = 0.025

    def hemisphere(k, rad):  # data only on the x >= cx side of the sphere
        u = rng.normal(size=(k, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u[:, 0] = np.abs(u[:, 0])
        return CENTRE + rad * u

    surface = hemisphere(60, r)
    X = np.vstack([surface, hemisphere(30, r + 0.01), CENTRE[None]])
    y = np.r_[np.zeros(60), np.ones(30), -1.0]
    kernel = C(1.0, "fixed") * RBF(0.02, "fixed") + WhiteKernel(1e-4, "fixed")
    gp = GaussianProcessRegressor(kernel, optimizer=None).fit(X, y)

    iso = extract_isosurface(gp)
    assert not iso.empty and iso.faces.shape[0] > 100
    np.testing.assert_allclose(iso.std, gp.predict(iso.vertices, return_std=True)[1])
    dist, _ = cKDTree(surface).query(iso.vertices)
    near, far = dist < 0.005, dist > 0.02
    assert near.sum() > 20 and far.sum() > 20
    assert iso.std[near].mean() < 0.5 * iso.std[far].mean()
    # The side with data is better known: a plane through it has lower u than one on the other side.
    n = np.array([1.0, 0.0, 0.0])
    u, _ = plane_uncertainties(gp, iso, [(CENTRE + 0.015 * n, n), (CENTRE - 0.015 * n, n)])
    assert u[0] < u[1]


def test_supported_components_drop_unsupported_sheets():
    import trimesh

    from posecom.gpis.surface import supported_components

    a = trimesh.creation.icosphere(2, radius=0.01)
    b = trimesh.creation.icosphere(2, radius=0.01)
    b.apply_translation([0.05, 0, 0])
    both = trimesh.util.concatenate([a, b])
    support = np.array([[0.05, 0.0, 0.0105]])  # near sphere b only
    keep, v, f = supported_components(both.vertices, both.faces, support, 0.002)
    assert keep.sum() == len(b.vertices) and np.all(keep[len(a.vertices):])
    np.testing.assert_allclose(v, b.vertices)
    np.testing.assert_array_equal(f, b.faces)
    keep, v, f = supported_components(both.vertices, both.faces, support + 1.0, 0.002)
    assert not keep.any() and len(v) == 0 and len(f) == 0


def test_closed_floor_caps_the_estimate_with_the_table_plane():
    """A sphere cut by the floor: open at the grid's edge, closed by the table with the flag."""
    region = np.array([[0.0, 0.1], [0.0, 0.1], [0.0, 0.08]])
    fake = FakeSphere(centre=(0.05, 0.05, 0.01), radius=0.03)
    open_ = extract_isosurface(fake, region, 0.002)
    closed = extract_isosurface(fake, region, 0.002, closed_floor=True)
    assert not is_closed(open_.faces) and is_closed(closed.faces)
    assert closed.vertices[:, 2].min() == 0.0
    # The volume of the sphere above z = 0: a ball less a cap of height h = r - 0.01.
    r, h = 0.03, 0.02
    exact = 4 / 3 * np.pi * r**3 - np.pi * h**2 * (3 * r - h) / 3
    assert signed_volume(closed.vertices, closed.faces) == pytest.approx(exact, rel=0.02)
    cap = closed.vertices[closed.vertices[:, 2] == 0.0]
    assert np.linalg.norm(cap[:, :2] - 0.05, axis=1).max() <= np.sqrt(r**2 - 0.01**2) + 0.002
    # A surface that does not reach the floor is the same with or without the flag.
    fake = FakeSphere(centre=(0.05, 0.05, 0.04), radius=0.03)
    a, b = extract_isosurface(fake, region, 0.002), extract_isosurface(fake, region, 0.002,
                                                                         closed_floor=True)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-8)  # float32 grid coordinates


def test_plane_uncertainties_measures_a_repeated_plane_once(sphere_iso):
    """A plane given twice (its two wrapping directions) is cut and predicted once."""
    n = np.array([0.0, 0.0, 1.0])
    other = (CENTRE + [0.0, 0.0, 0.3 * RADIUS], n)
    planes = [(CENTRE, n), other, (CENTRE.copy(), n.copy()), (CENTRE + [0.0, 0.0, 2 * RADIUS], n)]
    est = FakeSphere()
    u, counts = plane_uncertainties(est, sphere_iso, planes)
    single, single_counts = plane_uncertainties(FakeSphere(), sphere_iso, planes[:2])
    assert est.calls[0][0] == single_counts.sum()  # the repeated plane's points once
    np.testing.assert_array_equal(u[:3], [single[0], single[1], single[0]])
    np.testing.assert_array_equal(counts[:3], [single_counts[0], single_counts[1],
                                               single_counts[0]])
    assert np.isnan(u[3]) and counts[3] == 0
