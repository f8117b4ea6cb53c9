"""Settings of a session: strategy, stopping rule, prior mean, bounds, region (all SI units).

The values a session (:mod:`posecom.session.explore`) and recorded data
(:func:`posecom.session.explore.estimate_recorded`) are run with, validated once here;
``PAPER_METHOD`` holds the paper's.
"""

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..gpis.data import DEFAULT_OFFSET, THIN_SPACING
from ..gpis.model import DEFAULT_BOUNDS
from ..gpis.surface import DEFAULT_GRID_STEP
from ..region import PAPER_REGION, WORKSPACE_REGION, resolve_region
from .stopping import DEFAULT_STOP, STOP_RULES
from .strategies import BUILTIN_STRATEGIES

#: The names of the built-in strategies (:mod:`posecom.session.strategies`).
STRATEGIES = tuple(BUILTIN_STRATEGIES)

#: Restarts of a session's cold fits (the first and the final one), and the subsample (rows)
#: they run on: a single start from GPIS's fixed guess can end in a poor local optimum (the
#: sphere, paper setup: LML 17 against 127 on the warm path); 4 starts on all of T cost 14 s at
#: m = 1565, on 400 rows about 1 s (docs/estimation.md, "The final fit").
COLD_RESTARTS = 4
COLD_SUBSAMPLE = 400

#: Rows the hyperparameters are optimised on (a subsample in lexicographic order, so a
#: function of T), before all of T is factorised once at the optimum: in a cold fit, from the
#: best restart; in a steering fit between wraps, from the previous fit's values. Three
#: hyperparameters are well determined by a thousand points, while a Newton step on all of T
#: costs O(m^3): 43 s for the cold fit of a 10 cm can's 32 wraps (m = 3171) on all rows
#: (docs/estimation.md, "Speed"). The steering fits use the same rows as the final one: on
#: fewer (400) their optimum lies at a longer length scale (the L-block: 13-17 mm against
#: 12 mm), so they claimed stops the final fit withdrew (docs/estimation.md, "One objective").
FIT_ROWS = 1200
DEFAULT_THRESHOLD = 0.15
DEFAULT_INITIAL = 4

#: The GPIS models of a session (``SessionSettings.gpis``): ``exact``
#: (:class:`posecom.gpis.model.GPIS`), ``local`` (:class:`posecom.gpis.local.LocalGPIS`),
#: ``sparse`` (:class:`posecom.gpis.sparse.SparseGPIS`) or ``auto``: the exact one up to
#: :data:`EXACT_MAX_ROWS` rows of T, the local one up to :data:`LOCAL_MAX_ROWS`, the sparse one
#: above (:func:`chosen_model`).
GPIS_MODELS = ("auto", "exact", "local", "sparse")
#: Largest T the ``auto`` model fits exactly: at m = 4000 the exact fit is one 4000^2
#: Cholesky (0.5 s, 128 MB a matrix) and a std query costs m^2; above, the local experts are
#: faster, and as accurate by F-score@5 mm (docs/scale.md).
EXACT_MAX_ROWS = 4000
#: Largest T the ``auto`` model fits with local experts; above, inducing points. The local
#: experts meet the 20 k goal (a steering step <= 10 s: 8.4 s at 21,601 rows of the bench) and
#: their cells follow any length scale; above, their factors grow past the memory (10.9 GB at
#: 54,622 rows), while the sparse GPIS takes 0.9-1.6 GB at 21,601-109,110 rows. Its lattice
#: grows as (size / l)^2, which the bench's objects (l growing with them) do not exercise: on
#: the 21,601 rows with l = 1 cm it would need 29,408 nodes (docs/scale.md).
LOCAL_MAX_ROWS = 20000


def chosen_model(gpis, m):
    """The name of the GPIS model (``exact``, ``local`` or ``sparse``) of a fit on ``m`` rows of T
    under ``gpis`` (:data:`GPIS_MODELS`)."""
    if gpis != "auto":
        return gpis
    if m <= EXACT_MAX_ROWS:
        return "exact"
    return "local" if m <= LOCAL_MAX_ROWS else "sparse"

