"""The GPIS prior means: the sphere fit, the prior's form, and the GP on the residual."""

import numpy as np
import pytest

from posecom.gpis.model import GPIS
from posecom.gpis.prior import SphereMean, ZeroMean, fit_sphere, make_prior


def _sphere_points(centre, radius, n, rng, cap=None):
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if cap is not None:  # only the lower part, as wraps low on an object see it
        u = u[u[:, 2] < cap]
    return centre + radius * u


def test_fit_sphere_is_exact_on_a_sphere_and_on_a_cap():
    rng = np.random.default_rng(1)
    c, r = np.array([0.05, 0.07, 0.03]), 0.031
    for cap in (None, -0.3):
        centre, radius = fit_sphere(_sphere_points(c, r, 200, rng, cap))
        np.testing.assert_allclose(centre, c, atol=1e-12)
        assert radius == pytest.approx(r, abs=1e-12)


def test_fit_sphere_falls_back_on_coplanar_or_few_points():
    ring = np.column_stack([np.cos(np.arange(8)), np.sin(np.arange(8)), np.zeros(8)])
    centre, radius = fit_sphere(ring)  # coplanar: no unique sphere
    np.testing.assert_allclose(centre, ring.mean(axis=0))
    assert radius == pytest.approx(np.sqrt(np.mean(np.sum((ring - centre) ** 2, axis=1))))
    centre, radius = fit_sphere(ring[:2])
    np.testing.assert_allclose(centre, ring[:2].mean(axis=0))
    with pytest.raises(ValueError, match="at least one point"):
        fit_sphere(np.zeros((0, 3)))


def test_sphere_mean_is_the_clipped_signed_distance():
    rng = np.random.default_rng(2)
    c, r, w = np.array([0.05, 0.05, 0.03]), 0.03, 0.005
    X = _sphere_points(c, r, 50, rng)
    prior = SphereMean(width=w).fit(X, np.zeros(50))
    probe = c + np.array([[0, 0, 0], [r + 0.5 * w, 0, 0], [r + 3 * w, 0, 0], [r - 0.2 * w, 0, 0]])
    np.testing.assert_allclose(prior(probe), [-1.0, 0.5, 1.0, -0.2], atol=1e-9)
    with pytest.raises(ValueError, match="contact points"):
        SphereMean().fit(X, np.ones(50))


def test_make_prior():
    assert isinstance(make_prior(None), ZeroMean) and isinstance(make_prior("sphere"), SphereMean)
    mine = SphereMean(width=0.01)
    copy = make_prior(mine)
    assert copy is not mine and copy.width == 0.01
    with pytest.raises(ValueError, match="among"):
        make_prior("plane")


def test_gp_with_a_prior_is_the_zero_mean_gp_on_the_residual():
    # Fixed hyperparameters: predict(x) = m(x) + GP_0(y - m(X))(x), std unchanged.
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 0.1, (80, 3))
    y = rng.choice([-1.0, 0.0, 1.0], 80)
    hyper = {"sigma_f": 0.7, "length_scale": 0.02, "sigma_n": 0.05, "optimize": False}
    with_prior = GPIS(prior="sphere", **hyper).fit(X, y)
    m = with_prior.prior_
    residual = GPIS(**hyper).fit(X, y - m(X))
    Q = rng.uniform(-0.05, 0.15, (300, 3))
    mean, std = with_prior.predict(Q, return_std=True)
    ref_mean, ref_std = residual.predict(Q, return_std=True)
    np.testing.assert_allclose(mean, ref_mean + m(Q), atol=1e-10)
    np.testing.assert_allclose(std, ref_std, atol=1e-12)
    # Far from the data the mean is the prior's: outside the sphere, +1.
    far = np.array([[0.5, 0.5, 0.5]])
    assert with_prior.predict(far)[0] == pytest.approx(1.0, abs=1e-9)


