"""A simulated session run into a folder: the scene's checks, the hooks, the end, an interrupt.

``posecom run`` parses its options and calls these; the rules of the session live in
:mod:`posecom.session.explore`, those of the outputs in :mod:`posecom.io.session` and
:mod:`posecom.io.rundir`.

An interrupt (SIGINT, Ctrl-C) ends a run cleanly (:func:`finish_interrupted`): the wraps
finished stay in ``wraps.json``, and the estimate of those wraps (the cold fit ``posecom
estimate`` would make on them) is written as ``estimate.ply``, ``points.npz`` and a
``session.json`` whose ``stop_reason`` is ``"interrupted"``.

After every iteration the engine's state is written as ``state.json`` (atomically, beside
``session.json``): ``posecom run --resume`` (:func:`resume_run`) continues an interrupted or
killed run from it, plane for plane as the uninterrupted run would have gone. A wrap made but
not yet estimated when the run was killed is made again (the simulated robot is
deterministic: it is the same wrap); the skin noise's generator continues from its saved state.
"""

import shlex

from ..errors import FolderError, PosecomError
from ..io.files import write_json
from ..io.wraps import observation_from_record, wraps_document

#: Exit status of a run ended by SIGINT (128 + 2, the shell's convention).
INTERRUPTED_EXIT = 130
#: The resume file of a run folder, and its format.
STATE_FILE = "state.json"
STATE_FORMAT = "posecom.run-state/1"


def check_scene(obj, spec, region, planes):
    """The simulator's checks of the scene: reach, base, region, the arm's initial poses."""
    from ..scene.placement import check_placement
    from ..wrapping.clearance import check_initial_clearance
    from .session import check_object_in_region

    check_placement(obj, spec.base[:3, 3], reach=spec.reach, clearance=2 * spec.radius)
    check_initial_clearance(obj, spec, planes)
    check_object_in_region(obj, region)


def turntable_placement(obj, recentre, turntable_angles, turntable_axis):
    """The object of a run: moved clear of the axes at every table angle when it stands on a
    turntable at its default axis and is placed by posecom (``recentre``), else as it is
    (:func:`posecom.simulator.turntable.place_for_turntable`)."""
    if not turntable_angles or turntable_axis is not None or not recentre:
        return obj
    from .turntable import place_for_turntable

    return place_for_turntable(obj)


def check_run(obj, spec, settings, planes, skin_noise=(0.0, 0.0), turntable_angles=None,
              turntable_axis=None):
    """The checks before a run: the skin noise, the scene at every table angle, the initial
    planes, the budget.

    ``skin_noise`` is (position std m, normal std rad); ``turntable_angles`` (deg) and
    ``turntable_axis`` (m) are the command line's strings
    (:func:`posecom.simulator.turntable.parse_turntable`); the axis defaults to the centre of the
    object's footprint: the object stands in the middle of the table, as one puts it on a
    real one (docs/estimation.md, "Turntable"). Every turned copy must pass the scene's checks
    (:meth:`posecom.simulator.turntable.TurntableScene.check`). Returns the Turntable, or None.
    """
    from ..budget import check_session
    from ..limits import check_initial, check_skin_noise
    from .turntable import TurntableScene, footprint_centre, parse_turntable

    check_skin_noise(*skin_noise)
    table = parse_turntable(turntable_angles, turntable_axis, footprint_centre(obj),
                            settings.region)
    wraps = len(planes) * (1 if table is None else len(table.angles))
    check_initial(settings.n_initial, wraps)
    check_session(spec, settings, wraps)  # before the scene's checks: they cost per plane
    check_scene(obj, spec, settings.region, planes)
    if table is not None:
        TurntableScene(obj, spec, planes, table).check(settings.region)
    return table


