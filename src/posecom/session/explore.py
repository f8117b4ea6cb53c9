"""The pieces of the POSE-CoM session (paper Fig. 3, section 3.4): fit, measure, record.

:func:`assess` builds T from the wraps so far, fits the GPIS and measures the uncertainty u of
every plane left; :class:`Iteration` is the record of one wrap. The rules of the loop (four
seeded random initial planes, then a strategy, the stop when the largest u of the planes left is
below the threshold or no plane is left) are those of the stepwise engine,
:class:`posecom.session.engine.Explorer`; :class:`Session` (a wrap callable driven to the stop) and
:func:`estimate_recorded` (the estimate of recorded wraps) are thin wrappers over it. The
session only sees wraps as :class:`posecom.gpis.data.WrapObservation`, so the same loop runs on
the simulator or on recorded data.
"""

import dataclasses
import time

import numpy as np

from ..errors import DataError
from ..gpis.data import training_set
from ..gpis.model import GPIS
from ..gpis.prior import make_prior
from ..gpis.surface import Isosurface, extract_isosurface, grid_axes, plane_uncertainties
from .settings import (  # noqa: F401  (the session's names, re-exported from posecom.session.settings)
    COLD_RESTARTS,  # noqa: F401
    COLD_SUBSAMPLE,  # noqa: F401
    DEFAULT_INITIAL,  # noqa: F401
    DEFAULT_THRESHOLD,  # noqa: F401
    FIT_ROWS,
    LENGTH_SCALE_FLOOR_OFFSETS,  # noqa: F401
    PAPER_METHOD,  # noqa: F401
    RESIDUAL_SIGMA_F_MAX,  # noqa: F401
    SESSION_BOUNDS,  # noqa: F401
    STEERING_GRID_FACTOR,  # noqa: F401
    STRATEGIES,  # noqa: F401
    CandidatePlane,
    SessionSettings,
    session_bounds,  # noqa: F401
    settings_from_options,  # noqa: F401
)
from .stopping import check_stop, reads_wrapped_u, relative_uncertainties, why_not_known
from .support import unsupported_share


@dataclasses.dataclass
class Iteration:
    """One wrap of the session and what the estimate said after it."""

    number: int
    plane: CandidatePlane
    why: str
    status: str
    points: dict
    hyperparameters: dict
    log_marginal_likelihood: float
    uncertainties: dict
    chosen: dict | None
    surface_vertices: int
    wrap_time_ms: float
    fit_time_s: float
    query_time_s: float
    continue_reason: str = ""

    def to_dict(self):
        return {"iteration": self.number, "plane": self.plane.to_dict(), "why": self.why,
                "status": self.status, "points": self.points,
                "hyperparameters": self.hyperparameters,
                "log_marginal_likelihood": self.log_marginal_likelihood,
                "uncertainties": {k: (None if not np.isfinite(v) else v)
                                  for k, v in self.uncertainties.items()},
                "chosen": self.chosen, "surface_vertices": self.surface_vertices,
                "wrap_time_ms": self.wrap_time_ms, "fit_time_s": self.fit_time_s,
                "query_time_s": self.query_time_s, "continue_reason": self.continue_reason}

    @classmethod
    def from_dict(cls, d, plane):
        """The iteration of :meth:`to_dict` (JSON ``null`` u back to NaN), of ``plane``."""
        u = {k: (float("nan") if v is None else v) for k, v in d["uncertainties"].items()}
        return cls(d["iteration"], plane, d["why"], d["status"], d["points"],
                   d["hyperparameters"], d["log_marginal_likelihood"], u, d["chosen"],
                   d["surface_vertices"], d["wrap_time_ms"], d["fit_time_s"],
                   d["query_time_s"], d.get("continue_reason", ""))


