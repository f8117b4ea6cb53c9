"""Fuzzing the recorded-data reader: whatever the file holds, a DataError or good data, never a
traceback (hypothesis, bounded runs)."""

import copy
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from posecom.errors import DataError
from posecom.io import read_wraps, wraps_document
from posecom.io.recorded import check_in_region, check_planes
from posecom.region import WORKSPACE_REGION
from posecom.simulator.session import candidate_planes
from posecom.wrapping.planes import planes_for_region
from posecom.wrapping.planner import plan_wrap

FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SCALARS = (st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.text(max_size=6)
           | st.integers(min_value=10**300, max_value=10**400)
           | st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
               ["ccw", "cw", "complete", "partial", "posecom.wraps/1", "posecom.wraps/2"]))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8) | st.sampled_from(
                          ["plane", "index", "normal", "point", "contacts", "arm_points",
                           "direction", "status", "tilt", "wraps", "format"]), inner, max_size=4),
                      max_leaves=12)


@pytest.fixture(scope="module")
def small_doc(scene_objects):
    """A valid document of two wraps, cut to four contacts and two arm points each."""
    from posecom.robot.spec import get_preset

    spec, sphere = get_preset("default"), scene_objects("sphere")
    planes = [p for p in planes_for_region(spec, WORKSPACE_REGION) if p.index in (3, 6)][:2]
    doc = json.loads(json.dumps(wraps_document(
        spec, sphere, [plan_wrap(sphere.distance, spec, p) for p in planes])))
    for w in doc["wraps"]:
        w["contacts"], w["arm_points"] = w["contacts"][:4], w["arm_points"][:2]
        w["trajectory"] = w["trajectory"][:1]
    return doc


def _paths(node, prefix=()):
    """Every path (keys and indices) in a JSON document, parents first."""
    yield prefix
    items = node.items() if isinstance(node, dict) else \
        enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        yield from _paths(child, (*prefix, key))


def _read(text):
    """read_wraps on a file holding ``text``, then the checks against the setup."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "data.json"
        path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "replace"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                document, observations = read_wraps(path)
                check_in_region(observations, WORKSPACE_REGION, str(path), reach=0.6)
                check_planes(observations, CANDIDATES, str(path))
            except DataError as err:
                assert "\n" not in str(err) and str(err).startswith(str(path))
                return None
    for obs in observations:  # accepted: every number the estimator gets is sound
        for rows in (obs.contact_points, obs.contact_normals, obs.arm_points):
            assert np.all(np.isfinite(rows)) and rows.ndim == 2 and rows.shape[1] == 3
        assert np.allclose(np.linalg.norm(obs.contact_normals, axis=1), 1.0, atol=1e-3)
    return observations


def _candidates():
    from posecom.robot.spec import get_preset

    return candidate_planes(planes_for_region(get_preset("default"), WORKSPACE_REGION))


CANDIDATES = _candidates()


@FUZZ
@given(data=st.data())
def test_mutated_documents_give_data_errors_only(small_doc, data):
    doc = copy.deepcopy(small_doc)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = data.draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if data.draw(st.booleans()):
            parent[path[-1]] = data.draw(VALUES)
        elif isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent.pop(path[-1])
    _read(json.dumps(doc))


@FUZZ
@given(document=VALUES)
def test_arbitrary_json_gives_data_errors_only(document):
    assert _read(json.dumps(document)) is None  # never a wraps document by chance


@FUZZ
@given(wraps=st.lists(VALUES, max_size=3))
def test_arbitrary_wraps_give_data_errors_only(wraps):
    _read(json.dumps({"format": "posecom.wraps/1", "wraps": wraps}))


@FUZZ
@given(raw=st.binary(max_size=300))
def test_arbitrary_bytes_give_data_errors_only(raw):
    _read(raw)


def test_the_valid_document_is_read(small_doc):
    observations = _read(json.dumps(small_doc))
    assert [len(o.contact_points) for o in observations] == [4, 4]
