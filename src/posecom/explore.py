"""The POSE-CoM session (paper Fig. 3, section 3.4): wrap, fit, measure, choose, repeat.

Four seeded random initial planes, then a strategy picks each next plane among those not yet
used: ``active`` (the plane of largest uncertainty measure u, the paper's), ``random`` or
``sequential`` (by index), all with the same stopping rule: stop when the largest u of the
still-available planes is below the threshold (0.15) or no plane is left. The session only sees
wraps through a callable that returns :class:`posecom.gpis.data.WrapObservation`, so the same
loop runs on the simulator or on recorded data.
"""

import dataclasses
import time

import numpy as np

from .errors import ConfigError, DataError
from .gpis.data import DEFAULT_OFFSET, training_set
from .gpis.model import DEFAULT_BOUNDS, GPIS
from .gpis.surface import DEFAULT_GRID_STEP, extract_isosurface, plane_uncertainties
from .region import PAPER_REGION, WORKSPACE_REGION, resolve_region
from .stopping import DEFAULT_STOP, STOP_RULES, check_stop, relative_uncertainties

STRATEGIES = ("active", "random", "sequential")

#: Restarts of a session's cold fits (the first and the final one), and the subsample (rows)
#: they run on: a single start from GPIS's fixed guess can end in a poor local optimum (the
#: sphere, paper setup: LML 17 against 127 on the warm path); 4 starts on all of T cost 14 s at
#: m = 1565, on 400 rows about 1 s (docs/estimation.md, "The final fit").
COLD_RESTARTS = 4
COLD_SUBSAMPLE = 400
DEFAULT_THRESHOLD = 0.15
DEFAULT_INITIAL = 4

#: GPIS bounds of a session with the zero prior mean: the estimator's defaults (l from 3 mm).
#: With the paper's T alone a lower bound of 2 cm was needed (the likelihood chose a few
#: millimetres, the posterior fell back to the zero prior mean between the wrap lines and the
#: isosurface broke into sheets); with the region points the fitted l is 0.9-2.6 cm on its own
#: (docs/estimation.md; ``benchmarks/bench_session.py --length-scale-min 0.02``).
SESSION_BOUNDS = DEFAULT_BOUNDS

#: With a geometric prior the length scale is kept >= this many offsets d: the targets are a
#: step of width 2 d across the surface (-1 at -d, 0, +1 at +d), so structure finer than 2 d
#: is the labelling's, not the object's. Without the floor, dense wraps pull the likelihood
#: to l ~ d with sigma_n ~ 0.003 (the bottle after 26 of 32 wraps: l 4.6 mm), and the estimate
#: falls back to the prior between the wrap lines (docs/estimation.md, "Length scale").
LENGTH_SCALE_FLOOR_OFFSETS = 2.0


#: With a geometric prior, sigma_f stays <= the range of the residual y - m(x): the targets are
#: in {-1, 0, +1} and the prior in [-1, 1], so |y - m| <= 2. Above it the likelihood buys
#: sharpness the length-scale floor forbids with amplitude (the cone: sigma_f 9.4 at l = 1 cm),
#: and the mean swings far from the data into the region's walls.
RESIDUAL_SIGMA_F_MAX = 2.0


def session_bounds(prior, offset):
    """GPIS hyperparameter bounds of a session: :data:`SESSION_BOUNDS`, and with a geometric
    prior a floor on l (:data:`LENGTH_SCALE_FLOOR_OFFSETS`) and a cap on sigma_f
    (:data:`RESIDUAL_SIGMA_F_MAX`)."""
    if prior == "zero":
        return SESSION_BOUNDS
    ((f_lo, f_hi), (l_lo, l_hi), n) = SESSION_BOUNDS
    return ((f_lo, min(f_hi, RESIDUAL_SIGMA_F_MAX)),
            (max(l_lo, LENGTH_SCALE_FLOOR_OFFSETS * offset), l_hi), n)


@dataclasses.dataclass(frozen=True)
class CandidatePlane:
    """A wrap the robot can make: a plane (point, unit normal) and a direction."""

    index: int
    direction: str
    point: np.ndarray
    normal: np.ndarray
    tilt: float = float("nan")

    @property
    def key(self):
        return f"{self.index}{self.direction}"

    def to_dict(self):
        return {"index": self.index, "direction": self.direction, "tilt": self.tilt,
                "normal": np.asarray(self.normal).tolist()}


