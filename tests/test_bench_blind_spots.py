"""The measuring tools of benchmarks/bench_blind_spots.py and bench_section_prior.py.

``benchmarks/`` is not a package: the modules are loaded from their files.
"""

import importlib.util
import math
import types
from pathlib import Path

import numpy as np
import pytest
import trimesh

from posecom.gpis.prior import HullMean, SectionHullMean

ROOT = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("mesh, length", [
    (trimesh.creation.box(extents=(0.1, 0.06, 0.08)), 2 * (0.1 + 0.06)),
    (trimesh.creation.cylinder(radius=0.04, height=0.1, sections=512), 2 * math.pi * 0.04),
])
def test_perimeter_samples_a_section_every_millimetre(mesh, length):
    blind = _load("bench_blind_spots")
    plane = types.SimpleNamespace(origin=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]))
    samples, weight = blind.perimeter(mesh, plane)
    assert np.allclose(samples[:, 2], 0.0, atol=1e-12)
    assert weight.sum() == pytest.approx(length, rel=0.01)
    assert weight.max() <= blind.STEP * (1 + 1e-9)  # no sample stands for more than STEP


def _sections(radii, heights, n=60):
    """Contacts on circles of ``radii`` at ``heights`` (one wrapping plane z = h each)."""
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = np.vstack([np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, h)])
                   for r, h in zip(radii, heights, strict=True)])
    sections = [(h, np.array([0.0, 0.0, h]), np.array([0.0, 0.0, 1.0])) for h in heights]
    return P, sections


def test_section_hull_is_the_hull_when_the_window_holds_every_section():
    P, sections = _sections([0.04, 0.03, 0.04], [0.0, 0.02, 0.04])
    probe = np.random.default_rng(0).uniform(-0.05, 0.05, (500, 3))
    full = HullMean(width=0.005).fit(P, np.zeros(len(P)))
    union = SectionHullMean(width=0.005, sections=sections, window=3).fit(
        P, np.zeros(len(P)))
    np.testing.assert_allclose(union(probe), full(probe), atol=1e-12)


def test_section_hull_leaves_a_waist_between_sections_outside():
    P, sections = _sections([0.04, 0.01, 0.04], [0.0, 0.02, 0.04])
    waist = np.array([[0.03, 0.0, 0.02]])  # inside the hull of all, outside both pair hulls
    full = HullMean(width=0.005).fit(P, np.zeros(len(P)))
    pairs = SectionHullMean(width=0.005, sections=sections, window=2).fit(
        P, np.zeros(len(P)))
    assert full(waist)[0] == -1.0
    assert pairs(waist)[0] == 1.0