@dataclasses.dataclass
class Assessment:
    """The estimate from a set of wraps and the uncertainty measure of the remaining planes."""

    training_set: object
    model: GPIS
    isosurface: object
    uncertainties: np.ndarray
    fit_time_s: float
    query_time_s: float
    keys: tuple = ()  # the key of the plane of each u, when known

    def restricted(self, available):
        """This estimate with the u of ``available`` only (planes it measured), or None.

        A wrap that added no row to T (it touched nothing) leaves the estimate as it was: a
        refit would start from the optimum on the same T and find it again, so the engine keeps
        the estimate and drops the wrapped plane's u instead of paying for a fit.
        """
        u = dict(zip(self.keys, self.uncertainties, strict=True))
        if self.model is None or any(p.key not in u for p in available):
            return None
        return dataclasses.replace(self, uncertainties=np.array([u[p.key] for p in available],
                                                                dtype=float),
                                   fit_time_s=0.0, query_time_s=0.0,
                                   keys=tuple(p.key for p in available))

    def best(self, available):
        """Index of the plane of largest u (NaN ranks last), or None if none is measurable."""
        if not len(self.uncertainties):
            return None
        ranked = np.where(np.isfinite(self.uncertainties), self.uncertainties, -np.inf)
        best = int(np.argmax(ranked))
        return best if np.isfinite(ranked[best]) else None

    def active_choice(self, settings):
        """Index of the plane the active strategy wraps next.

        The paper's: the plane of largest u. Under the ``coverage`` rule, once every measured
        plane is below the threshold (u / sigma_f), a plane that does not cut the estimate is
        wrapped next (the lowest such index): it is what stands between the estimate and a
        stop, and wrapping it last of all would exhaust the planes first. With no measured
        plane, the first one.
        """
        u = self.uncertainties
        best = self.best(range(len(u)))
        if best is None:
            return 0
        unmeasured = np.flatnonzero(~np.isfinite(u))
        if (settings.stop == "coverage" and unmeasured.size
                and relative_uncertainties(u[best], self.model.sigma_f_) < settings.threshold):
            return int(unmeasured[0])
        return best

    def chosen(self, plane, available):
        """The record of a chosen next plane: its key, its u and the largest u."""
        u, best = self.uncertainties, self.best(available)
        i = available.index(plane)
        return {"plane": plane.key, "u": float(u[i]) if np.isfinite(u[i]) else None,
                "max_u": None if best is None else float(u[best])}

    def unsupported_share(self, settings):
        """Share of this estimate's surface farther than ``UNSUPPORTED_DISTANCE`` from every
        contact (:func:`posecom.session.support.unsupported_share`; the table's face left out);
        above ``UNSUPPORTED_SHARE`` the result is low-confidence."""
        iso, T = self.isosurface, self.training_set
        return unsupported_share(iso.vertices, iso.faces, T.X[T.kind == "contact"],
                                 settings.table_height, iso.step)

    def why_not_known(self, candidates, settings):
        """Why this estimate, at a session's end, is not known over every candidate plane
        (:func:`posecom.session.stopping.why_not_known`; "" if it is).

        The planes left are measured already (``uncertainties``), the wrapped ones here if the
        reason depends on them (a (v x m) triangular solve on cuts otherwise unused).
        """
        s, left = settings, dict(zip(self.keys, self.uncertainties, strict=True))
        wrapped = np.array([p.key not in left for p in candidates])
        u = np.array([left.get(p.key, np.nan) for p in candidates])
        if wrapped.any() and reads_wrapped_u(u, wrapped, self.isosurface.grid_mean, s.stop,
                                             self.model.sigma_f_, s.sigma_f_max):
            u[wrapped], _ = plane_uncertainties(
                self.model, self.isosurface,
                [(p.point, p.normal) for p, w in zip(candidates, wrapped, strict=True) if w],
                spacing=s.steering_step)
        return why_not_known(u, wrapped, self.model.sigma_f_, self.isosurface.grid_mean,
                             s.threshold, s.stop, s.sigma_f_max,
                             lambda: self.unsupported_share(s))

    def check_stop(self, settings):
        """(stop, why not) on the settings' threshold and rule
        (:func:`posecom.session.stopping.check_stop`)."""
        return check_stop(self.uncertainties, self.model.sigma_f_, self.isosurface.grid_mean,
                          settings.threshold, settings.stop, settings.sigma_f_max,
                          lambda: self.unsupported_share(settings))


