"""Checking recorded wraps (``wraps.json``): the published schema, then physical checks.

The schema (``posecom/io/schemas/wraps-1.schema.json``, JSON Schema 2020-12, checked with
``jsonschema``) fixes the shape of a document; the checks here add what a schema cannot say
(docs/wraps-json.md, "Checks"). Every problem is one line naming the first bad field by its
path, e.g. ``wraps[0].contacts[3].point: NaN``, and what to do.

Errors (:class:`~posecom.errors.DataError`): a document that is not of the schema, an unknown
format version, a coordinate that is NaN or infinite, a normal that is zero or not of unit
length within :data:`UNIT_TOLERANCE`, a wrap that is an exact copy of an earlier one, a point
farther outside the query region than the region's largest side (wrong units), a plane index
the robot's wrap set does not have, contact normals that point into the object
(:func:`posecom.gpis.checks.check_outward_normals`). Warnings
(:class:`~posecom.errors.DataWarning`): a plane wrapped twice with different contacts (both
are used), a recorded plane off the wrap set's plane of the same index (its normal more than
1 deg from it, or its point more than 2 mm: :func:`posecom.gpis.checks.plane_mismatch`).
"""

import functools
import itertools
import json
import math
import warnings
from importlib import resources

import numpy as np

from ..errors import DataError, DataWarning, ResourceError
from ..gpis.checks import (
    UNIT_TOLERANCE,
    check_outward_normals,
    first_bad_row,
    normal_tilt,
    plane_mismatch,
)
from .wraps import WRAPS_FORMAT

SCHEMA_FILE = "wraps-1.schema.json"
DOCS = "docs/wraps-json.md"

#: A recorded point farther outside the query region than this many times the region's largest
#: side is an error (wrong units: millimetres read as metres put the data ~1000 x too far).
FAR_OUTSIDE_SIDES = 1.0
#: Largest difference (rad) between a recorded plane's tilt and its normal's angle from the
#: vertical (the tilt's definition; 1e-3 rad is 0.06 deg, the normal's own tolerance).
TILT_TOLERANCE = 1e-3
#: Schema errors looked at to find the first one in document order.
_MAX_ERRORS = 200


@functools.cache
def schema():
    """The published JSON Schema of ``wraps.json`` (format :data:`WRAPS_FORMAT`), a dict."""
    text = resources.files("posecom.io").joinpath("schemas", SCHEMA_FILE).read_text()
    return json.loads(text)


@functools.cache
def _validator():
    from jsonschema import Draft202012Validator

    return Draft202012Validator(schema())


def field_path(path):
    """``wraps[0].contacts[3].point`` from a sequence of keys and indices."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(document)"


def _short(value):
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    try:
        text = json.dumps(value)
    except (TypeError, ValueError, RecursionError):
        text = type(value).__name__
    return text if len(text) <= 40 else text[:37] + "..."


def _json_type(value):
    names = {dict: "an object", list: "a list", str: "a string", bool: "true/false",
             type(None): "null", int: "a number", float: "a number"}
    return names.get(type(value), type(value).__name__)


def _document_order(error, document):
    """Sort key of a schema error: its position in the document (keys in file order)."""
    key, node = [], document
    for part in error.absolute_path:
        if isinstance(node, dict):
            key.append(list(node).index(part) if part in node else len(node))
        else:
            key.append(part)
        node = node[part]
    return key


def _describe(error):
    """(path, problem) of one jsonschema error, in the user's words."""
    path, value, rule = list(error.absolute_path), error.instance, error.validator
    if rule == "required":
        missing = next(k for k in error.validator_value if k not in value)
        return field_path([*path, missing]), "missing (required)"
    if rule == "type":
        wanted = "an integer" if error.validator_value == "integer" else \
            _json_type(_EXAMPLE[error.validator_value])
        got = _json_type(value) if value is None else f"{_json_type(value)} {_short(value)}"
        return field_path(path), f"expected {wanted}, got {got}"
    if rule in ("enum", "const"):
        allowed = error.validator_value if rule == "enum" else [error.validator_value]
        return field_path(path), f"{_short(value)} is not one of " \
                                 f"{', '.join(json.dumps(a) for a in allowed)}"
    if rule in ("minItems", "maxItems") and path == ["wraps"]:
        return field_path(path), "no wraps (at least one is needed)"
    if rule in ("minItems", "maxItems"):
        return field_path(path), f"expected {error.validator_value} numbers, got {len(value)}"
    if rule == "minimum":
        return field_path(path), f"{_short(value)} is below {error.validator_value}"
    return field_path(path), error.message.splitlines()[0]


_EXAMPLE = {"object": {}, "array": [], "string": "", "number": 0.0, "integer": 0,
            "boolean": True, "null": None}


