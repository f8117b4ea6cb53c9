"""Evaluation against ground truth: the paper's Tables 1 and 2 and what the paper only claims.

Everything here may look at the true mesh: it measures a session, it never steers one. One
:func:`evaluate_run` runs a session (simulated wraps, or the point-probe baseline) and scores
its estimate after every wrap or probe:

- surface accuracy: symmetric Chamfer distance and F-score at 2, 5, 10 mm over the whole object
  and over its reachable part (the true surface within 5 mm of a contact that any default wrap
  makes on the original mesh, docs/metrics.md), and volumetric IoU (4 mm voxels);
- Table 2: at the checkpoints, every default wrap replanned on the reconstructed mesh (marching
  cubes of the estimate) from the same initial configuration, and the mean normalised distance
  of its final configuration to the same wrap's on the original mesh.
"""

import dataclasses
import time

import numpy as np

from ..region import resolve_region
from ..scene.geometry import SurfaceDistance
from ..session.explore import SessionSettings
from ..simulator.session import planes_for, simulated_session
from ..wrapping.planner import plan_wrap
from ..wrapping.result import WrapResult
from . import metrics

#: The paper's checkpoints (Table 2): wraps used for intermediate models 1, 2 and the final one.
PAPER_CHECKPOINTS = {"sphere": (4, 5, 7), "bunny": (6, 9, 12), "vase": (6, 9, 12)}
DEFAULT_CHECKPOINTS = (4, 8, 12)

#: Voxel edge (m) of the IoU scored after every wrap.
IOU_STEP = 0.004


@dataclasses.dataclass
class GroundTruth:
    """An object's true mesh and what the default wraps do on it (computed once per object)."""

    obj: object
    spec: object
    planes: list
    wraps: list  # WrapResult per default wrap on the original mesh
    contacts: np.ndarray  # all contact points of those wraps, (k, 3)
    samples: np.ndarray = None  # surface samples of the true mesh, (m, 3)
    samples_reachable: np.ndarray = None  # which samples are in the reachable part, (m,)
    region: np.ndarray = None  # the query region of the sessions, (3, 2)
    _voxels: dict = dataclasses.field(default_factory=dict)  # region key -> (centres, inside)

    @classmethod
    def of(cls, obj, spec, samples=5000, seed=0, region="paper", made=()):
        """The truth of ``obj``; its wraps are those of the session's plane set on ``region``
        (a name or a box, :func:`posecom.region.resolve_region`).

        ``made`` holds ``wraps.json`` records of wraps the simulated robot already made on
        ``obj`` with ``spec`` (a run's): a plane of the set that one of them was made on, to
        the bit, takes it instead of planning it again (the simulator is deterministic).
        """
        planes = planes_for(spec, resolve_region(region))
        wraps = [_made_on(p, made, obj.distance) or plan_wrap(obj.distance, spec, p)
                 for p in planes]
        contacts = np.concatenate([w.contacts.point for w in wraps] + [np.zeros((0, 3))])
        points = metrics.outer_surface_samples(obj.vertices, obj.faces, samples,
                                               np.random.default_rng(seed))
        return cls(obj, spec, planes, wraps, contacts, points,
                   metrics.reachable_mask(points, contacts), resolve_region(region))

    def reachable(self, points):
        return metrics.reachable_mask(points, self.contacts)


#: Largest distance (m) of a recorded wrap's contacts from the true surface for the wrap to be
#: taken as the simulated robot's own on it (the simulator's contacts are closest points:
#: 2e-17 m on the apple's run). Real or noisy data are made again on the truth.
MADE_ON_TRUTH = 1e-9


