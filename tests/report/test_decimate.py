import numpy as np
import pytest
import trimesh

from posecom.report.decimate import decimate_mesh, evenly
from posecom.report.run_data import plane_polygon


def test_decimate_keeps_the_shape_within_the_budget():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)  # 5120 faces
    values = sphere.vertices[:, 2].copy()
    v, f, val = decimate_mesh(sphere.vertices, sphere.faces, values, max_faces=1000)
    assert 300 < len(f) <= 1000
    radius = np.linalg.norm(v, axis=1)
    assert np.all(np.abs(radius - 0.05) < 0.005)  # within a cell of the surface
    assert f.min() == 0 and f.max() == len(v) - 1  # every vertex used, indices valid
    # Averaged values stay in range and follow the height.
    assert val.min() >= values.min() - 1e-12 and val.max() <= values.max() + 1e-12
    assert np.corrcoef(val, v[:, 2])[0, 1] > 0.99


def test_decimate_leaves_a_small_mesh_alone_and_checks_the_budget():
    box = trimesh.creation.box()
    v, f, val = decimate_mesh(box.vertices, box.faces, None, max_faces=100)
    assert np.array_equal(f, box.faces) and val is None
    with pytest.raises(ValueError, match="max_faces"):
        decimate_mesh(box.vertices, box.faces, None, max_faces=0)


def test_evenly_keeps_the_ends():
    assert evenly(5, 10).tolist() == [0, 1, 2, 3, 4]
    assert evenly(101, 5).tolist() == [0, 25, 50, 75, 100]


def test_plane_polygon_cuts_the_box():
    region = [[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]]
    square = plane_polygon([0, 0, 0.1], [0, 0, 1], region)
    assert square.shape == (4, 3)
    assert np.allclose(square[:, 2], 0.1)
    assert sorted(map(tuple, np.round(square[:, :2], 9))) == [(0, 0), (0, 0.2), (0.2, 0),
                                                              (0.2, 0.2)]
    # A plane through a corner (the wrap planes pass through the arm base at the origin).
    tilted = plane_polygon([0, 0, 0], [0, -np.sin(0.4), np.cos(0.4)], region)
    assert tilted.shape == (4, 3)
    assert np.allclose(tilted @ [0, -np.sin(0.4), np.cos(0.4)], 0.0, atol=1e-12)
    assert plane_polygon([0, 0, 1.0], [0, 0, 1], region) is None
