"""The measuring tools of benchmarks/bench_blind_spots.py.

``benchmarks/`` is not a package: the modules are loaded from their files.
"""

import math
import types

import numpy as np
import pytest
import trimesh

from benchmark_module import load_benchmark as _load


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