def test_predict_mean_is_exact_to_its_tolerance():
    rng = np.random.default_rng(4)
    X = rng.uniform(0.03, 0.07, (300, 3))
    y = rng.choice([-1.0, 0.0, 1.0], 300)
    for prior, scale in (("zero", 0.005), ("sphere", 0.01), ("sphere", 0.05)):
        gp = GPIS(prior=prior, length_scale=scale, sigma_n=0.02, optimize=False).fit(X, y)
        Q = rng.uniform(-0.1, 0.3, (5000, 3))
        for atol in (1e-3, 1e-6):
            np.testing.assert_allclose(gp.predict_mean(Q, atol), gp.predict(Q), rtol=0,
                                       atol=atol)
        # The cutoff is finite and, past it, rows take the prior alone.
        assert 0 < gp.mean_cutoff(1e-4) < np.inf
    with pytest.raises(ValueError, match="atol"):
        gp.predict_mean(Q, 0.0)


def test_subsampled_restarts_do_not_depend_on_the_row_order():
    rng = np.random.default_rng(5)
    c = np.array([0.05, 0.05, 0.03])
    P = _sphere_points(c, 0.03, 150, rng)
    n = (P - c) / 0.03
    X = np.vstack([P, P + 0.005 * n, P - 0.005 * n])
    y = np.concatenate([np.zeros(150), np.ones(150), -np.ones(150)])
    perm = rng.permutation(len(y))
    kw = {"prior": "sphere", "n_restarts": 3, "restart_subsample": 120}
    a = GPIS(**kw).fit(X, y)
    b = GPIS(**kw).fit(X[perm], y[perm])
    np.testing.assert_allclose(a.theta_, b.theta_, rtol=0, atol=1e-6)
    # The subsample only picks the start: the optimum is at least the fixed start's own.
    single = GPIS(prior="sphere", n_restarts=0).fit(X, y)
    assert a.log_marginal_likelihood_value_ >= single.log_marginal_likelihood_value_ - 1e-6


def test_fit_ellipsoid_is_exact_on_an_axis_aligned_ellipsoid_and_its_lower_part():
    from posecom.gpis.prior import fit_ellipsoid

    rng = np.random.default_rng(6)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c, radii = np.array([0.05, 0.06, 0.1]), np.array([0.03, 0.035, 0.11])
    P = c + u * radii
    for points in (P, P[P[:, 2] < 0.08]):  # the whole, and what low wraps see
        centre, r = fit_ellipsoid(points)
        np.testing.assert_allclose(centre, c, atol=1e-10)
        np.testing.assert_allclose(r, radii, atol=1e-10)
    # A hyperboloid (one negative coefficient) falls back to the sphere fit.
    t = rng.uniform(0, 2 * np.pi, 200)
    h = rng.uniform(-1, 1, 200)
    hyper = np.column_stack([np.cosh(h) * np.cos(t), np.cosh(h) * np.sin(t), np.sinh(h)])
    centre, r = fit_ellipsoid(hyper)
    assert np.allclose(r, r[0])


def test_ellipsoid_mean_is_exact_on_the_axes():
    from posecom.gpis.prior import EllipsoidMean

    rng = np.random.default_rng(7)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c, radii = np.array([0.05, 0.06, 0.1]), np.array([0.03, 0.035, 0.11])
    prior = EllipsoidMean(width=0.005).fit(c + u * radii, np.zeros(200))
    probe = c + np.array([[0.03 + 0.0025, 0, 0], [0, 0, 0.11 - 0.001], [0, 0, 0], [0, 0, 0.2]])
    np.testing.assert_allclose(prior(probe), [0.5, -0.2, -1.0, 1.0], atol=1e-9)


def test_session_bounds_floor_the_length_scale_at_two_offsets():
    from posecom.session.explore import SESSION_BOUNDS, SessionSettings

    assert SessionSettings(prior="zero").bounds == SESSION_BOUNDS
    assert SessionSettings(prior="sphere").bounds[1] == (0.01, SESSION_BOUNDS[1][1])
    assert SessionSettings(prior="ellipsoid", offset=0.004).bounds[1][0] == pytest.approx(0.008)