#: GPIS bounds of a session with the zero prior mean: the estimator's defaults (l from 3 mm).
#: With the paper's T alone a lower bound of 2 cm was needed (the likelihood chose a few
#: millimetres, the posterior fell back to the zero prior mean between the wrap lines and the
#: isosurface broke into sheets); with the region points the fitted l is 0.9-2.6 cm on its own
#: (docs/estimation.md; ``benchmarks/bench_session.py --length-scale-min 0.02``).
SESSION_BOUNDS = DEFAULT_BOUNDS
#: Coarsest isosurface grid step (m) a session takes: twice the length-scale floor of its
#: geometric priors (1 cm); on a 0.1 m step a session ran all its wraps and then found no
#: surface on the grid.
MAX_GRID_STEP = 0.02

#: With a geometric prior the length scale is kept >= this many offsets d: the targets are a
#: step of width 2 d across the surface (-1 at -d, 0, +1 at +d), so structure finer than 2 d
#: is the labelling's, not the object's. Without the floor, dense wraps pull the likelihood
#: to l ~ d with sigma_n ~ 0.003 (the bottle after 26 of 32 wraps: l 4.6 mm), and the estimate
#: falls back to the prior between the wrap lines (docs/estimation.md, "Length scale").
LENGTH_SCALE_FLOOR_OFFSETS = 2.0


#: With a geometric prior, 2 sigma_f stays <= the range of the residual y - m(x): the targets
#: are in {-1, 0, +1} and the prior in [-1, 1], so |y - m| <= 2, and a GP prior of std sigma_f
#: puts 32 % of its mass beyond that at sigma_f = 2, 5 % at 1. Above it the likelihood buys
#: sharpness the length-scale floor forbids with amplitude (the cone: sigma_f 9.4 at l = 1 cm;
#: the vase on 12 planes: a second optimum at the cap 2 with sheets in the region's walls), and
#: the mean swings far from the data (docs/estimation.md, "Length scale and signal std").
RESIDUAL_SIGMA_F_MAX = 1.0

#: Steering assessments run on a grid this many times coarser than the final one: an eighth of
#: the grid points, where the mean on the grid is most of an assessment's time over a region
#: much larger than the object; a stop is confirmed on the final grid (:class:`Session`).
STEERING_GRID_FACTOR = 2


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


#: The settings that only steer a session (which planes, how many, the steering fits); the
#: others shape the estimate of given wraps and whether it is known.
STEERING_FIELDS = ("strategy", "n_initial", "seed", "max_wraps", "steering_grid_factor",
                   "subsample_fits", "single_steering")


