"""The placed object a run recorded (``session.json``'s ``object``), rebuilt from its source.

Used where a finished or interrupted run is read back: its evaluation against the truth, its
report's true-mesh overlay and ``posecom run --resume``.
"""

from pathlib import Path

import numpy as np

from ..errors import DataError
from .objects import SceneObject, builtin_object, load_mesh


def object_from_record(record, data=None):
    """The placed object a run recorded (``session.json``'s ``object``): built-in or file.

    Raises DataError, saying there is no ground truth, for recorded data (``data``, the file
    a ``posecom estimate`` read, or a JSON source) and a mesh file that is gone.
    """
    source = record.get("source", "") if isinstance(record, dict) else ""
    if source.startswith("builtin:"):  # placed as recorded (a user may have moved it)
        return _placed(builtin_object(source.split(":", 1)[1]), record.get("transform"))
    if not source:
        raise DataError("the run does not record its object's source; cannot evaluate it")
    if Path(source).suffix.lower() == ".json" or source == data:
        raise DataError(f"no ground truth: the object is recorded data ({source}), not a "
                        f"simulated one; `posecom evaluate` scores a `posecom run` folder or "
                        f"a `posecom estimate` of simulated wraps (`posecom wrap`)")
    if not Path(source).is_file():
        where = ("" if Path(source).is_absolute() else
                 f" from {Path.cwd()} (a path relative to the folder the run was started in: "
                 f"run this from there)")
        raise DataError(f"the run's object, the mesh file {source}, is not found{where}; it "
                        f"is the run's ground truth (and, for --resume, the simulated object): "
                        f"put it back")
    loaded = load_mesh(source)
    return _placed(SceneObject(record.get("name", loaded.name), source, loaded.mesh,
                               loaded.transform, loaded.description),
                   record.get("transform", np.eye(4)))


def _placed(obj, transform):
    """``obj`` moved to ``transform`` (4x4, from its source mesh's coordinates to the world;
    None keeps it where it is)."""
    if transform is None:
        return obj
    try:
        transform = np.asarray(transform, float)
    except (TypeError, ValueError):
        transform = np.zeros(0)
    if transform.shape != (4, 4) or not np.all(np.isfinite(transform)):
        raise DataError(f"the run's object transform is not a finite 4x4 matrix: "
                        f"{transform.tolist()}")
    if np.array_equal(transform, obj.transform):
        return obj
    mesh = obj.mesh.copy()
    mesh.apply_transform(transform @ np.linalg.inv(obj.transform))
    return SceneObject(obj.name, obj.source, mesh, transform, obj.description)