def _made_on(plane, records, distance=None):
    """The WrapResult of the record made on ``plane`` (index, direction, tilt, normal and
    point equal to the bit; not on a turntable), or None.

    Only a simulated wrap's complete record (every field of :meth:`WrapResult.to_dict`) whose
    contacts lie on the true surface (``distance``, a SurfaceDistance; within
    :data:`MADE_ON_TRUTH`) is taken: the truth's wraps are the simulated robot's on the true
    mesh, never a recording's.
    """
    for r in records:
        p = r.get("plane", {})
        if (p.get("index"), r.get("direction"), p.get("tilt")) == \
                (plane.index, plane.direction, plane.tilt) and "turn" not in p and \
                p.get("normal") == plane.normal.tolist() and \
                p.get("point") == plane.origin.tolist():
            return _simulated_record(r, plane, distance)
    return None


def _simulated_record(record, plane, distance):
    """The WrapResult of ``record`` if it is a simulated wrap's on the truth, else None."""
    if not set(record) >= _SIMULATED_FIELDS:
        return None
    try:
        wrap = WrapResult.from_dict(record, plane)
    except (TypeError, ValueError, KeyError):
        return None
    points = wrap.contacts.point
    if distance is not None and len(points) and distance.query(points)[0].max() > MADE_ON_TRUTH:
        return None
    return wrap


#: The fields of a simulated wrap's record (WrapResult.to_dict; swept_points optional).
_SIMULATED_FIELDS = frozenset({"plane", "direction", "status", "reason", "initial_config",
                               "final_config", "trajectory", "contacts", "arm_points",
                               "enclosing_steps", "advancing_steps", "queries", "time_ms"})


def surface_scores(isosurface, truth, count=None, seed=0):
    """Chamfer (mm) and F-scores of an estimate, over the whole object and its reachable part.

    The true mesh's samples are drawn once (:class:`GroundTruth`); each estimate is sampled
    with ``count`` points (as many as the truth by default) and both directions' exact
    point-to-mesh distances are taken once, then split by part (metrics.surface_distances'
    rule: an estimate sample belongs to the part of its closest true point).
    """
    count = len(truth.samples) if count is None else count
    out = {}
    if isosurface.empty:
        d_est, closest = np.zeros(0), np.zeros((0, 3))
        d_gt = np.full(len(truth.samples), np.inf)
    else:
        est = metrics.sample_surface(isosurface.vertices, isosurface.faces, count,
                                     np.random.default_rng(seed))
        d_est, closest, _ = truth.obj.distance.query(est)
        d_gt = SurfaceDistance(isosurface.vertices, isosurface.faces).distance(truth.samples)
    reach_est = truth.reachable(closest) if len(closest) else np.zeros(0, bool)
    for part, (e, g) in (("", (d_est, d_gt)),
                         ("reach_", (d_est[reach_est], d_gt[truth.samples_reachable]))):
        chamfer, fs = metrics.scores_from_distances(e, g)
        out[f"{part}chamfer_mm"] = 1e3 * chamfer
        for t, f in zip(fs.thresholds, fs.f, strict=True):
            out[f"{part}f{1e3 * t:.0f}"] = float(f)
    return out


def wrap_distance(isosurface, truth):
    """Table 2: mean normalised final-configuration distance, reconstructed vs original."""
    if isosurface.empty:
        return float("nan")
    surface = SurfaceDistance(isosurface.vertices, isosurface.faces)
    pairs = [(plan_wrap(surface, truth.spec, p).final_config, w.final_config)
             for p, w in zip(truth.planes, truth.wraps, strict=True)]
    return metrics.mean_config_distance(pairs, truth.spec)


def iou(isosurface, truth, step=IOU_STEP):
    """Volumetric IoU of an estimate (metrics.volumetric_iou's voxels and inside rule).

    The true mesh's voxels are classified once per region and step (cached on ``truth``), so
    scoring an estimate after every wrap costs one winding-number pass over its own mesh.
    """
    region = np.asarray(isosurface.region, float)
    key = (region.tobytes(), step)
    if key not in truth._voxels:
        centres = metrics.voxel_centres(region, step)
        truth._voxels[key] = (centres, metrics.inside(truth.obj.vertices, truth.obj.faces,
                                                      centres))
    centres, gt = truth._voxels[key]
    est = metrics.inside(isosurface.vertices, isosurface.faces, centres)
    return metrics.iou_of_masks(est, gt)


