"""The placed object a run recorded, read back (posecom.scene.record): where it was placed."""

import json

import numpy as np
import pytest

from posecom.errors import DataError
from posecom.scene.objects import builtin_object
from posecom.scene.record import object_from_record


def _record(obj):
    return json.loads(json.dumps({"name": obj.name, "source": obj.source,
                                  "transform": obj.transform.tolist()}))


def test_a_builtin_object_is_where_its_record_places_it():
    apple = builtin_object("apple")
    same = object_from_record(_record(apple))
    np.testing.assert_array_equal(same.mesh.vertices, apple.mesh.vertices)
    record = _record(apple)
    record["transform"][2][3] += 0.02  # moved 2 cm up, as a user may record it
    moved = object_from_record(record)
    np.testing.assert_allclose(moved.mesh.vertices, apple.mesh.vertices + [0, 0, 0.02],
                               atol=1e-12)
    assert moved.transform[2, 3] == pytest.approx(apple.transform[2, 3] + 0.02)
    np.testing.assert_array_equal(object_from_record({"source": "builtin:apple"}).mesh.vertices,
                                  apple.mesh.vertices)  # no transform: the built-in placement


def test_a_file_object_is_where_its_record_places_it(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(tmp_path / "box.stl")
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.08, 0.03)
    obj = object_from_record({"source": str(tmp_path / "box.stl"), "transform": T.tolist()})
    # (an STL holds float32 coordinates)
    np.testing.assert_allclose(obj.mesh.bounds, [[0.08, 0.055, 0.0], [0.12, 0.105, 0.06]],
                               atol=1e-8)
    for bad in ([[1, 0], [0, 1]], [[1, 0, 0], [0, 1]], "eye"):
        with pytest.raises(DataError, match="not a finite 4x4 matrix"):
            object_from_record({"source": "builtin:apple", "transform": bad})
