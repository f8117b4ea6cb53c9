"""A POSE-CoM session on the simulated robot: where the two halves meet.

The estimator (:mod:`posecom.session.explore`) sees wraps only as observations in the recorded-data
schema; here each wrap the session asks for is planned on the object and handed over through
that same schema (``WrapResult.to_dict`` then :func:`posecom.io.observation_from_record`), so a
simulated session and a real robot's recorded one take one path.
"""

import numpy as np

from ..budget import check_training_points, settings_region_points, training_points
from ..errors import ConfigError, DataError, MeshError
from ..io.wraps import observation_from_record
from ..region import WORKSPACE_REGION, region_name
from ..scene.placement import applied_scale, scale_hint
from ..session.explore import CandidatePlane, Session
from ..wrapping.planes import ALL_DIRECTIONS, DIRECTIONS, planes_for_region, wrapping_planes
from ..wrapping.planner import plan_wrap

#: Clearance (m) an object keeps from the region's walls and ceiling in a simulated session:
#: the estimate must close inside the region (posecom.session.stopping).
REGION_CLEARANCE = 0.005


def planes_for(spec, region, count=None, directions=None):
    """The wrap set of a session on a region.

    The region's planes (:func:`posecom.wrapping.planes.planes_for_region`: from the table
    toward the plane orthogonal to it, their count from the region's size), or ``count`` tilts
    over the same tilt range, each in every one of ``directions``
    (:func:`default_directions` if None). The named ``paper`` region keeps the wrap set its
    tables were made with (:func:`posecom.wrapping.planes.wrapping_planes`: 6 tilts over 10-50
    deg, the paper's 12 wraps), so that docs/results.md stays reproducible.
    """
    directions = default_directions(region) if directions is None else directions
    if count is None and region_name(region) == "paper":
        return wrapping_planes(spec, directions=directions)
    return planes_for_region(spec, region, count=count, directions=directions)


def default_directions(region):
    """The wrap directions of a region's default wrap set.

    The paper's two (ccw, cw) on the paper's region; elsewhere ``cw-low`` too, aimed at the
    side of each cross-section that faces the base, which the paper's two leave untouched
    (docs/estimation.md, "A third initial configuration").
    """
    return DIRECTIONS if region_name(region) == "paper" else ALL_DIRECTIONS


def check_object_in_region(obj, region, clearance=REGION_CLEARANCE):
    """Refuse a simulated object that the stated query region does not hold.

    The region is the user's statement of where the object is; the simulator checks that the
    scene agrees with it (the estimator never sees the object's bounds). The message tells an
    object too large for the region (a larger region, or the mesh's units) from one that
    would fit but stands elsewhere (where it stands, and a region that holds it).
    """
    region = np.asarray(region, float)
    lo, hi = obj.bounds
    if _holds(region, lo, hi, clearance):
        return
    size = np.round(1e3 * (hi - lo)).astype(int).tolist()
    where = (f"object {obj.name!r} ({size[0]} x {size[1]} x {size[2]} mm, from "
             f"{np.round(lo, 3).tolist()} to {np.round(hi, 3).tolist()} m)")
    room = (region[:, 1] - region[:, 0]) - [2 * clearance, 2 * clearance, clearance]
    if np.all(hi - lo <= room):  # it would fit: it stands elsewhere
        if _holds(WORKSPACE_REGION, lo, hi, clearance):
            region_hint = "--region workspace (the default)"
        else:
            pad = np.array([0.03, 0.03, 0.0])
            box = np.stack([np.maximum(lo - pad, [-np.inf, -np.inf, 0.0]),
                            hi + pad + [0, 0, 0.03]])
            region_hint = "--region=" + ",".join(f"{v:.2f}" for v in box.T.reshape(-1))
        raise MeshError(f"{where} stands outside the query region {region.tolist()}: the region "
                        f"says where the object is; give one that holds it, e.g. "
                        f"{region_hint}, or place the mesh in the region (--keep-position "
                        f"with the file's coordinates)")
    hint = scale_hint(float(np.max(hi - lo)), applied_scale(obj))
    fix = (f"meshes are read in metres; {hint}" if hint else
           "give a larger --region, or --scale the mesh down")
    raise MeshError(f"{where} does not fit the query region {region.tolist()} with "
                    f"{clearance * 1e3:g} mm to spare: {fix}")


def _holds(region, lo, hi, clearance):
    """Whether ``region`` holds the box (lo, hi) with ``clearance`` to spare (not at the floor:
    it is the table the object stands on)."""
    low = region[:, 0] + [clearance, clearance, -1e-9]
    return bool(np.all(lo >= low) and np.all(hi <= region[:, 1] - clearance))


def candidate_planes(planes):
    """The estimator's view of the wrapping planes (index, direction, point, normal, tilt)."""
    return [CandidatePlane(p.index, p.direction, p.origin, p.normal, p.tilt) for p in planes]