class WrapRecorder:
    """The hooks of a simulated session that keep what was done.

    ``on_wrap(result, index)`` rewrites ``wraps.json`` after every wrap (then draws it);
    ``observe(observation)`` applies the skin noise, if any, and keeps what the estimator saw.
    :meth:`observations` gives every finished wrap as the estimator sees it, including one
    finished but not yet handed over when an interrupt came.

    Parameters
    ----------
    out : Path
    spec : RobotSpec
    obj : SceneObject
    figures : bool or FigureQueue
        Draw ``figures/wrap_NN_<plane>.png`` (now, or by the queue's renderer process).
    skin_noise : tuple of float
        (position std m, normal std rad); (0, 0) for a noise-free skin.
    seed : int
        The session's seed (seeds the skin noise, :func:`posecom.sensing.noise.noise_rng`).
    records, seen : list, optional
        The ``wraps.json`` records and observations of the wraps made before (a resumed run).
    noise_state : dict, optional
        The skin-noise generator's ``bit_generator.state`` to continue from (a resumed run).
    turntable : Turntable, optional
        Recorded in ``wraps.json`` (:mod:`posecom.simulator.turntable`).
    wrap_set : list of WrapPlane, optional
        The run's wrap set, recorded in ``wraps.json`` (``posecom estimate`` recommends among
        it); not with a turntable, whose candidates are its planes at every table angle.
    """

    def __init__(self, out, spec, obj, figures, skin_noise=(0.0, 0.0), seed=0, records=(),
                 seen=(), noise_state=None, turntable=None, wrap_set=None):
        from ..report.figure_queue import as_queue

        self.out, self.spec, self.obj = out, spec, obj
        self.drawings = as_queue(figures)
        self.figures = self.drawings is not None
        self.turntable = turntable
        self.wrap_set = None if turntable is not None else wrap_set
        self.records, self.seen = list(records), list(seen)
        self._noise = self.rng = None
        if any(skin_noise):
            from ..sensing.noise import noise_rng, perturb_observation

            rng = self.rng = noise_rng(seed)
            if noise_state is not None:
                rng.bit_generator.state = noise_state
            self._noise = lambda o: perturb_observation(o, skin_noise[0], skin_noise[1], rng)

    def write(self):
        """Write ``wraps.json`` with the wraps so far; before the first, its header alone
        (robot, object, turntable, wrap set), which a resume reads."""
        document = wraps_document(self.spec, self.obj, [], self.turntable, self.wrap_set)
        write_json(self.out / "wraps.json", {**document, "wraps": self.records}, indent=None)

    def on_wrap(self, result, index):
        self.records.append(result.to_dict())
        self.write()
        if self.drawings is not None:
            from ..report.figures import wrap_drawing

            (self.out / "figures").mkdir(exist_ok=True)
            key = f"{result.plane.index}{result.plane.direction}"
            self.drawings.draw("wrap", self.out / "figures" / f"wrap_{index:02d}_{key}.png",
                               drawing=wrap_drawing(result, self.obj.mesh, self.spec))

    def observe(self, observation):
        if self._noise is not None:
            observation = self._noise(observation)
        self.seen.append(observation)
        return observation

    def observations(self):
        """Every finished wrap as the estimator sees it (noise applied), in order."""
        for record in self.records[len(self.seen):]:
            self.observe(observation_from_record(record))
        return list(self.seen)

    def noise_state(self):
        """The skin-noise generator's state (None for a noise-free skin)."""
        return None if self.rng is None else self.rng.bit_generator.state


def run_header(obj, spec, settings, skin_noise, planes=None):
    """The settings block of a simulated run's ``session.json``; with ``planes`` (the wrap
    set), its planes, their tilts (rad) and directions as ``wrap_set``."""
    header = {"object": {"name": obj.name, "source": obj.source,
                         "transform": obj.transform.tolist()},
              "robot": spec.to_dict(), "settings": settings.to_dict(),
              "skin_noise": {"position_std": skin_noise[0], "normal_std": skin_noise[1]}}
    if planes is not None:
        tilts = {p.index: float(p.tilt) for p in planes}
        header["wrap_set"] = {"planes": len(tilts), "tilts": [tilts[i] for i in sorted(tilts)],
                              "directions": list(dict.fromkeys(p.direction for p in planes))}
    return header


def save_state(out, explorer, recorder, plane_count, save_iterations=False):
    """Write ``state.json``: the engine's state, the plane count, the skin noise's state and
    what the run writes (figures, per-iteration meshes), which a resumed run keeps."""
    write_json(out / STATE_FILE, {"format": STATE_FORMAT, "plane_count": plane_count,
                                  "skin_noise_rng": recorder.noise_state(),
                                  "outputs": {"figures": bool(recorder.figures),
                                              "save_iterations": bool(save_iterations)},
                                  "explorer": explorer.state_dict()}, indent=None)


