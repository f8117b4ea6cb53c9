"""``wraps.json``: recorded wraps in and out, one wrap record to and from a WrapObservation.

``wraps.json`` (one document per ``posecom wrap`` run, SI units, world frame)::

    {
      "format": "posecom.wraps/1",
      "robot": {<RobotSpec fields>, "radius": ..., "base": 4x4},
      "object": {"name": ..., "source": ..., "transform": 4x4},
      "wrap_set": [{"index", "direction", "tilt", "normal", "point"}],  (optional)
      "wraps": [{"plane": {"index", "tilt", "normal"}, "direction", "status", "reason",
                 "initial_config", "final_config", "trajectory",
                 "contacts": [{"point", "normal", "tangent", "section", "taxel"}],
                 "arm_points", "swept_points", "enclosing_steps", "advancing_steps",
                 "queries", "time_ms"}]
    }

Configurations are lists of [s, kappa, phi] rows. A real robot writes the same schema (plane,
contacts with normals, arm points) for ``posecom estimate``.
"""

import json
from pathlib import Path

WRAPS_FORMAT = "posecom.wraps/1"
#: The directions a wrap record may name: the paper's two initial configurations and
#: ``cw-low`` (posecom.wrapping.planes; the schema's enum lists the same).
WRAP_DIRECTIONS = ("ccw", "cw", "cw-low")


def wraps_document(spec, obj, results, turntable=None, wrap_set=None):
    """The ``wraps.json`` document for a robot, a placed object and a list of WrapResult.

    With a :class:`~posecom.simulator.turntable.Turntable`, its axis and angles are recorded as
    ``turntable`` (the wraps are then in the object frame, docs/wraps-json.md). With
    ``wrap_set`` (the robot's planes, WrapPlane or CandidatePlane), every wrap it can make is
    recorded as ``wrap_set``: ``posecom estimate`` then recommends among those planes.
    """
    document = {
        "format": WRAPS_FORMAT,
        "robot": spec.to_dict(),
        "object": {"name": obj.name, "source": obj.source,
                   "transform": obj.transform.tolist()},
        "wraps": [r.to_dict() for r in results],
    }
    if turntable is not None:
        document["turntable"] = turntable.to_dict()
    if wrap_set is not None:
        document["wrap_set"] = [wrap_set_entry(p) for p in wrap_set]
    return document


def wrap_set_entry(plane):
    """One ``wrap_set`` entry: a plane's index, direction, tilt (rad), unit normal and point."""
    point = plane.origin if hasattr(plane, "origin") else plane.point
    return {"index": int(plane.index), "direction": plane.direction, "tilt": float(plane.tilt),
            "normal": [float(v) for v in plane.normal], "point": [float(v) for v in point]}


def recorded_wrap_set(document):
    """The candidate planes of a document's ``wrap_set`` (a list of CandidatePlane), or None."""
    import numpy as np

    from ..session.settings import CandidatePlane

    entries = document.get("wrap_set")
    if not entries:
        return None
    return [CandidatePlane(int(e["index"]), e["direction"],
                           np.asarray(e.get("point", [0.0, 0.0, 0.0]), float),
                           np.asarray(e["normal"], float) / np.linalg.norm(e["normal"]),
                           float(e.get("tilt", float("nan")))) for e in entries]


def observation_from_record(record, where="wrap"):
    """A :class:`~posecom.gpis.data.WrapObservation` from one ``wraps`` entry of the schema.

    Needs ``plane`` (``index``, ``normal``; ``point`` defaults to the base point, the origin),
    ``direction``, ``contacts`` (each with ``point`` and ``normal``) and ``arm_points``;
    ``status`` defaults to ``complete``, ``swept_points`` to none.
    """
    import numpy as np

    from ..errors import DataError
    from ..gpis.data import WrapObservation

    try:
        plane = record["plane"]
        contacts = record.get("contacts", [])
        points = np.array([c["point"] for c in contacts], dtype=float).reshape(-1, 3)
        normals = np.array([c["normal"] for c in contacts], dtype=float).reshape(-1, 3)
        arm = np.array(record.get("arm_points", []), dtype=float).reshape(-1, 3)
        swept = np.array(record.get("swept_points", []), dtype=float).reshape(-1, 3)
        normal = np.array(plane["normal"], dtype=float).reshape(3)
        point = np.array(plane.get("point", [0.0, 0.0, 0.0]), dtype=float).reshape(3)
        obs = WrapObservation(int(plane["index"]), str(record.get("direction", "ccw")), point,
                              normal / np.linalg.norm(normal), points, normals, arm,
                              record.get("status", "complete") == "complete",
                              float(plane.get("tilt", float("nan"))), swept)
    except (KeyError, TypeError, ValueError, IndexError, OverflowError) as err:
        raise DataError(f"{where}: malformed wrap record ({type(err).__name__}: {err}); see "
                        f"docs/wraps-json.md for the schema") from None
    if obs.direction not in WRAP_DIRECTIONS:
        raise DataError(f"{where}: direction must be one of {', '.join(WRAP_DIRECTIONS)}, got "
                        f"{obs.direction!r}")
    return obs


def observation_record(observation):
    """The ``wraps`` entry of a :class:`~posecom.gpis.data.WrapObservation` (the estimator's
    fields only): :func:`observation_from_record` gives it back, every number bit for bit but
    the plane normal, normalised again (it does not enter T)."""
    o = observation
    return {"plane": {"index": int(o.plane_index), "tilt": float(o.tilt),
                      "normal": [float(v) for v in o.plane_normal],
                      "point": [float(v) for v in o.plane_point]},
            "direction": o.direction, "status": "complete" if o.complete else "partial",
            "contacts": [{"point": p, "normal": n} for p, n in
                         zip(o.contact_points.tolist(), o.contact_normals.tolist(), strict=True)],
            "arm_points": o.arm_points.tolist(), "swept_points": o.swept_points.tolist()}


def read_wraps(path):
    """Read a ``wraps.json`` (from ``posecom wrap`` or a real robot), checked.

    The schema and the physical checks of :func:`posecom.io.recorded.check_document` come first:
    a bad document raises one :class:`~posecom.errors.DataError` naming its first bad field.

    Returns
    -------
    document : dict
    observations : list of WrapObservation
    """
    from ..errors import DataError
    from .recorded import check_document

    path = Path(path)
    if not path.is_file():
        raise DataError(f"data file not found: {path}")
    try:  # bytes: json detects UTF-8 (with or without a BOM), UTF-16 and UTF-32 (RFC 8259)
        document = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: not valid JSON ({err}); fix the file (docs/wraps-json.md)") \
            from None
    except RecursionError:
        raise DataError(f"{path}: nested too deeply to be recorded wraps; see "
                        f"docs/wraps-json.md") from None
    check_document(document, str(path))
    return document, [observation_from_record(w, f"{path}: wraps[{i}]")
                      for i, w in enumerate(document["wraps"])]
