"""Hostile recorded data for ``posecom estimate`` (docs/reliability.md): a one-line error, a
warning, or the right estimate; never a traceback, a hang or a silent wrong answer."""

import copy
import json
import time

import numpy as np
import pytest

from hostile import make_wraps_doc, refused
from hostile import write_doc as _write
from posecom import budget
from posecom.io import read_wraps


@pytest.fixture(scope="module")
def wraps_doc(scene_objects):
    return make_wraps_doc(scene_objects)


# --------------------------------------------------------------------------- recorded data
def _set(path, value):
    """A mutation of the document: set the value at a path of keys and indices."""
    def mutate(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value(node[path[-1]]) if callable(value) else value
    return mutate


def _drop(path):
    def mutate(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return mutate


def _scale_points(factor):
    def mutate(doc):
        for w in doc["wraps"]:
            for c in w["contacts"]:
                c["point"] = [factor * v for v in c["point"]]
            w["arm_points"] = [[factor * v for v in p] for p in w["arm_points"]]
    return mutate


def _flip_normals(doc):
    for w in doc["wraps"]:
        for c in w["contacts"]:
            c["normal"] = [-v for v in c["normal"]]


def _flip_first_wrap(doc):
    for c in doc["wraps"][0]["contacts"]:  # 16 of 85 contacts: the whole rule passes
        c["normal"] = [-v for v in c["normal"]]


def _tilt_first_plane(deg):
    """wraps[0]'s plane turned by ``deg`` about x, its tilt with it: the data consistent, off
    the wrap set's plane (its contacts stay within the arm's reach of the plane)."""
    def mutate(doc):
        plane = doc["wraps"][0]["plane"]
        tilt = plane["tilt"] + np.radians(deg)
        plane["normal"], plane["tilt"] = [0.0, -np.sin(tilt), np.cos(tilt)], tilt
    return mutate


def _shift_first_plane(cm):
    """wraps[0]'s plane and every point of it moved ``cm`` along its normal: the data
    consistent, in a frame that is not the base's (the plane off the wrap set's)."""
    def mutate(doc):
        w = doc["wraps"][0]
        shift = np.asarray(w["plane"]["normal"]) * cm / 100
        w["plane"]["point"] = (np.asarray(w["plane"].get("point", [0, 0, 0])) + shift).tolist()
        for c in w["contacts"]:
            c["point"] = (np.asarray(c["point"]) + shift).tolist()
        for key in ("arm_points", "swept_points"):
            w[key] = (np.asarray(w.get(key, [])).reshape(-1, 3) + shift).tolist()
    return mutate


def _dense_arm_points(doc):
    """Every wrap's arm points resampled 10 times as densely (a shape sensor's)."""
    for w in doc["wraps"]:
        a = np.asarray(w["arm_points"]).reshape(-1, 3)
        t = np.linspace(0, len(a) - 1, 10 * len(a))
        w["arm_points"] = np.column_stack([np.interp(t, np.arange(len(a)), a[:, k])
                                           for k in range(3)]).tolist()


def _many_contacts(count, wraps=1):
    def mutate(doc):
        for w in doc["wraps"][:wraps]:
            w["contacts"] = (w["contacts"] * (count // len(w["contacts"]) + 1))[:count]
    return mutate


NAN, INF = float("nan"), float("inf")
C3 = ("wraps", 0, "contacts", 3)


@pytest.mark.parametrize(("mutate", "fragments"), [
    (_set((*C3, "point"), [NAN, 0.05, 0.02]), ("wraps[0].contacts[3].point: NaN",)),
    (_set(("wraps", 1, "arm_points", 1), [0.05, INF, 0.02]), ("wraps[1].arm_points[1]: inf",)),
    (_set(("wraps", 1, "swept_points"), [[0.05, 0.05, 0.0], [0.05, NAN, 0.02]]),
     ("wraps[1].swept_points[1]: NaN",)),
    (_set(("wraps", 0, "plane", "index"), 99), ("wraps[0].plane.index: 99 is not a plane",)),
    (_set(("wraps", 0, "status"), "maybe"), ('wraps[0].status: "maybe" is not one of',)),
    (_drop(("wraps", 1, "contacts")), ("wraps[1].contacts: missing",)),
    (_drop(("wraps", 1, "arm_points")), ("wraps[1].arm_points: missing",)),
    (_set(("wraps", 0, "plane", "tilt"), NAN), ("wraps[0].plane.tilt: NaN",)),
    (_set(("wraps", 0, "plane", "tilt"), 35.72),
     ("wraps[0].plane.tilt: 35.72 is not a tilt from the table in radians, 0 to pi/2 (in "
      "degrees? 35.72 deg is 0.6234 rad)",)),
    (_set(("wraps", 0, "plane", "tilt"), -0.3), ("plane.tilt: -0.3 is not a tilt",)),
    (_set(("wraps", 0, "plane", "normal"), [0, 0, 0]), ("plane.normal: zero vector",)),
    (_set(("wraps", 0, "plane", "normal"), [0, 0, 2]), ("not a unit vector (norm 2)",)),
    (_set(("format",), "posecom.wraps/99"), ("a version this posecom does not read",)),
    (_set(("format",), "something/1"), ("not posecom recorded wraps",)),
    (_drop(("format",)), ("format: missing",)),
    (_set(("wraps",), lambda w: w + w), ("wraps[3]: a copy of wraps[0]",)),
    (_set((*C3, "point"), lambda p: [p[0], p[1], -5.0]), ("contacts[3].point", "5 m outside",
                                                          "wrong units")),
    (_scale_points(1000.0), ("millimetres?", "divide by 1000")),
    (_flip_normals, ("contact normals point into the object", "flip their sign")),
    (_set(("wrap_set",), [{"index": 0, "direction": "ccw", "normal": [0, 0, 2]}]),
     ("wrap_set[0].normal: not a unit vector",)),
    (_set(("wrap_set",), [{"index": 0, "direction": "ccw", "normal": [0, 0, 1]}] * 2),
     ("wrap_set[1]: plane 0 ccw again",)),
    (_set(("wrap_set",), [{"index": 0, "direction": "up", "normal": [0, 0, 1]}]),
     ("wrap_set[0].direction",)),
    (_set(("wrap_set",), [{"index": 0, "direction": "ccw", "normal": [0, 0, 1]}]),
     ("wraps[0].plane.index:", "is not a plane of the wrap set")),
    (_set((*C3, "normal"), [0, 0, 2]), ("contacts[3].normal: not a unit vector",)),
    (_set((*C3, "point"), ["0.05", 0, 0]), ("contacts[3].point[0]: expected a number",)),
    (_set((*C3, "point"), [0.05, 0.05]), ("contacts[3].point: expected 3 numbers, got 2",)),
    (_set((*C3, "point"), None), ("expected a list, got null",)),
    (_set(("wraps", 0, "direction"), "up"), ('"up" is not one of "ccw", "cw"',)),
    (_set(("wraps", 0, "plane", "index"), -1), ("plane.index: -1 is below 0",)),
    (_set(("wraps", 0, "plane", "index"), True), ("expected an integer, got true/false",)),
    (_set(("wraps", 0, "plane", "index"), 2.5), ("expected an integer",)),
    (_set((*C3, "point"), [10**400, 0.05, 0.02]), ("contacts[3].point: inf",)),
    (_set(("wraps", 0, "plane", "tilt"), 10**400), ("plane.tilt:",)),
    (_set(("wraps",), {}), ("wraps: expected a list",)),
    (_set(("wraps",), []), ("wraps: no wraps",)),
    (_set(("wraps", 0, "contacts", 0), "x"), ("contacts[0]: expected an object",)),
])
def test_estimate_refuses_recorded_data(run, tmp_path, wraps_doc, mutate, fragments):
    doc = copy.deepcopy(wraps_doc)
    mutate(doc)
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    start = time.perf_counter()
    line = refused(run("estimate", "--data", path, "--out", tmp_path / "e"), *fragments)
    assert time.perf_counter() - start < 10
    assert line.startswith(f"error: {path}: ") and "; " in line  # where, then what to do
    assert not (tmp_path / "e").exists()  # refused before any work


def test_estimate_refuses_contacts_too_many_to_read(run, tmp_path, wraps_doc, monkeypatch):
    monkeypatch.setattr(budget, "machine_memory", lambda: 2 * 2**30)  # 1 GB for a run
    doc = copy.deepcopy(wraps_doc)
    _many_contacts(600_000)(doc)
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    refused(run("estimate", "--data", path, "--out", tmp_path / "e"), "600,069 contacts",
            "reading them needs", "thin the recorded contacts")


@pytest.mark.parametrize(("content", "fragments"), [
    (b"", ("not valid JSON",)),
    (b"\xff\xfe\x00garbage", ("not valid JSON",)),
    (b"[" * 100_000, ("nested too deeply",)),
    (b"[1, 2, 3]", ("(document): expected an object",)),
    (b"NaN", ("(document): expected an object",)),
])
def test_estimate_refuses_a_file_that_is_not_wraps(run, tmp_path, content, fragments):
    path = tmp_path / "data.json"
    path.write_bytes(content)
    refused(run("estimate", "--data", path, "--out", tmp_path / "e"), *fragments)


@pytest.mark.parametrize(("args", "fragments"), [
    (("--data", "/no/such.json"), ("data file not found",)),
    (("--offset", 0.5), ("offset 0.5 m",)),
    (("--seed", -1), ("seed must be",)),
    (("--grid-step", 0.0002), ("grid points",)),
    (("--region", "0,100,0,100,0,80"), ("grid points", "100 m wide", "wrong units?")),
])
def test_estimate_refuses_options(run, tmp_path, wraps_doc, args, fragments):
    path = tmp_path / "data.json"
    path.write_text(json.dumps(wraps_doc))
    refused(run("estimate", "--data", path, "--out", tmp_path / "e", *args), *fragments)


@pytest.mark.parametrize(("mutate", "warning"), [
    (lambda d: d["wraps"].append(dict(d["wraps"][0], contacts=d["wraps"][0]["contacts"][:-1])),
     "wraps[3] wraps plane 2 ccw again (first in wraps[0])"),
    (_tilt_first_plane(2.0), "wraps[0].plane.normal is 2.0 deg from plane 2"),
    (_shift_first_plane(1.0), "wraps[0].plane.point is 1.0 cm from plane 2 of the wrap set"),
    (_dense_arm_points, "times denser than the robot's arm_point_spacing 0.02 m"),
    (_flip_first_wrap, "wraps[0] (plane 2ccw): 16 of its 16 contact normals point into the "
                       "object"),
    (lambda d: d.pop("robot"), "names no robot (no 'robot' block): the default preset's arm"),
    (_set((*C3, "point"), lambda p: [p[0], p[1], -0.01]), "lie outside the query region"),
])
def test_estimate_warns_and_goes_on(run, tmp_path, wraps_doc, mutate, warning):
    doc = copy.deepcopy(wraps_doc)
    mutate(doc)
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures")
    assert result.exit_code == 0, result.output
    assert any(line.startswith("warning:") and warning in line
               for line in result.output.splitlines()), result.output
    assert (tmp_path / "e" / "estimate.ply").exists()


def test_wraps_off_their_plane_give_one_warning(run, tmp_path, wraps_doc):
    # the data are right, the wrap set is not the robot's: 12 tilts where it had 16
    path = tmp_path / "data.json"
    path.write_text(json.dumps(wraps_doc))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures",
                 "--planes", 12)
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if "of the wrap set" in line]
    assert len(lines) == 1 and "(and 2 more wraps off their plane)" in lines[0], lines


def test_contacts_off_their_recorded_plane_are_refused(run, tmp_path, wraps_doc):
    # every plane recorded as the table's while the contacts lie on tilted planes: the data
    # are wrong, not the set (before: one warning, and the estimate made)
    doc = copy.deepcopy(wraps_doc)
    for w in doc["wraps"]:
        w["plane"]["normal"] = [0.0, 0.0, 1.0]
        del w["plane"]["tilt"]  # (a tilt left as it was is refused first: see the next test)
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    refused(run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures"),
            "wraps[2] (plane 8ccw): its contacts lie 3.5 cm from its plane",
            "record the plane the wrap was made on")


def test_high_rate_contacts_give_the_estimate_of_the_skin_they_repeat(tmp_path, wraps_doc):
    """Each contact recorded 150 times (12,750 contacts, 38,000+ rows before thinning):
    thinned, T is the original's row for row, so the estimate is the same."""
    from posecom.robot.spec import get_preset
    from posecom.session.explore import estimate_recorded, settings_from_options
    from posecom.simulator.session import candidate_planes, planes_for

    dense = copy.deepcopy(wraps_doc)
    for w in dense["wraps"]:
        w["contacts"] = [c for c in w["contacts"] for _ in range(150)]
    estimates = []
    for doc in (wraps_doc, dense):
        path = _write(tmp_path / f"{len(estimates)}.json", doc)
        _, observations = read_wraps(path)
        s = settings_from_options()
        candidates = candidate_planes(planes_for(get_preset("default"), s.region))
        estimates.append(estimate_recorded(observations, candidates, s).assessment)
    assert sum(len(w["contacts"]) for w in dense["wraps"]) > 10_000
    a, b = estimates
    assert len(a.training_set) == len(b.training_set)
    np.testing.assert_allclose(b.training_set.X, a.training_set.X, atol=1e-15)
    np.testing.assert_allclose(b.model.theta_, a.model.theta_, rtol=1e-9)  # centroids: 1 ulp
    np.testing.assert_allclose(b.isosurface.vertices, a.isosurface.vertices, atol=1e-9)


def test_estimate_says_what_it_is_doing_before_the_fit(run, tmp_path, wraps_doc):
    path = tmp_path / "data.json"
    path.write_text(json.dumps(wraps_doc))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures")
    assert result.exit_code == 0, result.output
    assert result.output.splitlines()[0].startswith("3 wraps,")
    assert "fitting the GPIS (about" in result.output.splitlines()[0]
    refused(run("estimate", "--data", path, "--out", tmp_path / "e"), "already holds a run")




def test_a_tilt_that_is_not_its_normals_is_refused(run, tmp_path, wraps_doc):
    doc = copy.deepcopy(wraps_doc)
    doc["wraps"][1]["plane"]["tilt"] = 1.2  # within 0 to pi/2, but not the normal's angle
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    refused(run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures"),
            "wraps[1].plane.tilt: 1.2 rad, but its normal is", "one of the two is wrong")


def test_estimate_with_every_plane_wrapped_says_whether_it_is_known(run, tmp_path, wraps_doc):
    """The wrap set is the wraps' own planes: no recommendation, and a line on whether the
    estimate is known (before: "planes exhausted" alone)."""
    doc = copy.deepcopy(wraps_doc)
    doc["wrap_set"] = [{"index": w["plane"]["index"], "direction": w["direction"],
                        "normal": w["plane"]["normal"], "point": w["plane"]["point"]}
                       for w in doc["wraps"]]
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures")
    assert result.exit_code == 0, result.output
    assert "no recommendation: planes exhausted" in result.output
    said = [line for line in result.output.splitlines()
            if line.startswith(("the estimate is known", "warning: the estimate is not known"))]
    assert len(said) == 1, result.output
    assert said[0].endswith("all of them wrapped already") or "known:" in said[0]


def _mirror_z(wraps):
    """The wraps' points and normals with z negated (a frame with z down)."""
    def mutate(doc):
        flip = np.array([1.0, 1.0, -1.0])
        for w in (doc["wraps"][i] for i in wraps):
            w["plane"]["normal"] = (np.asarray(w["plane"]["normal"]) * flip).tolist()
            w["plane"].pop("tilt", None)
            for c in w["contacts"]:
                c["point"] = (np.asarray(c["point"]) * flip).tolist()
                c["normal"] = (np.asarray(c["normal"]) * flip).tolist()
                c.pop("tangent", None)
            for key in ("arm_points", "swept_points"):
                w[key] = (np.asarray(w.get(key, [])).reshape(-1, 3) * flip).tolist()
    return mutate


@pytest.mark.parametrize(("mutate", "cause"), [
    (_mirror_z((0, 1, 2)), "in wraps[0], wraps[1], wraps[2] (kept as data; every contact is "
                           "below the table: is the data's z axis up?)"),
    (_mirror_z((1,)), "in wraps[1] (kept as data; are those wraps in the frame of the others"),
    (_set((*C3, "point"), lambda p: [p[0], p[1], -0.01]),
     "1 recorded contacts lie outside the query region [[0.0, 0.2], [0.0, 0.2], [0.0, 0.3]], "
     "in wraps[0] (kept as data; wrong units, or a wrong --region?)"),
])
def test_contacts_outside_the_region_are_said_with_their_wraps_and_likely_cause(
        run, tmp_path, wraps_doc, mutate, cause):
    doc = copy.deepcopy(wraps_doc)
    mutate(doc)
    path = tmp_path / "data.json"
    path.write_text(json.dumps(doc))
    result = run("estimate", "--data", path, "--out", tmp_path / "e", "--no-figures")
    assert "Traceback" not in result.output
    warnings = [line for line in result.output.splitlines() if "outside the query" in line]
    assert len(warnings) == 1 and cause in warnings[0], result.output


@pytest.mark.parametrize("encode", [
    lambda text: b"\xef\xbb\xbf" + text.encode(),           # UTF-8 with a BOM (Notepad)
    lambda text: text.encode("utf-16"),                     # PowerShell's `>`
    lambda text: text.replace("\n", "\r\n").encode(),       # Windows line ends
])
def test_a_file_in_another_unicode_encoding_is_read(wraps_doc, tmp_path, encode):
    from posecom.io import read_wraps

    text = json.dumps(wraps_doc, indent=1)
    (tmp_path / "plain.json").write_text(text)
    (tmp_path / "data.json").write_bytes(encode(text))
    document, observations = read_wraps(tmp_path / "data.json")
    assert document == read_wraps(tmp_path / "plain.json")[0] and len(observations) == 3
