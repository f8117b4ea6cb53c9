"""What a run folder holds, read back for its report: iterations, meshes, points, the arm.

The report never re-fits: each iteration's estimate is the decimated mesh the session wrote
(``iterations/mesh_NN.npz``, :func:`write_iteration_mesh`), or, for folders written before
those existed, ``iterations/estimate_NN.ply`` (``--save-iterations``) and ``estimate.ply``
for the last one. Lengths are metres in the world frame.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..errors import DataError
from .decimate import decimate_mesh, evenly

#: Faces of each iteration's estimate in the report (a 4 mm grid rarely makes more: a
#: 12-wrap session of 4000-face meshes is about 1.5 MB of the page).
MESH_FACES = 4000
#: Faces of the true mesh overlay.
TRUTH_FACES = 6000
#: Arm configurations drawn per wrap (evenly along the trajectory, first and last kept).
ARM_FRAMES = 16
#: Backbone points per drawn configuration.
ARM_SAMPLES = 40
#: Surface samples of the report's quick metrics (``posecom evaluate`` takes 20 000 and
#: scores the reachable part and Table 2 too).
METRIC_SAMPLES = 5000
#: Training-point kinds, in drawing order.
POINT_KINDS = ("contact", "arm", "above", "below", "region", "free")


@dataclasses.dataclass
class RunData:
    """One run folder, ready to draw.

    Attributes
    ----------
    run_dir : Path
    session : dict
        ``session.json``.
    points : dict
        Kind -> (X (m, 3), wrap index (m,)); region points have wrap -1.
    meshes : list
        Per iteration: (vertices, faces, std) or None when no mesh was recorded.
    arms : list
        Per iteration: a list of backbone polylines (k, 3), one per drawn configuration.
    planes : list
        Per iteration: the wrap plane, (point, unit normal).
    truth : tuple or None
        (vertices, faces) of the true object (simulation only).
    metrics : dict or None
        ``metrics.json`` (``posecom evaluate``) when present, else :func:`quick_metrics`
        when the true object is known.
    notes : list of str
        What was decimated or left out, for the page.
    """

    run_dir: Path
    session: dict
    points: dict
    meshes: list
    arms: list
    planes: list
    truth: tuple | None
    metrics: dict | None
    notes: list


def write_iteration_mesh(isosurface, path, max_faces=MESH_FACES, model=None):
    """Write an iteration's estimate for the report: decimated, std per vertex (npz).

    The std is the isosurface's (averaged over merged vertices) when it has one
    (:meth:`Isosurface.with_std`), else ``model``'s at the decimated vertices: the (v x m)
    solve then runs on at most the budget's vertices, not on the full surface's.
    """
    if isosurface.has_std or model is None:
        v, f, std = decimate_mesh(isosurface.vertices, isosurface.faces, isosurface.std,
                                  max_faces)
    else:
        from posecom.gpis.surface import vertex_std

        v, f, _ = decimate_mesh(isosurface.vertices, isosurface.faces, None, max_faces)
        std = vertex_std(model, v)
    np.savez_compressed(Path(path), vertices=v.astype(np.float32), faces=f.astype(np.int32),
                        std=std.astype(np.float32), faces_full=len(isosurface.faces))


def read_iteration_mesh(path):
    """(vertices, faces, std, faces before decimation) of :func:`write_iteration_mesh`."""
    with np.load(Path(path)) as d:
        return (d["vertices"].astype(np.float64), d["faces"].astype(np.int64),
                d["std"].astype(np.float64), int(d["faces_full"]))


def plane_polygon(point, normal, region):
    """The polygon where a plane cuts the region box (k, 3), ordered around it; None if none."""
    point, normal = np.asarray(point, float), np.asarray(normal, float)
    region = np.asarray(region, float)
    corners = np.array([[region[0, i], region[1, j], region[2, k]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    side = (corners - point) @ normal
    on = np.abs(side) <= 1e-12 * max(1.0, float(np.max(np.abs(corners))))
    side[on] = 0.0
    hits = list(corners[on])
    for a in range(8):
        for b in range(a + 1, 8):
            if bin(a ^ b).count("1") == 1 and side[a] * side[b] < 0:
                t = side[a] / (side[a] - side[b])
                hits.append(corners[a] + t * (corners[b] - corners[a]))
    if len(hits) < 3:
        return None
    hits = np.array(hits)
    centre = hits.mean(axis=0)
    u = hits[0] - centre
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    order = np.argsort(np.arctan2((hits - centre) @ w, (hits - centre) @ u))
    return hits[order]


def arm_polylines(trajectory, spec, frames=ARM_FRAMES, samples=ARM_SAMPLES, turn=None):
    """Backbone polylines of a wrap's trajectory (configs of [s, kappa, phi] rows).

    ``turn`` is a turntable wrap's ``plane.turn`` (docs/wraps-json.md): the robot made the wrap
    with the table at that angle, so its arm is drawn turned back into the object frame.
    """
    from ..robot.kinematics import backbone

    base = spec.base
    if turn:
        from ..simulator.turntable import turn_matrix

        base = turn_matrix(-float(turn["angle"]), turn["axis"]) @ base
    out = []
    for i in evenly(len(trajectory), frames):
        config = np.asarray(trajectory[i], dtype=np.float64)
        sigma = np.linspace(0.0, config[:, 0].sum(), samples)
        out.append(backbone(config, sigma, base)[0])
    return out


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _iteration_mesh(run_dir, number, last):
    """(vertices, faces, std, note) of iteration ``number``; None when none was recorded."""
    from .estimate import read_estimate_ply

    folder = run_dir / "iterations"
    if (folder / f"mesh_{number:02d}.npz").is_file():
        v, f, std, full = read_iteration_mesh(folder / f"mesh_{number:02d}.npz")
        return v, f, std, full > len(f)
    for path in (folder / f"estimate_{number:02d}.ply", run_dir / "estimate.ply" if last
                 else None):
        if path is not None and path.is_file():
            v, f, std = read_estimate_ply(path)
            decimated = decimate_mesh(v, f, std, MESH_FACES)
            return (*decimated, len(decimated[1]) < len(f))
    return None


def _wraps_of(run_dir, session):
    """The wrap records (trajectories) of the run: its wraps.json, or the data it read."""
    for path in (run_dir / "wraps.json", session.get("data")):
        if path and Path(path).is_file():
            document = _read_json(path)
            if isinstance(document, dict) and isinstance(document.get("wraps"), list):
                return document["wraps"]
    return []


def _truth(session):
    """(the true object's trimesh or None, the mesh file the run names and that is gone or "").

    Only a simulated run has a truth: a built-in object or a mesh file (recorded data, a
    ``.json`` source, has none, and says nothing is missing)."""
    from ..scene.objects import BUILTIN_OBJECTS
    from ..scene.record import object_from_record

    record = session.get("object") or {}
    source = str(record.get("source", ""))
    builtin = source.startswith("builtin:") and source.split(":", 1)[1] in BUILTIN_OBJECTS
    if not (builtin or (source and Path(source).is_file())):
        mesh_file = (source and not source.startswith(("builtin:", "testset:"))
                     and Path(source).suffix.lower() != ".json")
        return None, source if mesh_file else ""
    try:
        return object_from_record(record).mesh, ""
    except Exception:  # noqa: BLE001 - a missing optional mesh only drops the overlay
        return None, ""


def quick_metrics(run_dir, mesh, count=METRIC_SAMPLES):
    """Chamfer (mm) and F-scores of the final estimate (``estimate.ply``) against the true
    mesh, from ``count`` samples per surface; None without an estimate."""
    from ..evaluation import metrics
    from .estimate import read_estimate_ply

    path = Path(run_dir) / "estimate.ply"
    if not path.is_file():
        return None
    v, f, _ = read_estimate_ply(path)
    d_est, d_gt = metrics.surface_distances(v, f, mesh.vertices, mesh.faces, count)
    chamfer, fs = metrics.scores_from_distances(d_est, d_gt)
    out = {"chamfer_mm": 1e3 * chamfer, "samples": count}
    out.update({f"f{1e3 * t:.0f}": float(x) for t, x in zip(fs.thresholds, fs.f, strict=True)})
    return out


def _points(run_dir):
    path = run_dir / "points.npz"
    if not path.is_file():
        return {}
    with np.load(path) as d:
        X, kind, wrap = d["X"], d["kind"].astype(str), d["wrap"]
    return {k: (X[kind == k], wrap[kind == k]) for k in POINT_KINDS if np.any(kind == k)}


def _arms(session, wraps):
    """Per iteration, the polylines of the wrap it made (by order of conduct)."""
    from ..robot.spec import get_preset, spec_from_dict

    try:
        spec = spec_from_dict(session["robot"]) if session.get("robot") else get_preset(
            "default")
    except Exception:  # noqa: BLE001 - an unreadable robot only drops the arm
        return [[] for _ in session.get("iterations", [])]
    arms = []
    for it in session.get("iterations", []):
        i = it["iteration"] - 1
        trajectory = wraps[i].get("trajectory") if i < len(wraps) else None
        turn = wraps[i].get("plane", {}).get("turn") if trajectory else None
        arms.append(arm_polylines(trajectory, spec, turn=turn) if trajectory else [])
    return arms


def load_run(run_dir, step=None):
    """Read a run folder for its report.

    Parameters
    ----------
    run_dir : str or Path
        A ``posecom run`` or ``posecom estimate`` output folder.
    step : callable, optional
        ``step(text)`` before each slow part (progress display).

    Returns
    -------
    RunData

    Raises
    ------
    DataError
        If the folder has no readable ``session.json``.
    """
    step = step or (lambda text: None)
    run_dir = Path(run_dir)
    session = _read_json(run_dir / "session.json")
    if not isinstance(session, dict) or "iterations" not in session:
        raise DataError(f"{run_dir}: no readable session.json (not a posecom run folder)")
    iterations = session["iterations"]
    step("estimates")
    meshes, decimated = [], False
    for n, it in enumerate(iterations):
        found = _iteration_mesh(run_dir, it["iteration"], n == len(iterations) - 1)
        meshes.append(None if found is None else found[:3])
        decimated |= bool(found and found[3])
    step("arm trajectories")
    arms = _arms(session, _wraps_of(run_dir, session))
    planes = [(np.asarray(it["plane"].get("point", (0.0, 0.0, 0.0)), float),
               np.asarray(it["plane"]["normal"], float)) for it in iterations]
    step("true mesh")
    mesh, gone = _truth(session)
    truth = None
    if mesh is not None:
        truth = (*decimate_mesh(mesh.vertices, mesh.faces, None, TRUTH_FACES)[:2],
                 len(mesh.faces))
    scored = _read_json(run_dir / "metrics.json")
    if scored is None and mesh is not None:
        step("metrics")
        scored = quick_metrics(run_dir, mesh)
    notes = _notes(meshes, decimated, arms, truth)
    if gone:
        notes.append(f"the true object is not shown: its mesh file {gone} is not found")
    return RunData(run_dir, session, _points(run_dir), meshes, arms, planes,
                   None if truth is None else truth[:2], scored, notes)


def _notes(meshes, decimated, arms, truth):
    """What the page leaves out or simplifies, in words."""
    notes = []
    if decimated:
        notes.append(f"estimates decimated to at most {MESH_FACES} faces (vertex clustering, "
                     f"std averaged); estimate.ply holds the full final estimate")
    missing = sum(m is None for m in meshes)
    if missing:
        notes.append(f"{missing} iteration(s) without a recorded estimate (run written by an "
                     f"older posecom, or without --save-iterations)")
    if any(len(a) >= ARM_FRAMES for a in arms):
        notes.append(f"arm trajectories shown at {ARM_FRAMES} configurations per wrap")
    if truth is not None and truth[2] > len(truth[1]):
        notes.append(f"true mesh decimated from {truth[2]} to {len(truth[1])} faces")
    return notes