def finish(writer, assessment, stop_reason, out, settings):
    """Write the final estimate with its support; refuse one with no surface (kept on disk).

    Returns
    -------
    str
        Why the estimate is low-confidence ("" if it is not; :mod:`posecom.session.support`).
    """
    isosurface = assessment.isosurface
    share, reason = _support(assessment, settings)
    writer.finish(isosurface, stop_reason, share, reason)
    if isosurface.empty:
        writer.fail("the region holds no surface: the estimate's mean has no zero crossing "
                    "near the contacts")
        raise PosecomError(f"the region holds no surface of the estimate (wrote {out}/): too "
                           "few contacts to enclose a shape (more wraps), or contacts the "
                           "region does not hold (check the data's units and --region)")
    return reason


def _support(assessment, settings):
    """(unsupported share, low-confidence reason) of an estimate; (None, "") if it is empty."""
    from ..session.support import low_confidence_reason

    if assessment.isosurface.empty:
        return None, ""
    share = assessment.unsupported_share(settings)
    return share, low_confidence_reason(share)


def finish_interrupted(writer, recorder, planes, settings):
    """After an interrupt: the estimate of the finished wraps, ``stop_reason`` interrupted.

    Returns
    -------
    str
        The one line to print.
    """
    from ..io.files import write_points_npz
    from ..session.explore import estimate_recorded
    from .session import run_candidates

    writer.stop_reason = "interrupted"
    observations = recorder.observations()
    resume_command = f"`posecom run --resume --out {shlex.quote(str(writer.out))}`"
    resume = f"; {resume_command} goes on"
    if not observations:
        writer.write()
        return ("interrupted before the first wrap ended: nothing to estimate (wrote "
                "session.json, stop_reason interrupted)" + resume)
    if not any(len(o.contact_points) for o in observations):
        writer.write()
        return (f"interrupted after {len(observations)} wraps, none of which has touched the "
                f"object yet (the session was still looking for it): kept wraps.json, no "
                f"estimate; {resume_command} goes on looking")
    late = len(observations) > len(writer.iterations)  # a wrap made after the last row
    after = (f"{len(observations)} wraps" + (" (the last one made after the last printed row: "
             "estimated here, made again by a resume)" if late else ""))
    try:
        r = estimate_recorded(observations, run_candidates(planes, recorder.turntable),
                              settings)
        a = r.assessment
        if late:
            r.record.why = "interrupted"
            writer.iteration(r.record, a.training_set, a.isosurface, settings.n_initial)
        write_points_npz(writer.out / "points.npz", a.training_set)
        share, low = _support(a, settings)
        writer.finish(a.isosurface, "interrupted", share, low)
    except KeyboardInterrupt:
        writer.write()
        return (f"interrupted again: kept wraps.json ({len(observations)} wraps) and "
                f"session.json, no estimate; `posecom estimate --data "
                f"{shlex.quote(str(writer.out / 'wraps.json'))}` makes it; or "
                f"{resume_command} goes on")
    except PosecomError as err:
        writer.fail(str(err))
        return f"interrupted after {after}; kept wraps.json, no estimate: {err}"
    return (f"interrupted after {after}: kept wraps.json, wrote their estimate (estimate.ply, "
            f"session.json with stop_reason interrupted)"
            + (f"; low confidence: {low}" if low else "") + resume)


class ResumedRun:
    """What a resumed ``posecom run`` continues with (:func:`resume_run`)."""

    def __init__(self, **fields):
        self.__dict__.update(fields)


def _read_run(out):
    """(session.json, state.json) of a run folder that can be resumed; FolderError if not."""
    import json

    paths = [out / "session.json", out / STATE_FILE]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise FolderError(f"{out} has no {' nor '.join(missing)}: nothing to resume there; run "
                          f"without --resume (add --overwrite to replace what it holds)")
    try:
        session, state = (json.loads(p.read_text()) for p in paths)
    except (OSError, ValueError) as err:
        raise FolderError(f"{out}: cannot read the run to resume ({err}); run it again with "
                          f"--overwrite") from None
    if not (isinstance(state, dict) and state.get("format") == STATE_FORMAT
            and isinstance(session, dict)):
        raise FolderError(f"{out}/{STATE_FILE} is not a posecom run state ({STATE_FORMAT}); "
                          f"run it again with --overwrite")
    if session.get("stop_reason") not in (None, "interrupted"):
        raise FolderError(f"{out} holds a finished run (stop_reason {session['stop_reason']}): "
                          f"nothing to resume; add --overwrite to run it again")
    return session, state