def _check_format(document, source):
    if not isinstance(document, dict):
        raise DataError(f"{source}: (document): expected an object with \"format\" and "
                        f"\"wraps\", got {_json_type(document)}; see {DOCS}")
    fmt = document.get("format")
    if fmt is None:
        raise DataError(f"{source}: format: missing; add \"format\": \"{WRAPS_FORMAT}\" "
                        f"(and check the rest against {DOCS})")
    if fmt != WRAPS_FORMAT:
        known = isinstance(fmt, str) and fmt.startswith("posecom.wraps/")
        what = "a version this posecom does not read" if known else "not posecom recorded wraps"
        raise DataError(f"{source}: format: {_short(fmt)} is {what} (it reads {WRAPS_FORMAT}); "
                        f"write that format ({DOCS}){' or update posecom' if known else ''}")


def check_schema(document, source="wraps.json"):
    """Raise :class:`DataError` on the first (in document order) departure from the schema."""
    _check_format(document, source)
    errors = list(itertools.islice(_validator().iter_errors(document), _MAX_ERRORS))
    if errors:
        first = min(errors, key=lambda e: _document_order(e, document))
        path, problem = _describe(first)
        raise DataError(f"{source}: {path}: {problem}; fix the data to the schema ({DOCS})")


_FIX = {"point": "every coordinate must be a finite number (m); fix or drop that contact",
        "normal": f"a normal must be a finite outward unit vector (length 1 within "
                  f"{UNIT_TOLERANCE:g}); fix or normalise it",
        "tangent": "a tangent must be finite; fix or drop it",
        "arm": "every coordinate must be a finite number (m); fix or drop that point"}


def _check_plane(where, plane, source):
    """A plane's unit normal, point and tilt, if given, finite (``where`` names it)."""
    for key, unit in (("normal", True), ("point", False)):
        if key in plane:
            _, problem = first_bad_row([plane[key]], unit)
            if problem:
                fix = ("a plane's normal must be a finite unit vector" if unit
                       else "it must be a finite point of the plane (m)")
                raise DataError(f"{source}: {where}.{key}: {problem}; {fix}")
    if "tilt" in plane and not (abs(plane["tilt"]) < 1e308 and math.isfinite(plane["tilt"])):
        raise DataError(f"{source}: {where}.tilt: {_short(plane['tilt'])}; give the "
                        f"plane's tilt from the table (rad) or leave the key out")
    tilt = plane.get("tilt", 0.0)
    if not -1e-6 <= tilt <= math.pi / 2 + 1e-6:  # 0: the table plane, pi/2: orthogonal to it
        hint = (f" (in degrees? {tilt:g} deg is {math.radians(tilt):.4g} rad)"
                if 0 < tilt <= 90 else "")
        raise DataError(f"{source}: {where}.tilt: {tilt:g} is not a tilt from the table in "
                        f"radians, 0 to pi/2{hint}; fix it or leave the key out")
    if "tilt" in plane and "normal" in plane:  # the tilt is the normal's angle from vertical
        of_normal = normal_tilt(plane["normal"])
        if abs(tilt - of_normal) > TILT_TOLERANCE:
            raise DataError(f"{source}: {where}.tilt: {tilt:g} rad, but its normal is "
                            f"{of_normal:.4g} rad ({math.degrees(of_normal):.1f} deg) from the "
                            f"table's: one of the two is wrong; fix it or leave the tilt out")


def _check_wrap_set(entries, source):
    """The recorded wrap set: finite unit normals, each plane and direction once."""
    seen = {}
    for i, entry in enumerate(entries):
        _check_plane(f"wrap_set[{i}]", entry, source)
        key = (int(entry["index"]), entry["direction"])
        if key in seen:
            raise DataError(f"{source}: wrap_set[{i}]: plane {key[0]} {key[1]} again (first in "
                            f"wrap_set[{seen[key]}]); list each wrap of the set once")
        seen[key] = i


def _check_wrap(i, wrap, source):
    _check_plane(f"wraps[{i}].plane", wrap["plane"], source)
    contacts = wrap["contacts"]
    for key, unit in (("point", False), ("normal", True), ("tangent", False)):
        rows = [c.get(key, [0.0, 0.0, 0.0]) for c in contacts]
        j, problem = first_bad_row(rows, unit)
        if problem:
            raise DataError(f"{source}: wraps[{i}].contacts[{j}].{key}: {problem}; {_FIX[key]}")
    for key in ("arm_points", "swept_points"):
        j, problem = first_bad_row(wrap.get(key, []), False)
        if problem:
            raise DataError(f"{source}: wraps[{i}].{key}[{j}]: {problem}; {_FIX['arm']}")