def assess(observations, available, settings, previous=None, vertex_std=True, step=None,
           training=None, optimize=True, precision="double"):
    """Build T, fit the GPIS, extract the isosurface, measure each available plane.

    The fit starts from ``previous`` (a fitted GPIS: one warm local optimisation, for the
    steering fits between wraps) or, if None, from the fixed starts of a cold fit, so that
    the estimate is a function of T and the settings alone (the final estimate of a session and
    of ``posecom estimate`` on its wraps). ``vertex_std=False`` leaves the isosurface's
    vertex std to be computed when an output needs it (:meth:`Isosurface.with_std`);
    ``step`` is the isosurface's grid step (m), the settings' ``grid_step`` if None;
    ``training`` is T of these wraps if the caller has built it already; ``optimize=False``
    keeps the hyperparameters of ``previous`` (a tuple) and factorises T at them;
    ``precision`` is that of the exact GPIS's factor of all of T (``GPIS.precision``; the
    scalable models' own).

    Raises
    ------
    DataError
        If the wraps hold no contact point.
    """
    s = settings
    T = session_training_set(observations, s) if training is None else training
    start = time.perf_counter()
    # A cold fit (no previous) depends on T alone: fixed restarts (not the session's seed)
    # on a subsample, then the full data from the best (GPIS.restart_subsample).
    # The local optimisation runs on at most FIT_ROWS rows, cold or warm (one objective, so a
    # steering fit and the final one agree), then all of T is factorised once
    # (GPIS.fit_subsample).
    rows = FIT_ROWS if s.subsample_fits else None
    # Above EXACT_MAX_ROWS, local experts (posecom.gpis.local), which never optimise on all of
    # T; a previous local model lends its experts (an incremental update) and its schedule.
    model_class = s.gpis_model(len(T))
    if rows is None and model_class is not GPIS:
        rows = FIT_ROWS
    model = model_class(
        bounds=s.bounds, random_state=0, n_restarts=COLD_RESTARTS,
        prior=session_prior(observations, s), restart_subsample=COLD_SUBSAMPLE,
        fit_subsample=rows, optimize=optimize, **_precision(model_class, precision),
    ).fit(T.X, T.y, warm_start=previous)
    return measure(T, model, available, s, time.perf_counter() - start, vertex_std, step)


def session_training_set(observations, settings, require_contact=True):
    """T of a session's wraps on its settings (:func:`posecom.gpis.data.training_set`).

    Raises
    ------
    DataError
        If the wraps hold no contact point (and ``require_contact``).
    """
    s = settings
    if not (s.swept_points and s.use_arm_points):  # proprioception off: no swept space either
        observations = [dataclasses.replace(o, swept_points=np.zeros((0, 3)))
                        for o in observations]
    T = training_set(observations, s.offset, s.use_arm_points,
                     region=s.region if s.region_points else None,
                     consistent=s.consistent_offsets, table=s.table_height,
                     thin_spacing=s.thin, below=s.below_points,
                     free=s.region if s.free_points else None)
    if require_contact and T.counts()["contact"] == 0:
        raise DataError(f"no contact points in the {len(observations)} wraps: the robot never "
                        f"touched the object (is it within reach of the wrapping planes?)")
    return T


def same_training_set(a, b):
    """Whether two training sets hold the same rows in the same order (X, y and kinds)."""
    return (a is not None and b is not None and np.array_equal(a.X, b.X)
            and np.array_equal(a.y, b.y) and np.array_equal(a.kind, b.kind))


def blind_assessment(observations, available, settings):
    """The :class:`Assessment` of wraps that have touched nothing yet: nothing to estimate.

    T holds no contact (only the arm points of complete wraps, if any), so no GPIS is fitted:
    ``model`` is None, the isosurface is empty (the grid all outside, +1) and every plane's u
    is NaN. The engine then looks for the object (:class:`posecom.session.engine.Explorer`).
    """
    s = settings
    T = session_training_set(observations, s, require_contact=False)
    region, step = np.array(s.region), s.steering_step
    outside = np.ones(tuple(a.size for a in grid_axes(region, step)))
    iso = Isosurface.without_surface(outside, region, step)
    return Assessment(T, None, iso, np.full(len(available), np.nan), 0.0, 0.0,
                      tuple(p.key for p in available))


