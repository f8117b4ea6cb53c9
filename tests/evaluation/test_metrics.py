"""Tests of posecom.evaluation.metrics against closed forms and independent references."""

import math

import numpy as np
import pytest
import trimesh

from posecom.evaluation import metrics
from posecom.evaluation.metrics import (
    chamfer_distance,
    config_distance,
    f_score,
    mean_config_distance,
    mesh_chamfer,
    mesh_f_score,
    normalized_config,
    reachable_mask,
    sample_surface,
    surface_distances,
    volumetric_iou,
)
from posecom.robot.spec import RobotSpec


def sphere(radius, centre=(0.0, 0.0, 0.0), subdivisions=4):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices) + centre, np.asarray(m.faces)


def box(lo, hi, subdivide=0):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    for _ in range(subdivide):
        v, f = trimesh.remesh.subdivide(v, f)
    return v + (lo + hi) / 2, f


# --------------------------------------------------------------------------- sampling
def test_samples_lie_on_the_mesh_and_are_reproducible():
    v, f = sphere(0.03)
    p, face = sample_surface(v, f, 2000, np.random.default_rng(1), return_faces=True)
    assert p.shape == (2000, 3) and face.shape == (2000,)
    # On its own triangle: barycentric coordinates in [0, 1] and the point in the plane.
    a, b, c = v[f[face, 0]], v[f[face, 1]], v[f[face, 2]]
    n = np.cross(b - a, c - a)
    assert np.abs(((p - a) * n).sum(1)).max() < 1e-15
    assert np.allclose(sample_surface(v, f, 2000, 1), p)
    assert not np.allclose(sample_surface(v, f, 2000, 2), p)
    assert sample_surface(v, f, 0, 0).shape == (0, 3)


def test_cube_faces_get_a_sixth_each_and_are_uniform_within():
    # A unit cube whose top face is a fan of 4 triangles of unequal area about (0.8, 0.7, 1):
    # only area weighting gives each square face 1/6 (binomial sd ~ 0.0015 at m = 60 000).
    v, f = box((0, 0, 0), (1, 1, 1))
    keep = ~np.all(v[f][:, :, 2] == 1.0, axis=1)
    corners = [[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
    v = np.vstack([v, corners, [[0.8, 0.7, 1.0]]])
    fan = [[len(v) - 5 + i, len(v) - 5 + (i + 1) % 4, len(v) - 1] for i in range(4)]
    f = np.vstack([f[keep], fan])
    assert len(f) == 14
    m = 60000
    p = sample_surface(v, f, m, np.random.default_rng(3))
    axis = np.argmax(np.abs(p - 0.5), axis=1)
    side = axis * 2 + (p[np.arange(m), axis] > 0.5)
    frac = np.bincount(side, minlength=6) / m
    assert np.allclose(frac, 1 / 6, atol=0.007)
    # Uniform within the fanned face: mean at its centre, a quarter in x < 0.5, y < 0.5.
    top = p[side == 5]
    assert np.allclose(top[:, :2].mean(0), 0.5, atol=0.01)
    assert abs(np.mean((top[:, 0] < 0.5) & (top[:, 1] < 0.5)) - 0.25) < 0.015


def test_uneven_triangles_are_sampled_in_proportion_to_area():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [3, 0, 0], [0, 3, 0.0]])
    f = np.array([[0, 1, 2], [3, 4, 5]])  # areas 0.5 and 4.5
    _, face = sample_surface(v, f, 50000, 0, return_faces=True)
    assert abs(np.mean(face == 0) - 0.1) < 0.006
    with pytest.raises(ValueError):
        sample_surface(np.zeros((3, 3)), [[0, 1, 2]], 10, 0)


# --------------------------------------------------------------------------- Chamfer
def test_chamfer_of_a_point_set_with_itself_is_zero_and_matches_sklearn():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(500, 3)), rng.normal(size=(300, 3)) + 0.2
    assert chamfer_distance(a, a) == 0.0
    from sklearn.neighbors import NearestNeighbors
    dab = NearestNeighbors(n_neighbors=1).fit(b).kneighbors(a)[0][:, 0]
    dba = NearestNeighbors(n_neighbors=1).fit(a).kneighbors(b)[0][:, 0]
    expected = (dab.mean() + dba.mean()) / 2
    assert chamfer_distance(a, b) == pytest.approx(expected, rel=1e-12)
    assert chamfer_distance(b, a) == pytest.approx(expected, rel=1e-12)