def run_candidates(planes, turntable=None):
    """The candidates of a run on ``planes``: those planes, or with a ``turntable`` every plane
    at every table angle (:func:`posecom.simulator.turntable.turntable_candidates`)."""
    if turntable is None:
        return candidate_planes(planes)
    from .turntable import turntable_candidates

    return turntable_candidates(planes, turntable)


def uses_recorded_wrap_set(document, recorded=True):
    """Whether :func:`wrap_set_candidates` takes the document's own ``wrap_set``: it has one,
    ``recorded`` (the user chose no planes) and no turntable (whose candidates are the planes at
    every table angle)."""
    return bool(recorded and document.get("turntable") is None and document.get("wrap_set"))


def wrap_set_candidates(document, planes, source="wraps.json", recorded=True, region=None):
    """The candidates of recorded wraps: the document's ``wrap_set`` if it has one (and
    ``recorded``), else ``planes``; with the document's ``turntable``, every plane of ``planes``
    at every table angle (:mod:`posecom.simulator.turntable`; the wraps are then in the object
    frame, docs/wraps-json.md).

    Parameters
    ----------
    document : dict
        A read ``wraps.json``.
    planes : sequence of WrapPlane
        The robot's wrap set as the options give it.
    recorded : bool
        Take the document's own wrap set where it has one (False: the user chose ``planes``).
    region : array-like, shape (3, 2), optional
        The query region (m): a turntable's axis must stand on its floor.
    """
    from ..io.wraps import recorded_wrap_set

    if uses_recorded_wrap_set(document, recorded):
        return recorded_wrap_set(document)
    if document.get("turntable") is None:
        return candidate_planes(planes)
    if document.get("wrap_set"):
        import warnings

        from ..errors import DataWarning

        warnings.warn(f"{source}: wrap_set is not used with a turntable: the candidates are the "
                      f"planes of --planes/--region at every table angle", DataWarning,
                      stacklevel=2)
    from .turntable import Turntable

    table = Turntable.from_dict(document["turntable"], f"{source}: turntable")
    if region is not None:
        try:
            table.check_region(region)
        except ConfigError as err:  # the file's axis, not an option: say where it is
            raise DataError(f"{source}: turntable.axis: {err} (is it in metres?)") from None
    return run_candidates(planes, table)


def simulated_session(obj, spec, settings, planes=None, on_wrap=None, on_iteration=None,
                      observe=None, strategy=None, explorer=None, turntable=None):
    """Run a session whose wraps are planned on ``obj`` by the simulated robot.

    Parameters
    ----------
    obj : SceneObject
    spec : RobotSpec
    settings : SessionSettings
    planes : list of WrapPlane, optional
        The wrap set; the region's planes (:func:`planes_for`) if omitted.
    on_wrap : callable, optional
        ``on_wrap(result, index)`` after each wrap (``index`` counts from 1).
    on_iteration : callable, optional
        ``on_iteration(record, session)`` after each iteration.
    observe : callable, optional
        ``observe(observation) -> observation`` between the robot and the estimator, e.g. a
        noisy tactile skin (:func:`posecom.sensing.noise.perturb_observation`).
    strategy : str or Strategy, optional
        The settings' strategy if omitted (:mod:`posecom.session.strategies`).
    explorer : Explorer, optional
        An engine to continue (:meth:`posecom.session.engine.Explorer.from_state`, ``posecom run
        --resume``): its wraps count, ``on_wrap``'s index goes on from them.
    turntable : Turntable, optional
        The object on a turntable (:mod:`posecom.simulator.turntable`): every plane at every
        table angle is a candidate, and the wraps (``on_wrap``'s results too) are in the
        object frame.

    Returns
    -------
    session : Session
        Run to its stop.
    results : list of WrapResult
        The wraps made by this call, in order.
    """
    planes = planes_for(spec, settings.region) if planes is None else planes
    by_key = {f"{p.index}{p.direction}": p for p in planes}
    candidates, make = candidate_planes(planes), lambda c: plan_wrap(obj.distance, spec,
                                                                     by_key[c.key])
    if turntable is not None:
        from .turntable import TurntableScene

        scene = TurntableScene(obj, spec, planes, turntable)
        candidates, make = scene.candidates, scene.wrap
    seen = [] if explorer is None else list(explorer.observations_)
    results, before = [], len(seen)

    def wrap(candidate):
        result = make(candidate)
        results.append(result)
        if on_wrap is not None:
            on_wrap(result, before + len(results))
        observation = observation_from_record(result.to_dict())
        seen.append(observation if observe is None else observe(observation))
        check_training_points(  # before the fit on them
            training_points(seen, settings.use_arm_points, settings_region_points(settings)),
            f"the session was stopped after {len(seen)} wraps (its wraps are kept); bound it "
            f"with --max-wraps {max(len(seen) - 1, settings.n_initial)}")
        return seen[-1], result.time_ms

    session = Session(candidates, wrap, settings,
                      None if on_iteration is None else lambda r: on_iteration(r, session),
                      strategy, explorer)
    return session.run(), results
