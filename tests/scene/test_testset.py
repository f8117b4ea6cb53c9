"""The generality test set: deterministic, placed by its rule, inside the workspace."""

import hashlib
import importlib.util
import math

import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.scene import testset
from posecom.scene.testset import (
    GENERATED,
    WALL_CLEARANCE,
    WORKSPACE,
    check_members,
    generality_set,
    held_out_set,
)
from posecom.scene.testset import (
    testset_object as make_member,  # aliased: pytest would collect test*-named functions
)

HAS_PYBULLET = importlib.util.find_spec("pybullet_data") is not None
NEEDS_PYBULLET = pytest.mark.skipif(not HAS_PYBULLET, reason='pybullet_data not installed: '
                                    'pip install "posecom[bunny]" for the pybullet members')
# Closed-form volumes (m^3) and relative tolerances of the generated shapes that have one.
VOLUMES = {
    "can": (math.pi * 0.05 ** 2 * 0.12, 0.02),
    "ring_torus": (2 * math.pi ** 2 * 0.04 * 0.015 ** 2, 0.03),
    "flat_box": (0.15 * 0.10 * 0.04, 1e-9),
    "l_block": ((0.12 * 0.04 + 0.04 * 0.10) * 0.05, 1e-9),
    "hex_prism": (1.5 * math.sqrt(3) * 0.04 ** 2 * 0.15, 1e-9),
    "cone": (math.pi * 0.05 ** 2 * 0.10 / 3, 0.02),
    "ellipsoid": (4 / 3 * math.pi * 0.04 * 0.03 * 0.025, 0.02),
}


def _digest(obj):
    return hashlib.sha256(obj.vertices.tobytes() + obj.faces.tobytes()).hexdigest()


@pytest.fixture(scope="module")
def members():
    if not HAS_PYBULLET:
        pytest.skip('pybullet_data not installed: pip install "posecom[bunny]"')
    return {name: make_member(name) for name in generality_set()}


@pytest.fixture(scope="module")
def generated():
    return {name: make_member(name) for name in GENERATED}


@NEEDS_PYBULLET
def test_set_is_deterministic_and_large_enough(members):
    names = generality_set()
    assert len(names) >= 24 and len(set(names)) == len(names)
    assert names == list(members)
    testset._pybullet_members.cache_clear()  # redo the seeded draw from the files
    assert generality_set() == names
    assert {n: _digest(make_member(n)) for n in names} == \
        {n: _digest(o) for n, o in members.items()}
    assert sum(n.startswith("pb_rand_") for n in names) == testset.N_RANDOM


def test_generated_members_are_deterministic(generated):
    assert all(_digest(make_member(n)) == _digest(o) for n, o in generated.items())


def _check_placement(obj):
    lo, hi = obj.bounds
    box = np.asarray(WORKSPACE)
    assert abs(lo[2]) <= 1e-9, f"{obj.name} does not stand on the table (min z {lo[2]})"
    assert lo[1] >= 0.02 - 1e-9, f"{obj.name} comes within 2 cm of the base axis"
    assert lo[0] >= 0.02 - 1e-9, f"{obj.name} comes within 2 cm of the plane x = 0"
    assert np.all(hi <= box[:, 1] - WALL_CLEARANCE + 1e-9), f"{obj.name} leaves the box: {hi}"
    half = (hi[:2] - lo[:2]) / 2
    centre = (hi[:2] + lo[:2]) / 2
    np.testing.assert_allclose(centre, np.maximum(0.05, half + 0.02), atol=1e-12)


@NEEDS_PYBULLET
def test_every_member_stands_beside_the_base_inside_the_workspace(members):
    for obj in members.values():
        _check_placement(obj)
        assert len(obj.faces) >= testset.MIN_FACES
        assert np.isfinite(obj.vertices).all()


@NEEDS_PYBULLET
def test_pybullet_members_have_their_seeded_size_unless_scaled_to_fit(members):
    for name, obj in members.items():
        if name in GENERATED:
            continue
        size = testset._size(name)
        assert testset.SIZE_RANGE[0] <= size <= testset.SIZE_RANGE[1]
        assert obj.extents.max() <= size + 1e-12
        if obj.extents.max() < size - 1e-9:  # scaled down: it touches a wall or the ceiling
            assert np.isclose(testset._fit_scale(obj.extents), 1.0)
            box = np.asarray(WORKSPACE)[:, 1] - WALL_CLEARANCE
            assert np.any(np.isclose(obj.bounds[1], box, atol=1e-9))
        # transform maps the file's (cleaned) vertices onto the world mesh
        v, _ = testset._read(obj.source)
        np.testing.assert_allclose(v @ obj.transform[:3, :3].T + obj.transform[:3, 3],
                                   obj.vertices, atol=1e-12)