def test_chamfer_of_concentric_spheres_is_the_radius_gap():
    r1, r2 = 0.03, 0.035
    v1, f1 = sphere(r1)
    v2, f2 = sphere(r2)
    # Mesh version: exact point-to-mesh distance; the icosphere (subdivision 4) lies within
    # r (1 - cos(edge angle / 2)) ~ 0.2 % of r inside the sphere.
    assert mesh_chamfer(v1, f1, v2, f2, count=4000) == pytest.approx(r2 - r1, abs=1e-4)
    # Point-set version on dense samples: the nearest-sample gap adds ~ spacing^2 / r.
    p1 = sample_surface(v1, f1, 20000, 0)
    p2 = sample_surface(v2, f2, 20000, 1)
    assert chamfer_distance(p1, p2) == pytest.approx(r2 - r1, abs=4e-4)


def test_chamfer_of_identical_meshes_is_sampling_error_only():
    v, f = sphere(0.03)
    sample_based = chamfer_distance(sample_surface(v, f, 5000, 0), sample_surface(v, f, 5000, 1))
    assert 0 < sample_based < 1e-3  # ~ half the mean sample spacing
    assert mesh_chamfer(v, f, v, f, count=2000) < 1e-12  # exact distances: zero


def test_empty_estimate_and_empty_gt_conventions():
    v, f = sphere(0.03)
    gt = sample_surface(v, f, 100, 0)
    assert chamfer_distance(np.zeros((0, 3)), gt) == math.inf
    assert math.isnan(chamfer_distance(gt, np.zeros((0, 3))))
    assert mesh_chamfer(np.zeros((0, 3)), np.zeros((0, 3), int), v, f, count=100) == math.inf
    fs = mesh_f_score(np.zeros((0, 3)), np.zeros((0, 3), int), v, f, count=100)
    assert np.all(fs.f == 0) and np.all(fs.precision == 0) and np.all(fs.recall == 0)
    with pytest.raises(ValueError):
        chamfer_distance(gt, gt, mask_b=np.ones(3, bool))


# --------------------------------------------------------------------------- F-score
def test_f_score_identical_is_one_and_offset_is_zero():
    v, f = sphere(0.03)
    p = sample_surface(v, f, 3000, 0)
    fs = f_score(p, p)
    assert np.array_equal(fs.thresholds, metrics.DEFAULT_THRESHOLDS)
    assert np.all(fs.precision == 1) and np.all(fs.recall == 1) and np.all(fs.f == 1)
    # A sphere moved by 3 cm overlaps the first, so use two concentric ones 12 mm apart:
    # every sample pair is >= 12 mm apart, beyond every threshold.
    v2, f2 = sphere(0.042)
    fs = mesh_f_score(v, f, v2, f2, count=2000)
    assert np.all(fs.f == 0)
    # ... and a threshold above the gap catches everything.
    assert mesh_f_score(v, f, v2, f2, thresholds=0.0125, count=2000).f[0] == 1.0


def test_f_score_precision_and_recall_are_the_right_way_round():
    # The estimate is a hemisphere-like subset of the GT: perfect precision, recall ~ 1/2.
    v, f = sphere(0.03)
    gt = sample_surface(v, f, 20000, 0)
    est = gt[gt[:, 2] > 0]
    fs = f_score(est, gt, thresholds=[0.001])
    assert fs.precision[0] == 1.0
    assert fs.recall[0] == pytest.approx(0.5 + 0.001 / 0.06, abs=0.02)
    assert fs.f[0] == pytest.approx(2 * fs.recall[0] / (1 + fs.recall[0]))


def test_masked_metrics_equal_metrics_on_the_part():
    # Two spheres: the estimate is exact on the upper half and 3 mm too big on the lower half.
    v, f = sphere(0.03)
    gt = sample_surface(v, f, 20000, 0)
    est = np.where(gt[:, 2:] > 0, gt, gt * (0.033 / 0.03))
    upper = gt[:, 2] > 0
    fs = f_score(est, gt, thresholds=[0.001], gt_mask=upper)
    assert fs.precision[0] == 1.0 and fs.recall[0] == 1.0
    assert chamfer_distance(est, gt, mask_b=upper) < 1e-4
    lower = f_score(est, gt, thresholds=[0.001], gt_mask=~upper)
    assert lower.recall[0] < 0.05
    # The whole object: a mask of all True is the unmasked metric.
    assert chamfer_distance(est, gt, mask_b=np.ones(len(gt), bool)) == chamfer_distance(est, gt)


