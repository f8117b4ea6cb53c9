"""Files in and out: recorded wraps, a run's outputs, its folder.

``wraps.json`` is where the two halves meet: :func:`wraps_document` writes the simulated
robot's wraps (a real robot writes the same schema, docs/wraps-json.md), :func:`read_wraps`
reads them back, checked against the published schema and physically (:func:`check_document`,
:func:`check_in_region`, :func:`check_planes`), and :func:`observation_from_record` turns one
record into the estimator's :class:`~posecom.gpis.WrapObservation`. :class:`SessionWriter`
writes a run's ``session.json``, ``points.npz``, ``estimate.ply`` and figures as soon as they
exist (atomically, :func:`write_json`); :class:`RunFolder` holds one run per folder, locked
while it runs.
"""

from .files import write_json, write_points_npz
from .recorded import check_document, check_in_region, check_planes, schema
from .rundir import RunFolder
from .session import SESSION_FORMAT, SessionWriter
from .wraps import (
    WRAPS_FORMAT,
    observation_from_record,
    observation_record,
    read_wraps,
    wraps_document,
)

__all__ = ["SESSION_FORMAT", "WRAPS_FORMAT", "RunFolder", "SessionWriter", "check_document",
           "check_in_region", "check_planes", "observation_from_record", "observation_record",
           "read_wraps", "schema", "wraps_document", "write_json", "write_points_npz"]
