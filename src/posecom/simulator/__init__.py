"""The simulated robot behind a session: where the two halves of the paper's Fig. 3 meet.

:func:`simulated_session` runs a session whose wraps the simulated robot makes
(:mod:`posecom.wrapping` on a :mod:`posecom.scene` object), each handed to the estimator through
the recorded-data schema as a real robot's would be; :func:`planes_for` is the wrap set of a
query region and :func:`candidate_planes` the estimator's view of it;
:func:`check_object_in_region` refuses a scene the stated region does not hold. A
:class:`Turntable` turns the object between wraps (:func:`turntable_candidates`: every plane
at every angle, in the object frame). :mod:`posecom.simulator.runs` is ``posecom run``'s: a
session run into a folder, resumed from its ``state.json``.
"""

from .session import (
    REGION_CLEARANCE,
    candidate_planes,
    check_object_in_region,
    planes_for,
    simulated_session,
    wrap_set_candidates,
)
from .turntable import (
    TurnedCandidate,
    Turntable,
    TurntableScene,
    footprint_centre,
    parse_turntable,
    place_for_turntable,
    turn_matrix,
    turntable_candidates,
)

__all__ = ["REGION_CLEARANCE", "TurnedCandidate", "Turntable", "TurntableScene",
           "candidate_planes", "check_object_in_region", "footprint_centre", "parse_turntable",
           "place_for_turntable", "planes_for", "simulated_session", "turn_matrix",
           "turntable_candidates", "wrap_set_candidates"]