def test_hull_mean_is_the_signed_distance_to_the_contacts_hull():
    from posecom.gpis.prior import HullMean

    rng = np.random.default_rng(8)
    # Contacts on the faces of a 4 x 6 x 8 cm box at (0.05, 0.05, 0.04).
    lo, hi = np.array([0.03, 0.02, 0.0]), np.array([0.07, 0.08, 0.08])
    P = rng.uniform(lo, hi, (600, 3))
    axis = rng.integers(0, 3, 600)
    P[np.arange(600), axis] = np.where(rng.random(600) < 0.5, lo[axis], hi[axis])
    P = np.vstack([P, np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T])
    prior = HullMean(width=0.005).fit(P, np.zeros(len(P)))
    assert prior.equations_ is not None
    inside = np.array([[0.05, 0.05, 0.04], [0.031, 0.05, 0.04], [0.05, 0.05, 0.078]])
    np.testing.assert_allclose(prior.signed_distance(inside), [-0.02, -0.001, -0.002],
                               atol=1e-12)
    outside = np.array([[0.075, 0.05, 0.04], [0.05, 0.05, 0.2]])  # beyond a face
    np.testing.assert_allclose(prior.signed_distance(outside), [0.005, 0.12], atol=1e-12)
    np.testing.assert_allclose(prior(np.vstack([inside, outside])),
                               [-1.0, -0.2, -0.4, 1.0, 1.0], atol=1e-9)


def test_hull_mean_falls_back_to_the_sphere_on_one_wraps_coplanar_contacts():
    from posecom.gpis.prior import HullMean, SphereMean

    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.column_stack([0.05 + 0.03 * np.cos(t), 0.05 + 0.03 * np.sin(t), np.full(40, 0.02)])
    hull = HullMean().fit(ring, np.zeros(40))
    assert hull.equations_ is None
    sphere = SphereMean().fit(ring, np.zeros(40))
    Q = np.random.default_rng(9).uniform(0, 0.1, (50, 3))
    np.testing.assert_allclose(hull(Q), sphere(Q))