def _check_repeats(wraps, source):
    """Error on a wrap that copies an earlier one, warning on a plane wrapped twice."""
    seen = {}
    for i, wrap in enumerate(wraps):
        key = (int(wrap["plane"]["index"]), wrap["direction"])
        data = json.dumps([wrap["contacts"], wrap["arm_points"]], sort_keys=True)
        for j, earlier in seen.get(key, []):
            name = f"plane {key[0]} {key[1]}"
            if earlier == data:
                raise DataError(f"{source}: wraps[{i}]: a copy of wraps[{j}] ({name}, the same "
                                f"{len(wrap['contacts'])} contacts); remove the copy (each "
                                f"wrap once, or the points count twice)")
            warnings.warn(f"{source}: wraps[{i}] wraps {name} again (first in wraps[{j}]) with "
                          f"other contacts; both are used", DataWarning, stacklevel=3)
        seen.setdefault(key, []).append((i, data))


def check_document(document, source="wraps.json"):
    """The schema, then the physical checks of every wrap; raise on the first problem.

    Parameters
    ----------
    document : object
        The parsed JSON.
    source : str
        Where the document came from, for the messages.

    Raises
    ------
    DataError
        One line: the source, the path of the first bad field, the problem and the fix.
    """
    _check_format(document, source)
    wraps = document.get("wraps")
    if isinstance(wraps, list):  # before the schema, which takes 0.2 ms a contact
        from ..budget import check_contact_count

        try:
            check_contact_count(sum(len(w["contacts"]) for w in wraps if isinstance(w, dict)
                                    and isinstance(w.get("contacts"), list)))
        except ResourceError as err:  # the reader raises DataError only
            raise DataError(f"{source}: {err}") from None
    check_schema(document, source)
    for i, wrap in enumerate(document["wraps"]):
        _check_wrap(i, wrap, source)
    _check_repeats(document["wraps"], source)
    check_outward_normals([([c["point"] for c in w["contacts"]],
                            [c["normal"] for c in w["contacts"]]) for w in document["wraps"]],
                          source)
    _check_wrap_set(document.get("wrap_set", []), source)


def _far_outside(points, region, far):
    """(index, distance) of the first point more than ``far`` (m) outside ``region``."""
    region = np.asarray(region, float)
    gap = np.maximum(region[:, 0] - points, points - region[:, 1]).clip(min=0.0)
    far_rows = np.flatnonzero(np.linalg.norm(gap, axis=1) > far)
    if not far_rows.size:
        return None, 0.0
    return int(far_rows[0]), float(np.linalg.norm(gap[far_rows[0]]))


def check_in_region(observations, region, source="wraps.json", reach=None):
    """Refuse recorded points far outside the query region: wrong units or a wrong region.

    A contact more than :data:`FAR_OUTSIDE_SIDES` times the region's largest side outside it
    is an error naming the point (contacts lie on the object, which the region holds); an arm
    point, anywhere the arm goes, only beyond ``reach`` (m, the arm's length; the region's
    side if not given). Points just outside are data (the CLI warns).
    """
    side = FAR_OUTSIDE_SIDES * float(np.ptp(np.asarray(region, float), axis=1).max())
    for i, obs in enumerate(observations):
        arm_far = max(side, reach or 0.0)
        for key, rows, far in (("contacts", obs.contact_points, side),
                               ("arm_points", obs.arm_points, arm_far),
                               ("swept_points", obs.swept_points, arm_far)):
            rows = np.asarray(rows, float).reshape(-1, 3)
            j, dist = _far_outside(rows, region, far)
            if j is None:
                continue
            where = f"wraps[{i}].contacts[{j}].point" if key == "contacts" else \
                f"wraps[{i}].{key}[{j}]"
            hint = " millimetres? posecom reads metres (divide by 1000)" \
                if np.abs(rows).max() > 10 else " (posecom reads metres)"
            raise DataError(f"{source}: {where}: {np.round(rows[j], 4).tolist()} lies "
                            f"{dist:.3g} m outside the query region "
                            f"{np.asarray(region).tolist()}: wrong units?{hint}; give the data "
                            f"in metres, or the --region that holds the object")


