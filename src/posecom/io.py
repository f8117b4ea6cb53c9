"""Session files: ``wraps.json`` and atomic JSON writes.

``wraps.json`` (one document per ``posecom wrap`` run, SI units, world frame)::

    {
      "format": "posecom.wraps/1",
      "robot": {<RobotSpec fields>, "radius": ..., "base": 4x4},
      "object": {"name": ..., "source": ..., "transform": 4x4},
      "wraps": [{"plane": {"index", "tilt", "normal"}, "direction", "status", "reason",
                 "initial_config", "final_config", "trajectory",
                 "contacts": [{"point", "normal", "tangent", "section", "taxel"}],
                 "arm_points", "enclosing_steps", "advancing_steps", "queries", "time_ms"}]
    }

Configurations are lists of [s, kappa, phi] rows. A real robot writes the same schema (plane,
contacts with normals, arm points) for ``posecom estimate``.
"""

import json
import os
import tempfile
from pathlib import Path

WRAPS_FORMAT = "posecom.wraps/1"


def wraps_document(spec, obj, results):
    """The ``wraps.json`` document for a robot, a placed object and a list of WrapResult."""
    return {
        "format": WRAPS_FORMAT,
        "robot": spec.to_dict(),
        "object": {"name": obj.name, "source": obj.source,
                   "transform": obj.transform.tolist()},
        "wraps": [r.to_dict() for r in results],
    }


def write_json(path, document):
    """Write JSON atomically (temporary file, then rename): a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(document, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