def differing_estimate_fields(settings, recorded):
    """The fields that shape the estimate on which ``settings`` and a run's recorded
    settings (``session.json``'s dict) differ: its estimate is not this one."""
    import json

    mine = settings.to_dict()
    return [k for k, v in mine.items() if k not in STEERING_FIELDS and k in recorded
            and json.dumps(recorded[k]) != json.dumps(v)]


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
        Stop when the largest uncertainty measure (u / sigma_f) of the available planes is
        below it; in (0, 1) with the ``coverage`` rule, since u is at most sigma_f (the
        ``paper`` rule compares u itself).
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
        Stopping rule (:mod:`posecom.session.stopping`): ``coverage`` or the paper's.
    final_fit : str
        ``cold``: the final estimate is a fit on the final T from the fixed start, a function
        of the data alone (``posecom estimate`` on the wraps gives the same); ``warm``: the
        last steering fit, warm-started along the session (depends on the order of the fits).
    steering_grid_factor : int
        The steering assessments between wraps (which plane next, may the session stop) run
        on a grid this many times coarser than ``grid_step``; the final estimate, and the check
        that confirms a stop, on ``grid_step`` itself. 1 steers on the final grid (the paper's
        tables); 2, the default, costs an eighth of the grid (docs/estimation.md, "Speed").
    subsample_fits : bool
        Optimise the hyperparameters on at most :data:`FIT_ROWS` rows, then factorise all of
        T once; between wraps, re-optimise only once T has grown by
        :data:`posecom.gpis.schedule.REOPTIMISE_GROWTH` since the last optimisation (or a stop is
        claimed), else keep them. False optimises on all of T after every wrap (the paper's
        tables).
    single_steering : bool
        The steering fits between wraps factorise all of T in single precision when they
        optimised on a subsample and the final fit is cold (:meth:`steering_precision`):
        twice as fast; the mean at the data within ``SINGLE_RESIDUAL`` (1e-4) of double, or
        the fit is double (on the duck's T the mean within 1.1e-5, the std within 2.8e-6).
        The final estimate is always double (docs/estimation.md, "Single-precision steering
        factors"). False: double throughout.
    table : bool
        The object rests on the table, the region's floor (a tabletop setup): the hull prior
        is that of the contacts and their projections on the table, and the estimate is
        closed by the table where it reaches it (docs/estimation.md, "The table"). False:
        nothing is assumed below the lowest contact (the paper's tables). Generated points
        below the table are dropped.
    consistent_offsets : bool
        Drop the generated +-d points that lie closer to another contact than to their own
        (:func:`posecom.gpis.data.consistent_offsets`); False keeps the paper's T.
    thin : float or None
        Rows of T of one kind within one voxel of this side (m) are merged at their centroid
        (:data:`posecom.gpis.data.THIN_SPACING`, 1 mm): dense or high-rate skins count once
        per voxel, not once per taxel (docs/scale.md). None keeps every row (the paper's T).
    gpis : str
        The GPIS model (:data:`GPIS_MODELS`): ``auto`` (the exact GPIS up to
        :data:`EXACT_MAX_ROWS` rows of T, local experts up to :data:`LOCAL_MAX_ROWS`, inducing
        points above; docs/scale.md), ``exact``, ``local`` or ``sparse``.
    below_points : bool
        Generate the point at -d n (y = -1) below each contact (the paper's T); False leaves
        them out (measured in docs/estimation.md, "Normals and the points below").
    free_points : bool
        Add free-space points (y = +1) on the planes of the ccw and cw wraps that touched
        nothing, near the contacts of the others (:func:`posecom.gpis.data.free_points`;
        docs/estimation.md, "Free space from the wraps that touch nothing"); False leaves the
        paper's T.
    swept_points : bool
        With ``free_points``, add the space each wrap's arm swept too (the wraps'
        ``swept_points``; docs/estimation.md, "Free space the arm swept"); False: the empty
        planes' points only (fewer rows, faster fits). Like the arm points, they are the
        arm's own shape: ``use_arm_points=False`` (contacts only) leaves them out too.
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
    prior: str = "sections"
    stop: str = DEFAULT_STOP
    final_fit: str = "cold"
    steering_grid_factor: int = STEERING_GRID_FACTOR
    subsample_fits: bool = True
    single_steering: bool = True
    table: bool = True
    consistent_offsets: bool = True
    thin: float | None = THIN_SPACING
    gpis: str = "auto"
    below_points: bool = True
    free_points: bool = True
    swept_points: bool = True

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
        if self.stop == "coverage" and self.threshold >= 1:  # u is at most sigma_f
            raise ConfigError(f"threshold must be below 1, got {self.threshold:g}: it bounds u / "
                              f"sigma_f, which is at most 1, so every plane would pass it (the "
                              f"default is {DEFAULT_THRESHOLD:g})")
        if not (np.isfinite(self.grid_step) and self.grid_step > 0):
            raise ConfigError(f"grid step must be a positive length (m), got {self.grid_step}")
        if self.grid_step > MAX_GRID_STEP:
            raise ConfigError(f"grid step {self.grid_step:g} m is coarser than {MAX_GRID_STEP:g} "
                              f"m: an isosurface on it cannot follow an object of a few cm "
                              f"(the default is {DEFAULT_GRID_STEP:g} m)")
        if not (isinstance(self.steering_grid_factor, int) and self.steering_grid_factor >= 1):
            raise ConfigError(f"the steering grid factor must be an integer >= 1, got "
                              f"{self.steering_grid_factor!r}")
        if self.final_fit not in ("cold", "warm"):
            raise ConfigError(f"final fit must be 'cold' or 'warm', got {self.final_fit!r}")
        if self.gpis not in GPIS_MODELS:
            raise ConfigError(f"gpis must be one of {', '.join(GPIS_MODELS)}, "
                              f"got {self.gpis!r}")
        if self.stop not in STOP_RULES:
            raise ConfigError(f"stop rule must be one of {', '.join(STOP_RULES)}, "
                              f"got {self.stop!r}")
        from ..gpis.prior import PRIORS

        if self.prior not in PRIORS:
            raise ConfigError(f"prior must be one of {', '.join(PRIORS)}, got {self.prior!r}")
        if self.max_wraps is not None and self.max_wraps < 1:
            raise ConfigError(f"max wraps must be >= 1, got {self.max_wraps}")
        try:
            region = resolve_region(self.region)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        object.__setattr__(self, "region", tuple(map(tuple, region.tolist())))
        from ..limits import check_settings

        check_settings(self)  # seed, max_wraps >= n_initial, offset within the region
        if self.thin is not None and not (np.isfinite(self.thin) and 0 < self.thin < self.offset):
            raise ConfigError(f"thin must be None or a spacing (m) between 0 and the offset "
                              f"{self.offset}, got {self.thin!r}")

    @property
    def steering_step(self):
        """Grid step (m) of the steering assessments between wraps."""
        return self.grid_step * self.steering_grid_factor

    def steering_precision(self, m):
        """The precision (:data:`posecom.gpis.model.PRECISIONS`) of a steering fit's factor of
        all of T (``m`` rows): single where the fit factorises T once after optimising on
        :data:`FIT_ROWS` of them and the final estimate is a cold fit of its own, else double.
        """
        single = (self.single_steering and self.subsample_fits and self.final_fit == "cold"
                  and m > FIT_ROWS)
        return "single" if single else "double"

    @property
    def sigma_f_max(self):
        """Upper bound of the fit's sigma_f (:data:`RESIDUAL_SIGMA_F_MAX` with a geometric
        prior), which the coverage stop checks (:mod:`posecom.session.stopping`)."""
        return self.bounds[0][1]

    @property
    def table_height(self):
        """Height (m) of the table the object rests on (the region's floor), or None."""
        return float(self.region[2][0]) if self.table else None

    def gpis_model(self, m):
        """The GPIS class a fit on ``m`` rows of T uses (:attr:`gpis`, :func:`chosen_model`)."""
        name = chosen_model(self.gpis, m)
        if name == "local":
            from ..gpis.local import LocalGPIS

            return LocalGPIS
        if name == "sparse":
            from ..gpis.sparse import SparseGPIS

            return SparseGPIS
        from ..gpis.model import GPIS

        return GPIS

    def to_dict(self):
        d = dataclasses.asdict(self)
        d["region"] = [list(r) for r in self.region]
        return d

    @classmethod
    def from_dict(cls, d):
        """The settings of :meth:`to_dict` (read back from JSON: lists become tuples)."""
        d = dict(d)
        if d.get("bounds") is not None:
            d["bounds"] = tuple(tuple(b) for b in d["bounds"])
        try:
            return cls(**d)
        except TypeError as err:
            raise ConfigError(f"not the settings of a session: {err}") from None


#: The paper's method on the paper's box: zero prior mean, the paper's stopping rule, the
#: paper's query region (with the region points, docs/estimation.md) and the warm fits the
#: paper's tables were made with: with the zero prior the cold optimum on dense wraps is the
#: degenerate short length scale (docs/estimation.md, "The final fit"). ``SessionSettings(
#: **PAPER_METHOD)`` reproduces the paper's tables; the defaults are this project's.
PAPER_METHOD = {"region": tuple(map(tuple, PAPER_REGION.tolist())), "prior": "zero",
                "stop": "paper", "final_fit": "warm", "steering_grid_factor": 1,
                "subsample_fits": False, "table": False, "consistent_offsets": False,
                "thin": None, "free_points": False}


#: The estimators by name (``posecom run --method``): this project's defaults, or the paper's
#: method (``PAPER_METHOD`` but its region, which is a setup of its own: ``--region paper``).
METHODS = {"default": {}, "paper": {k: v for k, v in PAPER_METHOD.items() if k != "region"}}


def settings_from_options(*, region=None, method="default", prior=None, stop_rule=None,
                          final_fit=None, region_points=None, offset=None, grid_step=None,
                          threshold=DEFAULT_THRESHOLD, seed=0, no_arm_points=False,
                          strategy="active", **extra):
    """SessionSettings from the command line's words (``None`` keeps each default).

    ``region`` is a name, six numbers or a (3, 2) array (:func:`posecom.region.resolve_region`);
    ``method`` a key of :data:`METHODS`, whose values ``prior``, ``stop_rule`` and
    ``final_fit`` override when given.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    given = {"offset": offset, "grid_step": grid_step, "region_points": region_points,
             "region": region, "prior": prior, "stop": stop_rule, "final_fit": final_fit}
    values = {**METHODS[method], **{k: v for k, v in given.items() if v is not None}}
    return SessionSettings(strategy=strategy, seed=seed, threshold=threshold,
                           use_arm_points=not no_arm_points, **values, **extra)