def refit(observations, settings, hyperparameters, steering=False):
    """(T, GPIS) of the wraps at given hyperparameters, not optimised (a model rebuilt).

    ``hyperparameters`` is (sigma_f, length_scale, sigma_n) as :func:`hyperparameters` gives
    them; the model is the one fitted at those values on the same T, up to the rounding of
    ``log(exp(theta))`` in ``theta_`` (one unit in the last place at most): a steering fit's
    (in its precision, ``SessionSettings.steering_precision``) if ``steering``, else a final
    one's.
    """
    s = settings
    T = session_training_set(observations, s)
    model_class = s.gpis_model(len(T))
    precision = s.steering_precision(len(T)) if steering else "double"
    model = model_class(
        bounds=s.bounds, optimize=False, prior=session_prior(observations, s),
        **_precision(model_class, precision),
    ).fit(T.X, T.y, warm_start=tuple(hyperparameters))
    return T, model


def _precision(model_class, precision):
    """The keyword of a factor's precision for ``model_class``: the exact GPIS's
    (``GPIS.precision``); none for the scalable models, whose factors are their own."""
    return {"precision": precision} if model_class is GPIS else {}


def session_prior(observations, settings):
    """The settings' prior mean, unfitted, with the table and the wraps' planes it may use."""
    return make_prior(settings.prior, table=settings.table_height,
                      sections=[(o.tilt, o.plane_point, o.plane_normal) for o in observations])


def hyperparameters(model):
    """The fitted hyperparameters of a GPIS as a record: sigma_f, length_scale (m), sigma_n
    (None each without a model: wraps that touched nothing)."""
    if model is None:
        return {"sigma_f": None, "length_scale": None, "sigma_n": None}
    return {"sigma_f": model.sigma_f_, "length_scale": model.length_scale_,
            "sigma_n": model.sigma_n_}


def measure(training_set, model, available, settings, fit_time=0.0, vertex_std=True,
            step=None):
    """The :class:`Assessment` of a fitted model: its isosurface and each plane's u.

    ``step`` is the isosurface's grid step (m), the settings' ``grid_step`` if None.
    """
    s = settings
    start = time.perf_counter()
    iso = extract_isosurface(model, np.array(s.region), s.grid_step if step is None else step,
                             support=training_set.X[training_set.kind == "contact"],
                             vertex_std=vertex_std, closed_floor=s.table)
    u, _ = plane_uncertainties(model, iso, [(p.point, p.normal) for p in available],
                               spacing=s.steering_step)
    return Assessment(training_set, model, iso, np.asarray(u, float), fit_time,
                      time.perf_counter() - start, tuple(p.key for p in available))


def iteration_record(number, plane, why, observation, a, available, chosen, wrap_ms):
    """The :class:`Iteration` of one assessment (shared by sessions and recorded data)."""
    model = a.model
    return Iteration(
        number=number, plane=plane, why=why,
        status="complete" if observation.complete else "partial",
        points=a.training_set.counts(),
        hyperparameters=hyperparameters(model),
        log_marginal_likelihood=(None if model is None
                                 else float(model.log_marginal_likelihood_value_)),
        uncertainties={p.key: float(v) for p, v in zip(available, a.uncertainties,
                                                        strict=True)},
        chosen=chosen, surface_vertices=len(a.isosurface.vertices), wrap_time_ms=wrap_ms,
        fit_time_s=a.fit_time_s, query_time_s=a.query_time_s)