def test_mesh_metrics_with_a_gt_region():
    # GT: sphere; estimate: the same sphere 2 mm larger.  Over a region of the GT surface the
    # distances are still 2 mm; over an empty region the metrics are undefined.
    v, f = sphere(0.03)
    v2, f2 = sphere(0.032)
    d_est, d_gt = surface_distances(v2, f2, v, f, count=3000,
                                    gt_region=lambda p: p[:, 0] > 0.01)
    assert 0 < len(d_gt) < 3000 and 0 < len(d_est) < 3000
    assert np.allclose(d_est, 0.002, atol=1e-4) and np.allclose(d_gt, 0.002, atol=1e-4)
    assert math.isnan(mesh_chamfer(v2, f2, v, f, count=500,
                                   gt_region=lambda p: np.zeros(len(p), bool)))


# --------------------------------------------------------------------------- IoU
def test_iou_of_a_cube_with_itself_and_with_a_remeshed_copy():
    region = [[-0.01, 0.05], [-0.01, 0.05], [-0.01, 0.05]]
    v, f = box((0, 0, 0), (0.04, 0.04, 0.04))
    v2, f2 = box((0, 0, 0), (0.04, 0.04, 0.04), subdivide=2)
    assert volumetric_iou(v, f, v, f, region, 0.002) == 1.0
    assert volumetric_iou(v2, f2, v, f, region, 0.002) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("shift", [0.5, 0.375])
def test_iou_of_overlapping_cubes_is_the_closed_form(shift):
    # Unit cubes shifted by `shift` along x: IoU = (1 - s) / (1 + s), 1/3 at s = 1/2.
    region = [[-0.2, 2.0], [-0.2, 1.2], [-0.2, 1.2]]  # voxel centres at -0.19 + 0.02 k
    step = 0.02
    v, f = box((0, 0, 0), (1, 1, 1))
    v2, f2 = box((shift, 0, 0), (1 + shift, 1, 1))
    expected = (1 - shift) / (1 + shift)
    # Voxel error: each face of the overlap and the union moves by at most step / 2 = 0.01.
    assert volumetric_iou(v2, f2, v, f, region, step) == pytest.approx(expected, abs=0.01)


def test_iou_of_concentric_spheres_and_empty_estimate():
    v1, f1 = sphere(0.02, (0.05, 0.05, 0.04), subdivisions=3)
    v2, f2 = sphere(0.03, (0.05, 0.05, 0.04), subdivisions=3)
    expected = trimesh.Trimesh(v1, f1).volume / trimesh.Trimesh(v2, f2).volume  # ~ (2/3)^3
    assert volumetric_iou(v1, f1, v2, f2, step=0.0015) == pytest.approx(expected, abs=0.01)
    assert volumetric_iou(np.zeros((0, 3)), np.zeros((0, 3), int), v2, f2, step=0.004) == 0.0
    far = [[0.2, 0.3], [0.2, 0.3], [0.2, 0.3]]
    assert math.isnan(volumetric_iou(v1, f1, v2, f2, far, 0.01))


def test_iou_of_open_estimates():
    # Inside a cube without its top, the missing face subtends less than 2 pi, so the winding
    # number stays above 1/2 everywhere inside: the open cube counts as the whole solid.
    v, f = box((0, 0, 0), (0.04, 0.04, 0.04), subdivide=1)
    centre = v[f].mean(1)
    region = [[-0.01, 0.05], [-0.01, 0.05], [-0.01, 0.05]]
    no_top = f[centre[:, 2] < 0.04 - 1e-9]
    assert len(no_top) < len(f)
    assert volumetric_iou(v, no_top, v, f, region, 0.002) == 1.0
    # Without top and bottom (a square tube) the winding number drops below 1/2 near both
    # openings (2/3 at the centre): part of the solid is lost, most is kept.
    tube = f[(centre[:, 2] > 1e-9) & (centre[:, 2] < 0.04 - 1e-9)]
    iou = volumetric_iou(v, tube, v, f, region, 0.002)
    assert 0.5 < iou < 0.95


# --------------------------------------------------------------------------- reachable part
def test_reachable_mask_selects_exactly_the_points_near_contacts():
    rng = np.random.default_rng(5)
    points = rng.uniform(0, 0.1, (5000, 3))
    contacts = rng.uniform(0, 0.1, (40, 3))
    mask = reachable_mask(points, contacts, radius=0.01)
    brute = (np.linalg.norm(points[:, None] - contacts[None], axis=2) <= 0.01).any(1)
    assert np.array_equal(mask, brute) and 0 < mask.sum() < len(points)
    assert not reachable_mask(points, np.zeros((0, 3))).any()
    # The default radius is 5 mm.
    one = np.array([[0.0, 0.0, 0.0]])
    assert reachable_mask([[0.0049, 0, 0], [0.0051, 0, 0]], one).tolist() == [True, False]


# --------------------------------------------------------------------------- Table 2
@pytest.fixture()
def spec():
    return RobotSpec(n_sections=3, s_min=0.02, s_max=0.15, kappa_max=10.0)