@pytest.mark.parametrize("n_contacts", [12, 400, 3000])
def test_hull_mean_cube_bounds_give_the_pointwise_clip(n_contacts):
    """The fast path (cubes decided whole) equals clip(s / w) point by point on a grid."""
    from posecom.gpis.prior import HullMean

    rng = np.random.default_rng(n_contacts)
    t, z = rng.uniform(0, 2 * np.pi, n_contacts), rng.uniform(0, 0.09, n_contacts)
    r = 0.04 + 0.01 * np.sin(3 * t) * np.cos(20 * z)
    P = np.column_stack([0.1 + r * np.cos(t), 0.1 + r * np.sin(t), z])
    prior = HullMean().fit(P, np.zeros(n_contacts))
    axes = [np.linspace(0, 0.2, 41), np.linspace(0, 0.2, 41), np.linspace(0, 0.3, 61)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    Q = np.vstack([grid, rng.uniform(-0.1, 0.3, (3000, 3)), P])
    m = prior(Q)
    np.testing.assert_array_equal(m, np.clip(prior.signed_distance(Q) / prior.width, -1, 1))
    assert np.count_nonzero(m == 1.0) and np.count_nonzero(m == -1.0)
    assert np.count_nonzero(np.abs(m) < 1.0) > 100  # the band near the surface is evaluated
    assert prior(np.zeros((0, 3))).shape == (0,)


def test_hull_mean_on_a_table_reaches_down_to_it():
    from posecom.gpis.prior import HullMean

    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    rings = [np.column_stack([0.1 + 0.03 * np.cos(t), 0.1 + 0.03 * np.sin(t), np.full(40, z)])
             for z in (0.05, 0.07)]
    # An overhang: a wider ring higher up. Only the foot (the lowest ring, within 2 w) goes
    # down to the table, so under the overhang, beyond the foot, the prior stays outside.
    overhang = np.column_stack([0.1 + 0.06 * np.cos(t), 0.1 + 0.06 * np.sin(t),
                                np.full(40, 0.09)])
    P = np.vstack(rings + [overhang])
    under = np.array([[0.1, 0.1, 0.01], [0.1, 0.1, 0.045]])
    alone = HullMean().fit(P, np.zeros(len(P)))
    on_table = HullMean(table=0.0).fit(P, np.zeros(len(P)))
    np.testing.assert_allclose(alone(under), [1.0, 1.0])  # below the lowest wrap: outside
    np.testing.assert_allclose(on_table(under), [-1.0, -1.0])  # down to the table: inside
    np.testing.assert_allclose(on_table(np.array([[0.1, 0.1, -0.01]])), [1.0])
    np.testing.assert_allclose(on_table(np.array([[0.155, 0.1, 0.01]])), [1.0])  # overhang
    np.testing.assert_allclose(alone(np.array([[0.14, 0.1, 0.085]])), [-1.0])  # within hull
    assert on_table.to_dict()["table"] == 0.0


def test_hull_mean_blocks_give_the_same_values(monkeypatch):
    """Blocks of any size (of rows, of cubes) give the values of one block of all of them."""
    import posecom.gpis.prior as prior_module
    from posecom.gpis.prior import HullMean

    rng = np.random.default_rng(5)
    t, z = rng.uniform(0, 2 * np.pi, 500), rng.uniform(0, 0.09, 500)
    P = np.column_stack([0.1 + 0.04 * np.cos(t), 0.1 + 0.04 * np.sin(t), z])
    prior = HullMean().fit(P, np.zeros(len(P)))
    Q = rng.uniform(-0.05, 0.25, (20000, 3))
    monkeypatch.setattr(prior_module, "_HULL_CHUNK", 10**9)
    whole, distance = prior(Q), prior.signed_distance(Q)
    monkeypatch.setattr(prior_module, "_HULL_CHUNK", 37)
    np.testing.assert_array_equal(prior(Q), whole)
    np.testing.assert_array_equal(prior.signed_distance(Q), distance)


def _rectangle(x0, x1, y0, y1, z, step=0.002):
    """Contacts every ``step`` along the outline of an axis-aligned rectangle at height z."""
    xs, ys = np.arange(x0, x1 + 1e-12, step), np.arange(y0, y1 + 1e-12, step)
    outline = np.vstack([np.column_stack([xs, np.full_like(xs, y0)]),
                         np.column_stack([xs, np.full_like(xs, y1)]),
                         np.column_stack([np.full_like(ys, x0), ys]),
                         np.column_stack([np.full_like(ys, x1), ys])])
    return np.column_stack([outline, np.full(len(outline), z)])


def _t_shape():
    """A T: a stem 2 cm wide for z 1-3 cm, a bar 8 cm wide for z 4-6 cm, one wrap per level
    (horizontal planes, ordered by their 'tilt')."""
    levels = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    parts = [_rectangle(0.03, 0.05, 0.0, 0.02, z) if z < 0.035 else
             _rectangle(0.0, 0.08, 0.0, 0.02, z) for z in levels]
    X = np.vstack(parts)
    sections = [(0.1 * i, np.array([0.0, 0.0, z]), np.array([0.0, 0.0, 1.0]))
                for i, z in enumerate(levels)]
    return X, np.zeros(len(X)), sections


def test_section_prior_leaves_the_space_under_an_overhang_outside():
    from posecom.gpis.prior import HullMean, SectionHullMean

    X, y, sections = _t_shape()
    hull = HullMean().fit(X, y)
    parts = SectionHullMean(sections=sections, window=2).fit(X, y)
    under_the_bar = np.array([[0.02, 0.01, 0.025]])  # under the bar, 1 cm beside the stem
    # 5 mm inside a window's hull (between two levels, away from the walls)
    in_the_stem, in_the_bar = np.array([[0.04, 0.01, 0.015]]), np.array([[0.01, 0.01, 0.045]])
    assert hull(under_the_bar)[0] < 0 < parts(under_the_bar)[0] == 1.0
    for inside in (in_the_stem, in_the_bar):
        assert parts(inside)[0] == pytest.approx(-1.0) and hull(inside)[0] == pytest.approx(-1.0)
    assert len(parts.parts_) == 5


@pytest.mark.parametrize("table", [None, 0.0])
def test_section_prior_over_every_section_is_the_hull_prior(table):
    # One window holding every section: the union is the hull of every contact (and its foot).
    from posecom.gpis.prior import HullMean, SectionHullMean

    X, y, sections = _t_shape()
    rng = np.random.default_rng(0)
    Q = rng.uniform([-0.02, -0.02, -0.01], [0.1, 0.04, 0.08], size=(2000, 3))
    hull = HullMean(table=table).fit(X, y)
    one = SectionHullMean(table=table, sections=sections, window=len(sections)).fit(X, y)
    assert len(one.parts_) == 1
    np.testing.assert_allclose(one(Q), hull(Q), atol=1e-12)
    np.testing.assert_allclose(one.signed_distance(Q), hull.signed_distance(Q), atol=1e-12)


def test_section_prior_without_planes_is_the_hull_prior():
    from posecom.gpis.prior import HullMean, SectionHullMean

    X, y, _ = _t_shape()
    Q = np.random.default_rng(1).uniform(-0.02, 0.1, size=(500, 3))
    np.testing.assert_array_equal(SectionHullMean().fit(X, y)(Q), HullMean().fit(X, y)(Q))
    # planes that hold none of the contacts (recorded wraps off their planes): the hull too
    off = [(0.0, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))]
    np.testing.assert_array_equal(SectionHullMean(sections=off).fit(X, y)(Q),
                                  HullMean().fit(X, y)(Q))
    assert make_prior("sections", table=0.0, sections=[(0.0, np.zeros(3), np.ones(3))]).table \
        == 0.0