class Session:
    """A POSE-CoM session over a set of candidate planes: the engine driven to its stop.

    ``run`` is ``while not (step := explorer.ask()).done: explorer.tell(*wrap(step.plane))``
    on a :class:`posecom.session.engine.Explorer`, whose fitted state the attributes below show.

    Parameters
    ----------
    candidates : sequence of CandidatePlane
    wrap : callable
        ``wrap(candidate) -> (WrapObservation, time_ms)``: performs (or replays) the wrap.
    settings : SessionSettings
    on_iteration : callable, optional
        Called with each :class:`Iteration` as soon as it is recorded (progress, saving).
    strategy : str or Strategy, optional
        The settings' strategy if omitted (:mod:`posecom.session.strategies`).
    explorer : Explorer, optional
        An engine to continue (e.g. :meth:`posecom.session.engine.Explorer.from_state`); a new
        one on ``candidates`` and ``settings`` if omitted.

    Attributes (after :meth:`run`)
    ------------------------------
    explorer_ : Explorer
    iterations, observations : list
    training_set_ : TrainingSet
    model_ : GPIS
        The final estimate's model: a cold fit on the final T (:func:`assess`), so the same
        wraps give the same estimate whatever the order of the fits.
    isosurfaces_ : list of Isosurface, one per iteration (the last one the final estimate)
    stop_reason_ : str
    continue_reason_ : str
        Why the last threshold check did not stop ("" if it did, or was never made).
    unsupported_share_ : float or None
        Share of the final estimate's surface far from every contact: above
        ``UNSUPPORTED_SHARE``, low-confidence whatever the stop (:mod:`posecom.session.support`).
    """

    def __init__(self, candidates, wrap, settings=None, on_iteration=None, strategy=None,
                 explorer=None):
        self.candidates = list(candidates)
        self.wrap = wrap
        self.settings = SessionSettings() if settings is None else settings
        self.on_iteration = on_iteration
        self.strategy = strategy
        self.explorer_ = explorer

    def __getattr__(self, name):
        """The engine's fitted state (``iterations``, ``model_``, ...); empty before a run."""
        names = {"iterations": "iterations_", "observations": "observations_",
                 "isosurfaces_": "isosurfaces_", "model_": "model_",
                 "training_set_": "training_set_", "stop_reason_": "stop_reason_",
                 "continue_reason_": "continue_reason_"}
        if name not in names:
            raise AttributeError(name)
        explorer = self.__dict__.get("explorer_")
        if explorer is None:
            return [] if name in ("iterations", "observations", "isosurfaces_") else (
                "" if name == "continue_reason_" else None)
        return getattr(explorer, names[name])

    @property
    def unsupported_share_(self):
        """The final estimate's :meth:`Assessment.unsupported_share` (None before a fit)."""
        explorer = self.__dict__.get("explorer_")
        return None if explorer is None else explorer.unsupported_share_

    def run(self):
        """Wrap the planes the engine asks for until it stops; returns self."""
        from .engine import Explorer

        if self.explorer_ is None:
            self.explorer_ = Explorer(self.candidates, self.settings, self.strategy)
        explorer = self.explorer_
        while not (step := explorer.ask()).done:
            observation, wrap_ms = self.wrap(step.plane)
            record = explorer.tell(observation, wrap_ms, plane=step.plane)
            if self.on_iteration is not None:
                self.on_iteration(record)
        return self


@dataclasses.dataclass
class RecordedEstimate:
    """The estimate from recorded wraps and what to do next (:func:`estimate_recorded`)."""

    assessment: Assessment
    record: Iteration
    stop: str | None
    next_plane: CandidatePlane | None
    why_not_done: str
    outside: int


def estimate_recorded(observations, candidates, settings, strategy="active",
                      source="the recorded wraps"):
    """The estimate of a set of recorded wraps, as a session's final estimate would be.

    One cold fit on T (:meth:`posecom.session.engine.Explorer.tell_recorded`), so a session's wraps
    replayed give that session's final estimate; the candidates not yet wrapped are measured,
    and the stop rule of the settings says whether the shape is known or which plane to wrap
    next (chosen by ``strategy``, the paper's active one by default).

    Parameters
    ----------
    observations : sequence of WrapObservation
        In the order they were made.
    candidates : sequence of CandidatePlane
        The robot's wrap set; those already wrapped (by key) are left out.
    settings : SessionSettings
    strategy : str or Strategy
    source : str
        What the wraps are (a file's name), for the messages of their checks.

    Returns
    -------
    RecordedEstimate
        ``outside`` counts the recorded contacts outside the query region: they stay in T but
        do not grow the region (arm points may lie anywhere the arm goes).
    """
    from .engine import Explorer

    if not observations:
        raise DataError("the recorded data hold no wraps")
    explorer = Explorer.from_recorded(observations, candidates, settings, strategy, source)
    a, record, step = explorer.assessment_, explorer.iterations_[-1], explorer.ask()
    region = np.asarray(settings.region)
    X = a.training_set.X[a.training_set.kind == "contact"]  # on the object, which it holds
    outside = int(np.count_nonzero(np.any((region[:, 0] > X) | (region[:, 1] < X), axis=1)))
    return RecordedEstimate(a, record, explorer.stop_reason_,
                            None if step.done else step.plane, explorer.continue_reason_,
                            outside)
