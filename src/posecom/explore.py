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
from .region import DEFAULT_REGION, check_region

STRATEGIES = ("active", "random", "sequential")
DEFAULT_THRESHOLD = 0.15
DEFAULT_INITIAL = 4

#: GPIS bounds of a session: the estimator's defaults (l from 3 mm). With the paper's T alone a
#: lower bound of 2 cm was needed (the likelihood chose a few millimetres, the posterior fell back
#: to the zero prior mean between the wrap lines and the isosurface broke into sheets); with the
#: region points the fitted l is 0.9-2.6 cm on its own and the estimates are better without the
#: bound (docs/estimation.md; ``benchmarks/bench_session.py --length-scale-min 0.02``).
SESSION_BOUNDS = DEFAULT_BOUNDS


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
    region : array-like, shape (3, 2), optional
        Query region; the paper's 10 x 10 x 8 cm box if omitted.
    grid_step : float
        Grid step of the isosurface (m).
    offset : float
        d of the generated points (m).
    use_arm_points : bool
        False for the contacts-only ablation.
    region_points : bool
        Add y = +1 points on the region's walls and ceiling to T
        (:func:`posecom.gpis.data.region_points`); False gives the paper's T exactly.
    max_wraps : int, optional
        Stop after this many wraps at most.
    bounds : tuple, optional
        GPIS hyperparameter bounds ((sigma_f), (length_scale), (sigma_n)); see
        :data:`SESSION_BOUNDS`.
    """

    strategy: str = "active"
    n_initial: int = DEFAULT_INITIAL
    threshold: float = DEFAULT_THRESHOLD
    seed: int = 0
    region: tuple = tuple(map(tuple, DEFAULT_REGION.tolist()))
    grid_step: float = DEFAULT_GRID_STEP
    offset: float = DEFAULT_OFFSET
    use_arm_points: bool = True
    region_points: bool = True
    max_wraps: int | None = None
    bounds: tuple = None

    def __post_init__(self):
        if self.bounds is None:
            object.__setattr__(self, "bounds", SESSION_BOUNDS)
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"strategy must be one of {', '.join(STRATEGIES)}, "
                              f"got {self.strategy!r}")
        if not (isinstance(self.n_initial, int) and self.n_initial >= 1):
            raise ConfigError(f"the number of initial planes must be >= 1, got {self.n_initial}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ConfigError(f"threshold must be a positive number, got {self.threshold}")
        if not (np.isfinite(self.grid_step) and self.grid_step > 0):
            raise ConfigError(f"grid step must be a positive length (m), got {self.grid_step}")
        if self.max_wraps is not None and self.max_wraps < 1:
            raise ConfigError(f"max wraps must be >= 1, got {self.max_wraps}")
        try:
            region = check_region(self.region)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        object.__setattr__(self, "region", tuple(map(tuple, region.tolist())))

    def to_dict(self):
        d = dataclasses.asdict(self)
        d["region"] = [list(r) for r in self.region]
        return d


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

    def to_dict(self):
        return {"iteration": self.number, "plane": self.plane.to_dict(), "why": self.why,
                "status": self.status, "points": self.points,
                "hyperparameters": self.hyperparameters,
                "log_marginal_likelihood": self.log_marginal_likelihood,
                "uncertainties": {k: (None if not np.isfinite(v) else v)
                                  for k, v in self.uncertainties.items()},
                "chosen": self.chosen, "surface_vertices": self.surface_vertices,
                "wrap_time_ms": self.wrap_time_ms, "fit_time_s": self.fit_time_s,
                "query_time_s": self.query_time_s}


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


def assess(observations, available, settings, previous=None):
    """Build T, fit the GPIS (warm-started from ``previous``), extract, measure each plane.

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
    model = GPIS(bounds=s.bounds, random_state=s.seed).fit(T.X, T.y, warm_start=previous)
    fit_time = time.perf_counter() - start
    start = time.perf_counter()
    iso = extract_isosurface(model, np.array(s.region), s.grid_step,
                             support=T.X[T.kind == "contact"])
    u, _ = plane_uncertainties(model, iso, [(p.point, p.normal) for p in available])
    return Assessment(T, model, iso, np.asarray(u, float), fit_time,
                      time.perf_counter() - start)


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
    isosurfaces_ : list of Isosurface, one per iteration
    stop_reason_ : str
    """

    def __init__(self, candidates, wrap, settings=None, on_iteration=None):
        self.candidates = list(candidates)
        self.wrap = wrap
        self.settings = SessionSettings() if settings is None else settings
        self.on_iteration = on_iteration
        self.iterations, self.observations, self.isosurfaces_ = [], [], []
        self.model_ = self.training_set_ = None
        self.stop_reason_ = None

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
            a = assess(self.observations, available, s, self.model_)
            self.model_, self.training_set_ = a.model, a.training_set
            self.isosurfaces_.append(a.isosurface)
            u = a.uncertainties
            done = len(self.observations)
            next_plane, next_why, chosen, stop = None, None, None, None
            if done < s.n_initial:
                next_plane, next_why = initial[done], "initial"
            elif not available:
                stop = "planes exhausted"
            elif s.max_wraps is not None and done >= s.max_wraps:
                stop = "max wraps"
            else:
                best = a.best(available)
                if best is not None and u[best] < s.threshold:
                    stop = "threshold"
                else:
                    if s.strategy == "active":
                        next_plane = available[0 if best is None else best]
                    elif s.strategy == "random":
                        next_plane = available[int(rng.integers(len(available)))]
                    else:
                        next_plane = available[0]
                    next_why = s.strategy
                    i = available.index(next_plane)
                    chosen = {"plane": next_plane.key,
                              "u": float(u[i]) if np.isfinite(u[i]) else None,
                              "max_u": None if best is None else float(u[best])}
            model = a.model
            record = Iteration(
                number=done, plane=plane, why=why,
                status="complete" if observation.complete else "partial",
                points=a.training_set.counts(),
                hyperparameters={"sigma_f": model.sigma_f_, "length_scale": model.length_scale_,
                                 "sigma_n": model.sigma_n_},
                log_marginal_likelihood=float(model.log_marginal_likelihood_value_),
                uncertainties={p.key: float(v) for p, v in zip(available, u, strict=True)},
                chosen=chosen, surface_vertices=len(a.isosurface.vertices),
                wrap_time_ms=wrap_ms, fit_time_s=a.fit_time_s, query_time_s=a.query_time_s)
            self.iterations.append(record)
            if self.on_iteration is not None:
                self.on_iteration(record)
            if stop is not None:
                self.stop_reason_ = stop
                return self
            plane, why = next_plane, next_why