def test_normalized_config_components(spec):
    c = np.array([[0.02, 0.0, 0.0], [0.15, 10.0, np.pi], [0.085, 5.0, -np.pi / 2]])
    n = normalized_config(c, spec)
    assert np.allclose(n, [[0, 0, 0], [1, 1, 1], [0.5, 0.5, -0.5]])
    assert normalized_config([[0.02, 0, -np.pi]], spec)[0, 2] == 1.0  # (-pi, pi]
    assert normalized_config([[0.02, 0, 3 * np.pi / 2]], spec)[0, 2] == pytest.approx(-0.5)


def test_config_distance_properties(spec):
    rng = np.random.default_rng(7)

    def random_config():
        return np.column_stack([rng.uniform(spec.s_min, spec.s_max, 3),
                                rng.uniform(0, spec.kappa_max, 3), rng.uniform(-np.pi, np.pi, 3)])

    for _ in range(50):
        a, b = random_config(), random_config()
        assert config_distance(a, a, spec) == 0.0
        d = config_distance(a, b, spec)
        assert d == pytest.approx(config_distance(b, a, spec), abs=1e-15)
        assert 0 < d <= 1
        assert config_distance(a, b, spec, rms=False) == pytest.approx(d * 3.0)
    # The extremes: every component at opposite bounds, phi half a turn apart -> 1.
    lo = np.tile([spec.s_min, 0.0, 0.0], (3, 1))
    hi = np.tile([spec.s_max, spec.kappa_max, np.pi], (3, 1))
    assert config_distance(lo, hi, spec) == pytest.approx(1.0)


def test_config_distance_formula_and_phi_wrap_around(spec):
    eps = 1e-3
    a = np.array([[0.05, 2.0, np.pi - eps]] * 3)
    b = np.array([[0.05, 2.0, -np.pi + eps]] * 3)
    # Wrapped difference 2 eps, not 2 pi - 2 eps.
    assert config_distance(a, b, spec) == pytest.approx(2 * eps / np.pi / np.sqrt(3), rel=1e-9)
    # One section's length differs by 13 mm = 0.1 normalised: D = 0.1 / sqrt(9).
    c = a.copy()
    c[1, 0] += 0.013
    assert config_distance(a, c, spec) == pytest.approx(0.1 / 3)
    assert config_distance(a, c, spec, rms=False) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        config_distance(a, a[:2], spec)


def test_mean_config_distance(spec):
    a = np.array([[0.05, 2.0, 0.5]] * 3)
    b = a.copy()
    b[0, 1] = 3.0  # 0.1 normalised
    c = a.copy()
    c[2, 2] += np.pi / 2  # 0.5 normalised
    pairs = [(a, b), (a, c), (a, a)]
    expected = np.mean([0.1 / 3, 0.5 / 3, 0.0])
    assert mean_config_distance(pairs, spec) == pytest.approx(expected)
    assert math.isnan(mean_config_distance([], spec))


def test_outer_surface_samples_drop_the_faces_inside_an_overlapping_part():
    """Two 2 cm cubes overlapping by 1 cm: the face of each inside the other (8 of 48 cm^2)."""
    a = trimesh.creation.box(extents=(0.02, 0.02, 0.02)).apply_translation((0.01, 0.01, 0.01))
    b = a.copy().apply_translation((0.01, 0, 0))
    union = trimesh.util.concatenate([a, b])
    P = metrics.outer_surface_samples(union.vertices, union.faces, 6000, 0)
    assert P.shape == (6000, 3)
    on_internal = (np.abs(P[:, 0] - 0.01) < 1e-9) | (np.abs(P[:, 0] - 0.02) < 1e-9)
    inner = (P[:, 1] > 1e-9) & (P[:, 1] < 0.02 - 1e-9) & (P[:, 2] > 1e-9) & (P[:, 2] < 0.02 - 1e-9)
    assert not np.any(on_internal & inner)  # no sample on x = 1 or 2 cm inside the solid
    # Every outer face keeps its share of the 40 cm^2 left: the end faces x = 0 and x = 3 cm
    # 4 cm^2 each, i.e. a tenth of the samples each.
    end = (np.abs(P[:, 0]) < 1e-9) | (np.abs(P[:, 0] - 0.03) < 1e-9)
    assert np.mean(end) == pytest.approx(0.2, abs=0.02)
    # A single closed part keeps everything: exactly sample_surface's samples.
    P1 = metrics.outer_surface_samples(a.vertices, a.faces, 500, 3)
    P2 = metrics.sample_surface(a.vertices, a.faces, 500, 3)
    np.testing.assert_array_equal(P1, P2)