def outside_region(observations, region):
    """What a warning says of recorded contacts outside the query region: how many, in which
    wraps, and the likely cause ("" if none is). All contacts below the region's floor say
    the data's z axis points down (the world frame is z up, the table the floor:
    docs/wraps-json.md); most of a few wraps' contacts outside, that those wraps are in
    another frame."""
    region = np.asarray(region, float)
    rows = []  # (wrap, contacts outside, of them below the floor, contacts)
    for i, obs in enumerate(observations):
        p = np.asarray(obs.contact_points, float).reshape(-1, 3)
        out = np.any((p < region[:, 0]) | (p > region[:, 1]), axis=1)
        rows.append((i, int(out.sum()), int((p[out, 2] < region[2, 0]).sum()), len(p)))
    hit = [r for r in rows if r[1]]
    if not hit:
        return ""
    total, touched = sum(r[1] for r in hit), sum(1 for r in rows if r[3])
    where = ", ".join(f"wraps[{r[0]}]" for r in hit[:3]) + (
        f" and {len(hit) - 3} more" if len(hit) > 3 else "")
    if total == sum(r[2] for r in rows) == sum(r[3] for r in rows):
        cause = "every contact is below the table: is the data's z axis up?"
    elif len(hit) < touched / 2 and all(2 * r[1] > r[3] for r in hit):
        cause = "are those wraps in the frame of the others, the robot base's?"
    else:
        cause = "wrong units, or a wrong --region?"
    return (f"{total} recorded contacts lie outside the query region {region.tolist()}, in "
            f"{where} (kept as data; {cause})")


#: Recorded arm points this many times denser than the robot's ``arm_point_spacing`` (median
#: spacing between a wrap's consecutive points) get a warning: each is a row of T.
DENSE_ARM_FACTOR = 4


def warn_dense_arm_points(observations, spacing, source="wraps.json"):
    """A DataWarning when the wraps' arm points are much denser than ``spacing`` (m, the
    robot's ``arm_point_spacing``): every arm point is a row of T, so a shape sensor's dense
    samples make the fit slower (and may switch it to local experts) for little gain."""
    gaps = [np.linalg.norm(np.diff(np.asarray(o.arm_points, float).reshape(-1, 3), axis=0),
                           axis=1) for o in observations]
    gaps = np.concatenate([g for g in gaps if len(g)] + [np.zeros(0)])
    if len(gaps) and np.median(gaps) * DENSE_ARM_FACTOR < spacing:
        warnings.warn(f"{source}: the arm points are {1e3 * np.median(gaps):.2g} mm apart "
                      f"(median), {spacing / np.median(gaps):.0f} times denser than the "
                      f"robot's arm_point_spacing {spacing:g} m: each is a row of T (slower "
                      f"fits); resample them every arm_point_spacing along the arm",
                      DataWarning, stacklevel=2)


def check_planes(observations, candidates, source="wraps.json", recorded_set=False,
                 turntable=False):
    """Refuse plane indices the wrap set does not have; warn on a plane that is not the set's.

    Parameters
    ----------
    observations : sequence of WrapObservation
    candidates : sequence of CandidatePlane
        The robot's wrap set (index, direction, unit normal).
    recorded_set : bool
        Whether the set is the file's own ``wrap_set`` (the advice is then to fix the file,
        not to give ``--planes``/``--region``).
    turntable : bool
        Whether the wraps were made on a turntable (the advice is then its frame).
    """
    by_index = {}
    for c in candidates:
        by_index.setdefault(c.index, c)
    if not by_index:
        return
    off = []  # (wrap, how far, plane index) of the wraps off their set plane
    for i, obs in enumerate(observations):
        plane = by_index.get(obs.plane_index)
        if plane is None:
            raise DataError(f"{source}: wraps[{i}].plane.index: {obs.plane_index} is not a "
                            f"plane of the wrap set (indices {min(by_index)}..{max(by_index)}"
                            f" for this region); record the index of the robot's plane (and "
                            f"list it in wrap_set), or give --planes/--region of the robot's "
                            f"wrap set")
        how = plane_mismatch(plane, obs.plane_normal, obs.plane_point)
        if how:
            off.append((i, how, obs.plane_index))
    if off:  # one warning for all of them: a wrong --planes puts most wraps off their plane
        i, how, index = off[0]
        field = "normal" if how.endswith("deg") else "point"
        more = f" (and {len(off) - 1} more wraps off their plane)" if len(off) > 1 else ""
        warnings.warn(f"{source}: wraps[{i}].plane.{field} is {how} from plane "
                      f"{index} of the wrap set{more}: the recommendation assumes the set's "
                      f"planes; {_plane_advice(recorded_set, turntable)}", DataWarning,
                      stacklevel=2)


def _plane_advice(recorded_set, turntable):
    """What to do about wraps off their wrap set's planes."""
    if turntable:
        return ("map each wrap into the table's angle-0 frame, its points by R(-angle) about "
                "the turntable axis (docs/wraps-json.md, \"Wraps made on a turntable\")")
    if recorded_set:
        return "fix the wrap's plane or the file's wrap_set (or the data's frame: the robot base's)"
    return "give --planes/--region of the robot's wrap set"