@pytest.mark.parametrize("name", GENERATED)
def test_generated_member_is_watertight_and_placed(generated, name):
    obj = generated[name]
    _check_placement(obj)
    assert obj.mesh.is_watertight and obj.mesh.is_winding_consistent
    assert obj.mesh.volume > 0  # outward normals
    assert obj.source == f"testset:{name}"


@pytest.mark.parametrize("name", sorted(VOLUMES))
def test_generated_volume_matches_closed_form(generated, name):
    expected, rtol = VOLUMES[name]
    assert generated[name].mesh.volume == pytest.approx(expected, rel=rtol)


def test_mug_is_a_hollow_body_and_a_handle(generated):
    parts = generated["mug"].mesh.split(only_watertight=True)
    assert len(parts) == 2
    body = max(parts, key=lambda p: p.volume)
    shell = math.pi * (0.04 ** 2 - 0.035 ** 2) * (0.09 - 0.006) + math.pi * 0.04 ** 2 * 0.006
    assert body.volume == pytest.approx(shell, rel=0.03)
    np.testing.assert_allclose(generated["mug"].extents[2], 0.09, atol=1e-12)


def test_generated_sizes():
    ext = {n: make_member(n).extents for n in ("tall_bottle", "can", "flat_box", "ring_torus")}
    assert 0.22 <= ext["tall_bottle"][2] <= 0.25
    np.testing.assert_allclose(ext["can"], [0.10, 0.10, 0.12], atol=1e-9)
    np.testing.assert_allclose(ext["flat_box"], [0.15, 0.10, 0.04], atol=1e-12)
    np.testing.assert_allclose(ext["ring_torus"][[0, 2]], 0.11, atol=1e-3)  # standing up


def test_place_rule():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3)) * [0.01, 0.08, 0.02] + [1.0, -2.0, 3.0]
    placed, transform = testset._place(v)
    np.testing.assert_allclose(placed, v + transform[:3, 3], atol=1e-12)
    np.testing.assert_array_equal(transform[:3, :3], np.eye(3))
    half = np.ptp(v[:, :2], axis=0) / 2
    lo, hi = placed.min(axis=0), placed.max(axis=0)
    assert lo[2] == 0.0
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, np.maximum(0.05, half + 0.02), atol=1e-12)


def test_fit_scale_only_scales_down():
    assert testset._fit_scale([0.1, 0.1, 0.1]) == 1.0
    s = testset._fit_scale([0.35, 0.1, 0.1])  # footprint limit: 0.2 - 0.005 - 0.02 = 0.175 m
    assert s == pytest.approx(0.5)
    assert testset._fit_scale([0.1, 0.1, 0.59]) == pytest.approx(0.5)  # ceiling 0.295 m


def test_unknown_member_lists_the_valid_names():
    with pytest.raises(ConfigError, match="unknown test-set member 'nope'.*tall_bottle"):
        make_member("nope")


@NEEDS_PYBULLET
def test_held_out_draws_are_outside_the_set_and_placed_by_its_rules(members):
    first, second = held_out_set(1), held_out_set(2)
    assert len(first) == len(second) == testset.N_RANDOM
    assert not set(first) & set(members) and not set(second) & set(members)
    assert first != second and held_out_set(1) == first  # seeded by the draw alone
    draws = [set(held_out_set(d)) for d in range(1, 7)]
    assert sum(map(len, draws)) == len(set().union(*draws))  # no two draws share a mesh
    assert check_members(first) == first
    obj = make_member(first[0])
    lo, hi = obj.mesh.bounds
    assert np.all(lo >= np.array(WORKSPACE)[:, 0] - 1e-9) and lo[2] == pytest.approx(0.0)
    assert np.all(hi <= np.array(WORKSPACE)[:, 1] - WALL_CLEARANCE + 1e-9)
    assert max(hi - lo) <= testset.SIZE_RANGE[1] + 1e-9


@NEEDS_PYBULLET
def test_held_out_draw_and_unknown_random_names_are_refused():
    with pytest.raises(ConfigError, match="held-out draw must be an integer from 1 to 40"):
        held_out_set(0)
    with pytest.raises(ConfigError, match="from 1 to 40, got 41"):
        held_out_set(41)  # not a recursion through every draw before it
    with pytest.raises(ConfigError, match="pb_rand_x/y"):
        check_members(["pb_rand_x/y"])
