"""A POSE-CoM session on the simulated robot: where the two halves meet.

The estimator (:mod:`posecom.explore`) sees wraps only as observations in the recorded-data
schema; here each wrap the session asks for is planned on the object and handed over through
that same schema (``WrapResult.to_dict`` then :func:`posecom.io.observation_from_record`), so a
simulated session and a real robot's recorded one take one path.
"""

from .explore import CandidatePlane, Session
from .io import observation_from_record
from .wrapping.planes import wrapping_planes
from .wrapping.planner import plan_wrap


def candidate_planes(planes):
    """The estimator's view of the wrapping planes (index, direction, point, normal, tilt)."""
    return [CandidatePlane(p.index, p.direction, p.origin, p.normal, p.tilt) for p in planes]


def simulated_session(obj, spec, settings, planes=None, on_wrap=None, on_iteration=None,
                      observe=None):
    """Run a session whose wraps are planned on ``obj`` by the simulated robot.

    Parameters
    ----------
    obj : SceneObject
    spec : RobotSpec
    settings : SessionSettings
    planes : list of WrapPlane, optional
        The wrap set; the default 12 wraps if omitted.
    on_wrap : callable, optional
        ``on_wrap(result, index)`` after each wrap (``index`` counts from 1).
    on_iteration : callable, optional
        ``on_iteration(record, session)`` after each iteration.
    observe : callable, optional
        ``observe(observation) -> observation`` between the robot and the estimator, e.g. a
        noisy tactile skin (:func:`posecom.noise.perturb_observation`).

    Returns
    -------
    session : Session
        Run to its stop.
    results : list of WrapResult
        The wraps in the order made.
    """
    planes = wrapping_planes(spec) if planes is None else planes
    by_key = {f"{p.index}{p.direction}": p for p in planes}
    results = []

    def wrap(candidate):
        result = plan_wrap(obj.distance, spec, by_key[candidate.key])
        results.append(result)
        if on_wrap is not None:
            on_wrap(result, len(results))
        observation = observation_from_record(result.to_dict())
        return (observation if observe is None else observe(observation)), result.time_ms

    session = Session(candidate_planes(planes), wrap, settings,
                      None if on_iteration is None else lambda r: on_iteration(r, session))
    return session.run(), results