@dataclasses.dataclass(frozen=True)
class SessionSettings:
    """Settings of a session (all SI units).

    Parameters
    ----------
    strategy : str
        ``active``, ``random`` or ``sequential``.
    n_initial : int
        Random initial planes (paper: 4).
    threshold : float
        Stop when the largest uncertainty measure of the available planes is below it.
    seed : int
        Seeds the initial planes, the ``random`` strategy and the GPIS restarts.
    region : str or array-like, shape (3, 2), optional
        Query region (m): a name (``workspace``, ``paper``), six numbers or (min, max) rows;
        the default workspace box if omitted (:func:`posecom.region.resolve_region`). Never
        computed from the object.
    grid_step : float
        Grid step of the isosurface (m).
    offset : float
        d of the generated points (m).
    use_arm_points : bool
        False for the contacts-only ablation.
    region_points : bool, optional
        Add y = +1 points on the region's walls and ceiling to T
        (:func:`posecom.gpis.data.region_points`); False gives the paper's T exactly. Default
        (None): on with the zero prior mean, which needs them far from the data, off with the
        sphere prior, which is +1 there already (docs/estimation.md).
    max_wraps : int, optional
        Stop after this many wraps at most.
    bounds : tuple, optional
        GPIS hyperparameter bounds ((sigma_f), (length_scale), (sigma_n)); default
        :func:`session_bounds` (l >= 2 d with a geometric prior).
    prior : str
        Prior mean of the GPIS (:data:`posecom.gpis.prior.PRIORS`).
    stop : str
        Stopping rule (:mod:`posecom.stopping`): ``coverage`` or the paper's.
    final_fit : str
        ``cold``: the final estimate is a fit on the final T from the fixed start, a function
        of the data alone (``posecom estimate`` on the wraps gives the same); ``warm``: the
        last steering fit, warm-started along the session (depends on the order of the fits).
    """

    strategy: str = "active"
    n_initial: int = DEFAULT_INITIAL
    threshold: float = DEFAULT_THRESHOLD
    seed: int = 0
    region: tuple = tuple(map(tuple, WORKSPACE_REGION.tolist()))
    grid_step: float = DEFAULT_GRID_STEP
    offset: float = DEFAULT_OFFSET
    use_arm_points: bool = True
    region_points: bool | None = None
    max_wraps: int | None = None
    bounds: tuple = None
    prior: str = "hull"
    stop: str = DEFAULT_STOP
    final_fit: str = "cold"

    def __post_init__(self):
        if self.bounds is None:
            object.__setattr__(self, "bounds", session_bounds(self.prior, self.offset))
        if self.region_points is None:
            object.__setattr__(self, "region_points", self.prior == "zero")
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"strategy must be one of {', '.join(STRATEGIES)}, "
                              f"got {self.strategy!r}")
        if not (isinstance(self.n_initial, int) and self.n_initial >= 1):
            raise ConfigError(f"the number of initial planes must be >= 1, got {self.n_initial}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ConfigError(f"threshold must be a positive number, got {self.threshold}")
        if not (np.isfinite(self.grid_step) and self.grid_step > 0):
            raise ConfigError(f"grid step must be a positive length (m), got {self.grid_step}")
        if self.final_fit not in ("cold", "warm"):
            raise ConfigError(f"final fit must be 'cold' or 'warm', got {self.final_fit!r}")
        if self.stop not in STOP_RULES:
            raise ConfigError(f"stop rule must be one of {', '.join(STOP_RULES)}, "
                              f"got {self.stop!r}")
        from .gpis.prior import PRIORS

        if self.prior not in PRIORS:
            raise ConfigError(f"prior must be one of {', '.join(PRIORS)}, got {self.prior!r}")
        if self.max_wraps is not None and self.max_wraps < 1:
            raise ConfigError(f"max wraps must be >= 1, got {self.max_wraps}")
        try:
            region = resolve_region(self.region)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        object.__setattr__(self, "region", tuple(map(tuple, region.tolist())))
        from .limits import check_settings

        check_settings(self)  # seed, max_wraps >= n_initial, offset within the region

    def to_dict(self):
        d = dataclasses.asdict(self)
        d["region"] = [list(r) for r in self.region]
        return d


#: The paper's method on the paper's box: zero prior mean, the paper's stopping rule, the
#: paper's query region (with the region points, docs/estimation.md) and the warm fits the
#: paper's tables were made with: with the zero prior the cold optimum on dense wraps is the
#: degenerate short length scale (docs/estimation.md, "The final fit"). ``SessionSettings(
#: **PAPER_METHOD)`` reproduces the paper's tables; the defaults are this project's.
PAPER_METHOD = {"region": tuple(map(tuple, PAPER_REGION.tolist())), "prior": "zero",
                "stop": "paper", "final_fit": "warm"}


def settings_from_options(*, region=None, prior="hull", stop_rule=DEFAULT_STOP,
                          region_points=None, offset=None, grid_step=None,
                          threshold=DEFAULT_THRESHOLD, seed=0, no_arm_points=False,
                          strategy="active", **extra):
    """SessionSettings from the command line's words (``None`` keeps each default).

    ``region`` is a name, six numbers or a (3, 2) array (:func:`posecom.region.resolve_region`).
    """
    values = {"offset": offset, "grid_step": grid_step, "region_points": region_points,
              "region": region}
    return SessionSettings(strategy=strategy, seed=seed, threshold=threshold,
                           use_arm_points=not no_arm_points, prior=prior, stop=stop_rule,
                           **{k: v for k, v in values.items() if v is not None}, **extra)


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


@dataclasses.dataclass
class Assessment:
    """The estimate from a set of wraps and the uncertainty measure of the remaining planes."""

    training_set: object
    model: GPIS
    isosurface: object
    uncertainties: np.ndarray
    fit_time_s: float
    query_time_s: float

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

    def check_stop(self, settings):
        """(stop, why not) on the settings' threshold and rule (:func:`posecom.stopping`)."""
        return check_stop(self.uncertainties, self.model.sigma_f_, self.isosurface.grid_mean,
                          settings.threshold, settings.stop)


def assess(observations, available, settings, previous=None, vertex_std=True):
    """Build T, fit the GPIS, extract the isosurface, measure each available plane.

    The fit starts from ``previous`` (a fitted GPIS: one warm local optimisation, for the
    steering fits between wraps) or, if None, from the fixed starts of a cold fit, so that
    the estimate is a function of T and the settings alone (the final estimate of a session and
    of ``posecom estimate`` on its wraps). ``vertex_std=False`` leaves the isosurface's
    vertex std to be computed when an output needs it (:meth:`Isosurface.with_std`).

    Raises
    ------
    DataError
        If the wraps hold no contact point.
    """
    s = settings
    T = training_set(observations, s.offset, s.use_arm_points,
                     region=s.region if s.region_points else None)
    if T.counts()["contact"] == 0:
        raise DataError("no contact points in the wraps so far: the robot never touched the "
                        "object (is it within reach of the wrapping planes?)")
    start = time.perf_counter()
    # A cold fit (no previous) depends on T alone: fixed restarts (not the session's seed)
    # on a subsample, then the full data from the best (GPIS.restart_subsample).
    model = GPIS(bounds=s.bounds, random_state=0, prior=s.prior, n_restarts=COLD_RESTARTS,
                 restart_subsample=COLD_SUBSAMPLE).fit(T.X, T.y, warm_start=previous)
    fit_time = time.perf_counter() - start
    start = time.perf_counter()
    iso = extract_isosurface(model, np.array(s.region), s.grid_step,
                             support=T.X[T.kind == "contact"], vertex_std=vertex_std)
    u, _ = plane_uncertainties(model, iso, [(p.point, p.normal) for p in available])
    return Assessment(T, model, iso, np.asarray(u, float), fit_time,
                      time.perf_counter() - start)


def iteration_record(number, plane, why, observation, a, available, chosen, wrap_ms):
    """The :class:`Iteration` of one assessment (shared by sessions and recorded data)."""
    model = a.model
    return Iteration(
        number=number, plane=plane, why=why,
        status="complete" if observation.complete else "partial",
        points=a.training_set.counts(),
        hyperparameters={"sigma_f": model.sigma_f_, "length_scale": model.length_scale_,
                         "sigma_n": model.sigma_n_},
        log_marginal_likelihood=float(model.log_marginal_likelihood_value_),
        uncertainties={p.key: float(v) for p, v in zip(available, a.uncertainties,
                                                        strict=True)},
        chosen=chosen, surface_vertices=len(a.isosurface.vertices), wrap_time_ms=wrap_ms,
        fit_time_s=a.fit_time_s, query_time_s=a.query_time_s)


class Session:
    """A POSE-CoM session over a set of candidate planes.

    Parameters
    ----------
    candidates : sequence of CandidatePlane
    wrap : callable
        ``wrap(candidate) -> (WrapObservation, time_ms)``: performs (or replays) the wrap.
    settings : SessionSettings
    on_iteration : callable, optional
        Called with each :class:`Iteration` as soon as it is recorded (progress, saving).

    Attributes (after :meth:`run`)
    ------------------------------
    iterations, observations : list
    training_set_ : TrainingSet
    model_ : GPIS
        The final estimate's model: a cold fit on the final T (:func:`assess`), so the same
        wraps give the same estimate whatever the order of the fits.
    isosurfaces_ : list of Isosurface, one per iteration (the last one the final estimate)
    stop_reason_ : str
    continue_reason_ : str
        Why the last threshold check did not stop ("" if it did, or was never made).
    """

    def __init__(self, candidates, wrap, settings=None, on_iteration=None):
        self.candidates = list(candidates)
        self.wrap = wrap
        self.settings = SessionSettings() if settings is None else settings
        self.on_iteration = on_iteration
        self.iterations, self.observations, self.isosurfaces_ = [], [], []
        self.model_ = self.training_set_ = None
        self.stop_reason_ = None
        self.continue_reason_ = ""

    def _decide(self, a, available, initial, rng):
        """(next plane, why, chosen record, stop reason) after an assessment."""
        s, done = self.settings, len(self.observations)
        if done < s.n_initial:
            return initial[done], "initial", None, None
        if not available:
            return None, None, None, "planes exhausted"
        if s.max_wraps is not None and done >= s.max_wraps:
            return None, None, None, "max wraps"
        stop, self.continue_reason_ = a.check_stop(s)
        if stop:
            return None, None, None, "threshold"
        if s.strategy == "active":
            plane = available[a.active_choice(s)]
        elif s.strategy == "random":
            plane = available[int(rng.integers(len(available)))]
        else:
            plane = available[0]
        return plane, s.strategy, a.chosen(plane, available), None

    def run(self):
        s = self.settings
        rng = np.random.default_rng(s.seed)
        available = list(self.candidates)
        if len(available) < s.n_initial:
            raise ConfigError(f"{s.n_initial} initial planes requested but only "
                              f"{len(available)} planes are available")
        initial = [available[i] for i in rng.choice(len(available), s.n_initial, replace=False)]
        plane, why = initial[0], "initial"
        while True:
            observation, wrap_ms = self.wrap(plane)
            self.observations.append(observation)
            available.remove(plane)
            a = assess(self.observations, available, s, self.model_, vertex_std=False)
            next_plane, next_why, chosen, stop = self._decide(a, available, initial, rng)
            if stop is not None and s.final_fit == "cold":  # a function of the final T alone
                a = assess(self.observations, available, s)
            elif stop is not None:
                a.isosurface = a.isosurface.with_std(a.model)
            if stop not in (None, "threshold"):  # why the final estimate is not known
                self.continue_reason_ = a.check_stop(s)[1]
            self.model_, self.training_set_ = a.model, a.training_set
            self.isosurfaces_.append(a.isosurface)
            record = iteration_record(len(self.observations), plane, why, observation, a,
                                      available, chosen, wrap_ms)
            record.continue_reason = "" if stop == "threshold" else self.continue_reason_
            self.iterations.append(record)
            if self.on_iteration is not None:
                self.on_iteration(record)
            if stop is not None:
                self.stop_reason_ = stop
                return self
            plane, why = next_plane, next_why


@dataclasses.dataclass
class RecordedEstimate:
    """The estimate from recorded wraps and what to do next (:func:`estimate_recorded`)."""

    assessment: Assessment
    record: Iteration
    stop: str | None
    next_plane: CandidatePlane | None
    why_not_done: str
    outside: int


def estimate_recorded(observations, candidates, settings):
    """The estimate of a set of recorded wraps, as a session's final estimate would be.

    One cold fit on T (:func:`assess` without a warm start), so a session's wraps replayed give
    that session's final estimate; the candidates not yet wrapped are measured, and the stop
    rule of the settings says whether the shape is known or which plane to wrap next.

    Parameters
    ----------
    observations : sequence of WrapObservation
        In the order they were made.
    candidates : sequence of CandidatePlane
        The robot's wrap set; those already wrapped (by key) are left out.
    settings : SessionSettings

    Returns
    -------
    RecordedEstimate
        ``outside`` counts the recorded points outside the query region: they stay in T but
        do not grow the region.
    """
    if not observations:
        raise DataError("the recorded data hold no wraps")
    used = {o.key for o in observations}
    available = [c for c in candidates if c.key not in used]
    a = assess(observations, available, settings)
    stop, why = a.check_stop(settings)
    if not available:
        stop, why = "planes exhausted", ""
    else:
        stop = "threshold" if stop else None
    nxt = None if stop else available[a.active_choice(settings)]
    chosen = None if nxt is None else a.chosen(nxt, available)
    last = observations[-1]
    plane = CandidatePlane(last.plane_index, last.direction, last.plane_point,
                           last.plane_normal, last.tilt)
    record = iteration_record(len(observations), plane, "recorded", last, a, available,
                              chosen, 0.0)
    region = np.asarray(settings.region)
    X = a.training_set.X[a.training_set.kind != "region"]
    outside = int(np.count_nonzero(np.any((region[:, 0] > X) | (region[:, 1] < X), axis=1)))
    return RecordedEstimate(a, record, stop, nxt, why, outside)