@dataclasses.dataclass
class RunScore:
    """One evaluated run: its settings, its Table 1 row, its curves and checkpoints."""

    object: str
    method: str
    seed: int
    arm_points: bool
    noise: tuple
    wraps: int
    stop_reason: str
    contact_points: int
    arm_point_count: int
    t_wrap_ms: float
    curve: list  # per wrap or probe: {"motions", "points", chamfer/F-scores...}
    checkpoints: list  # {"wraps", "wrap_distance", "iou"}
    time_s: float
    unsupported: float | None = None  # the final estimate's (posecom.session.support); probe: None

    def to_dict(self):
        return dataclasses.asdict(self)


def evaluate_run(truth, method="active", seed=0, arm_points=True, noise=(0.0, 0.0),
                 checkpoints=None, grid_step=None, samples=None, table2=True, **settings):
    """Run one session on the simulated robot and score it after every wrap.

    The session runs on the truth's region (its plane set, :meth:`GroundTruth.of`).

    Parameters
    ----------
    truth : GroundTruth
    method : str
        ``active``, ``random`` or ``sequential`` (the session's strategy).
    seed : int
    arm_points : bool
        False for the contacts-only ablation.
    noise : tuple of float
        (position std m, normal std rad) of the tactile skin.
    checkpoints : sequence of int, optional
        Wrap counts for Table 2 and IoU; the paper's for the object by default.
    grid_step : float, optional
        Isosurface grid step (coarser in quick mode).
    samples : int, optional
        Surface samples of each estimate (as many as the truth's by default).
    table2 : bool
        Replan the wraps on the reconstructed meshes at the checkpoints.
    **settings
        Further :class:`SessionSettings` fields (``prior``, ``stop``, ...).

    Returns
    -------
    RunScore
    """
    from ..sensing.noise import noise_rng, perturb_observation

    name = truth.obj.name
    checkpoints = tuple(checkpoints or PAPER_CHECKPOINTS.get(name, DEFAULT_CHECKPOINTS))
    kwargs = {} if grid_step is None else {"grid_step": grid_step}
    region = tuple(map(tuple, truth.region.tolist()))
    settings = SessionSettings(strategy=method, seed=seed, use_arm_points=arm_points,
                               region=region, **kwargs, **settings)
    rng = noise_rng(seed)
    observe = None
    if any(noise):
        def observe(obs):
            return perturb_observation(obs, noise[0], noise[1], rng)

    start = time.perf_counter()
    session, results = simulated_session(truth.obj, truth.spec, settings, planes=truth.planes,
                                         observe=observe)
    curve, scored = [], {}
    done = len(session.iterations)
    # A session that stops early scores its last estimate at the later checkpoints.
    targets = [min(c, done) for c in checkpoints]
    for it, iso in zip(session.iterations, session.isosurfaces_, strict=True):
        row = {"motions": it.number, "points": sum(it.points.values()), "iou": iou(iso, truth)}
        row.update(surface_scores(iso, truth, samples, seed))
        curve.append(row)
        if it.number in targets:
            scored[it.number] = {"wraps": it.number, "f5": row["f5"], "iou": row["iou"],
                                 "wrap_distance": wrap_distance(iso, truth) if table2 else None}
    marks = [dict(scored[t], checkpoint=c) for c, t in zip(checkpoints, targets, strict=True)]
    counts = session.training_set_.counts()
    return RunScore(name, method, seed, arm_points, tuple(noise), done, session.stop_reason_,
                    counts["contact"], counts["arm"],
                    float(np.median([r.time_ms for r in results])), curve, marks,
                    time.perf_counter() - start, session.unsupported_share_)