def _sections(radii, heights, n=60):
    """Contacts on circles of ``radii`` at ``heights`` (one wrapping plane z = h each)."""
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = np.vstack([np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, h)])
                   for r, h in zip(radii, heights, strict=True)])
    sections = [(h, np.array([0.0, 0.0, h]), np.array([0.0, 0.0, 1.0])) for h in heights]
    return P, sections


def test_section_hull_is_the_hull_when_the_window_holds_every_section():
    from posecom.gpis.prior import HullMean, SectionHullMean

    P, sections = _sections([0.04, 0.03, 0.04], [0.0, 0.02, 0.04])
    probe = np.random.default_rng(0).uniform(-0.05, 0.05, (500, 3))
    full = HullMean(width=0.005).fit(P, np.zeros(len(P)))
    union = SectionHullMean(width=0.005, sections=sections, window=3).fit(
        P, np.zeros(len(P)))
    np.testing.assert_allclose(union(probe), full(probe), atol=1e-12)


def test_section_hull_leaves_a_waist_between_sections_outside():
    from posecom.gpis.prior import HullMean, SectionHullMean

    P, sections = _sections([0.04, 0.01, 0.04], [0.0, 0.02, 0.04])
    waist = np.array([[0.03, 0.0, 0.02]])  # inside the hull of all, outside both pair hulls
    full = HullMean(width=0.005).fit(P, np.zeros(len(P)))
    pairs = SectionHullMean(width=0.005, sections=sections, window=2).fit(
        P, np.zeros(len(P)))
    assert full(waist)[0] == -1.0
    assert pairs(waist)[0] == 1.0
