"""A simulated session run into a folder: the scene's checks, the hooks, the end, an interrupt.

``posecom run`` parses its options and calls these; the rules of the session live in
:mod:`posecom.explore`, those of the outputs in :mod:`posecom.session_io` and
:mod:`posecom.rundir`.

An interrupt (SIGINT, Ctrl-C) ends a run cleanly (:func:`finish_interrupted`): the wraps
finished stay in ``wraps.json``, and the estimate of those wraps (the cold fit ``posecom
estimate`` would make on them) is written as ``estimate.ply``, ``points.npz`` and a
``session.json`` whose ``stop_reason`` is ``"interrupted"``.
"""

from .errors import PosecomError
from .io import observation_from_record, wraps_document, write_json

#: Exit status of a run ended by SIGINT (128 + 2, the shell's convention).
INTERRUPTED_EXIT = 130


def check_scene(obj, spec, region, planes):
    """The simulator's checks of the scene: reach, base, region, the arm's initial poses."""
    from .scene.objects import check_placement
    from .simulate import check_object_in_region
    from .wrapping.clearance import check_initial_clearance

    check_placement(obj, spec.base[:3, 3], reach=spec.reach, clearance=2 * spec.radius)
    check_initial_clearance(obj, spec, planes)
    check_object_in_region(obj, region)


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
    figures : bool
        Draw ``figures/wrap_NN_<plane>.png``.
    skin_noise : tuple of float
        (position std m, normal std rad); (0, 0) for a noise-free skin.
    seed : int
        The session's seed (seeds the skin noise, :func:`posecom.noise.noise_rng`).
    """

    def __init__(self, out, spec, obj, figures, skin_noise=(0.0, 0.0), seed=0):
        self.out, self.spec, self.obj, self.figures = out, spec, obj, figures
        self.results, self.seen = [], []
        self._noise = None
        if any(skin_noise):
            from .noise import noise_rng, perturb_observation

            rng = noise_rng(seed)
            self._noise = lambda o: perturb_observation(o, skin_noise[0], skin_noise[1], rng)

    def on_wrap(self, result, index):
        self.results.append(result)
        write_json(self.out / "wraps.json", wraps_document(self.spec, self.obj, self.results))
        if self.figures:
            from .report.figures import plot_wrap

            (self.out / "figures").mkdir(exist_ok=True)
            key = f"{result.plane.index}{result.plane.direction}"
            plot_wrap(result, self.obj.mesh, self.spec,
                      self.out / "figures" / f"wrap_{index:02d}_{key}.png")

    def observe(self, observation):
        if self._noise is not None:
            observation = self._noise(observation)
        self.seen.append(observation)
        return observation

    def observations(self):
        """Every finished wrap as the estimator sees it (noise applied), in order."""
        for result in self.results[len(self.seen):]:
            self.observe(observation_from_record(result.to_dict()))
        return list(self.seen)


def finish(writer, isosurface, stop_reason, out):
    """Write the final estimate; refuse an estimate with no surface (kept on disk)."""
    writer.finish(isosurface, stop_reason)
    if isosurface.empty:
        writer.fail("the region holds no surface: the estimate's mean has no zero crossing "
                    "near the contacts")
        raise PosecomError(f"the region holds no surface of the estimate (wrote {out}/); widen "
                           "the region or check the data")


def finish_interrupted(writer, recorder, planes, settings):
    """After an interrupt: the estimate of the finished wraps, ``stop_reason`` interrupted.

    Returns
    -------
    str
        The one line to print.
    """
    from .explore import estimate_recorded
    from .io import write_points_npz
    from .simulate import candidate_planes

    writer.stop_reason = "interrupted"
    observations = recorder.observations()
    if not observations:
        writer.write()
        return "interrupted before the first wrap ended: nothing to estimate (wrote " \
               "session.json, stop_reason interrupted)"
    try:
        r = estimate_recorded(observations, candidate_planes(planes), settings)
        a = r.assessment
        if len(observations) > len(writer.iterations):
            r.record.why = "interrupted"
            writer.iteration(r.record, a.training_set, a.isosurface, settings.n_initial)
        write_points_npz(writer.out / "points.npz", a.training_set)
        writer.finish(a.isosurface, "interrupted")
    except KeyboardInterrupt:
        writer.write()
        return (f"interrupted again: kept wraps.json ({len(observations)} wraps) and "
                f"session.json, no estimate; `posecom estimate --data "
                f"{writer.out / 'wraps.json'}` makes it")
    except PosecomError as err:
        writer.fail(str(err))
        return f"interrupted after {len(observations)} wraps; kept wraps.json, no estimate: {err}"
    return (f"interrupted after {len(observations)} wraps: kept wraps.json, wrote their "
            f"estimate (estimate.ply, session.json with stop_reason interrupted)")