def evaluate_directory(run_dir, spec=None, samples=20000, step=None):
    """Metrics of a finished ``posecom run`` against its ground truth; writes metrics.json.

    ``step(text)`` is called before each slow part (a progress display): the wraps of every
    candidate on the true object (its reachable part), the surface scores, and the run's
    wraps made again on the estimate (Table 2's distance).
    """
    import json
    from pathlib import Path

    from ..errors import DataError
    from ..gpis.surface import Isosurface
    from ..report.estimate import read_estimate_ply
    from ..robot.spec import spec_from_dict

    run_dir = Path(run_dir)
    try:
        session = json.loads((run_dir / "session.json").read_text())
        vertices, faces, std = read_estimate_ply(run_dir / "estimate.ply")
    except (OSError, ValueError) as err:
        raise DataError(f"{run_dir}: not a finished run ({err}); run `posecom run` first") \
            from None
    if not isinstance(session, dict) or not isinstance(session.get("settings"), dict):
        raise DataError(f"{run_dir}/session.json is not a posecom session; run `posecom run`")
    spec = spec or spec_from_dict(session.get("robot", {}), source=str(run_dir))
    region = np.asarray(session["settings"]["region"], float)
    from ..scene.record import object_from_record

    step = step or (lambda text: None)
    obj = object_from_record(session.get("object", {}), session.get("data"))
    step("the reachable part: every candidate wrapped on the true object")
    truth = GroundTruth.of(obj, spec, samples, region=region,
                           made=_recorded_wraps(run_dir, session))
    iso = Isosurface(vertices, faces, std, np.zeros((2, 2, 2)), region, 0.0, np.zeros(3))
    iterations = session.get("iterations") or [{"iteration": 0}]
    step("Chamfer, F-scores, IoU")
    scores = {**surface_scores(iso, truth), "iou": iou(iso, truth)}
    step("Table 2: the wraps made again on the estimate")
    result = {"run": str(run_dir), "object": truth.obj.name,
              "wraps": int(iterations[-1]["iteration"]), **scores,
              "wrap_distance": wrap_distance(iso, truth)}
    (run_dir / "metrics.json").write_text(json.dumps(result, indent=1))
    return result


def _recorded_wraps(run_dir, session):
    """The wraps the simulated robot made in a run (``wraps.json``'s, or the data an estimate
    read), if they are of the session's robot; () if not, or unreadable."""
    import json
    from pathlib import Path

    path = run_dir / "wraps.json" if (run_dir / "wraps.json").is_file() else \
        Path(session.get("data") or run_dir / "wraps.json")
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError):
        return ()
    same = isinstance(document, dict) and document.get("robot") == session.get("robot")
    return document.get("wraps", ()) if same and not document.get("turntable") else ()


def evaluate_probe(truth, seed=0, grid_step=None, samples=None, quick=False, max_probes=None):
    """The point-probe baseline on the same object, GPIS and metrics (no Table 2).

    Motions are probes; the curve has a row at every isosurface snapshot (every
    ``refit_every`` probes).
    """
    from .baselines.probe import ProbeSettings, run_probe_session

    kwargs = {} if grid_step is None else {"grid_step": grid_step}
    settings = ProbeSettings(max_probes=max_probes or (48 if quick else 120), **kwargs)
    start = time.perf_counter()
    result = run_probe_session(truth.obj.distance, settings, seed=seed)
    by_probe = {r.index: r for r in result.records}
    curve = []
    for snap in result.surfaces:
        record = by_probe.get(snap.probes) or result.records[min(snap.probes, len(by_probe)) - 1]
        row = {"motions": snap.probes, "points": record.n_points,
               "iou": iou(snap.isosurface, truth)}
        row.update(surface_scores(snap.isosurface, truth, samples, seed))
        curve.append(row)
    final = result.isosurface
    marks = [] if final is None else [{"wraps": len(result.records), "iou": curve[-1]["iou"],
                                       "f5": curve[-1]["f5"], "wrap_distance": None,
                                       "checkpoint": len(result.records)}]
    n_contacts = result.records[-1].n_contacts if result.records else 0
    return RunScore(truth.obj.name, "probe", seed, False, (0.0, 0.0), len(result.records),
                    "max probes", n_contacts, 0,
                    float(np.median([r.time_s for r in result.records]) * 1e3), curve, marks,
                    time.perf_counter() - start)