def _resumed_turntable(document, out):
    """The Turntable a run's ``wraps.json`` records, or None."""
    if document.get("turntable") is None:
        return None
    from .turntable import Turntable

    return Turntable.from_dict(document["turntable"], f"{out}/wraps.json: turntable")


#: The keys of a run's session.json that are its end, not its header: a resumed run writes
#: them anew (a flag of an interrupted run's estimate is not the resumed one's).
_NOT_HEADER = ("format", "iterations", "stop_reason", "error", "unsupported_share",
               "low_confidence")


def resume_run(out, figures=True, save_iterations=False):
    """The run in ``out`` read back, to continue where it stopped (``posecom run --resume``).

    The object, robot, settings and skin noise are the run's own (``session.json``,
    ``state.json``); the engine is :meth:`posecom.session.engine.Explorer.from_state`;
    ``session.json`` and ``wraps.json`` go on from the iterations the state holds. With
    ``figures`` (and the run's own), the writer and the recorder share one
    :class:`~posecom.report.figure_queue.FigureQueue` and its renderer process.

    Returns
    -------
    ResumedRun
        ``obj, spec, settings, planes, plane_count, explorer, writer, recorder`` and
        ``made_again``, the wraps ``wraps.json`` holds beyond the state (made, not yet
        estimated by the engine when the run stopped), which the run makes again.

    Raises
    ------
    FolderError
        If ``out`` holds no run to resume (no ``state.json``, a finished run), or one whose
        files disagree.
    """
    import json

    from ..io.session import SessionWriter
    from ..report.figure_queue import renderer_queue
    from ..robot.spec import spec_from_dict
    from ..scene.record import object_from_record
    from ..session.engine import Explorer
    from ..session.settings import SessionSettings
    from ..wrapping.planes import ALL_DIRECTIONS
    from .session import planes_for, run_candidates

    def r_key(record):
        return f"{record['index']}{record['direction']}"

    session, state = _read_run(out)
    outputs = state.get("outputs", {})  # the run's own; --no-figures, --save-iterations add
    figures = figures and outputs.get("figures", True)
    save_iterations = save_iterations or outputs.get("save_iterations", False)
    header = {k: v for k, v in session.items() if k not in _NOT_HEADER}
    settings = SessionSettings.from_dict(state["explorer"]["settings"])
    spec = spec_from_dict(header["robot"], source=str(out / "session.json"))
    # The directions of the run's own wrap set, as its candidates name them.
    named = {c["direction"] for c in state["explorer"]["candidates"]}
    planes = planes_for(spec, settings.region, state["plane_count"],
                        [d for d in ALL_DIRECTIONS if d in named])
    document = json.loads((out / "wraps.json").read_text()) \
        if (out / "wraps.json").is_file() else {}
    table = _resumed_turntable(document, out)
    candidates = run_candidates(planes, table)
    if [c.key for c in candidates] != [r_key(c) for c in state["explorer"]["candidates"]]:
        raise FolderError(f"{out}: the run's wrap set is not that of its robot, region and "
                          f"turntable; run it again with --overwrite")
    explorer = Explorer.from_state(state["explorer"], candidates=candidates)
    done = len(explorer.observations_)
    wraps = document.get("wraps", [])
    if len(wraps) < done:
        raise FolderError(f"{out}/wraps.json holds {len(wraps)} wraps, the state {done}; run "
                          f"it again with --overwrite")
    figures = renderer_queue(figures)  # one renderer for both
    writer = SessionWriter(out, header, figures=figures, save_iterations=save_iterations)
    writer.iterations, writer.n_initial = state["explorer"]["iterations"], settings.n_initial
    noise = header.get("skin_noise") or {}
    recorder = WrapRecorder(out, spec, object_from_record(header.get("object")), figures,
                            (noise.get("position_std", 0.0), noise.get("normal_std", 0.0)),
                            settings.seed, wraps[:done], explorer.observations_,
                            state.get("skin_noise_rng"), turntable=table, wrap_set=planes)
    return ResumedRun(obj=recorder.obj, spec=spec, settings=settings, planes=planes,
                      plane_count=state["plane_count"], explorer=explorer, writer=writer,
                      recorder=recorder, made_again=len(wraps) - done)
