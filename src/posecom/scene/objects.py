"""Scene objects: the paper's six built-in shapes (Fig. 9) and user meshes, placed on the table.

Every object is a :class:`SceneObject` whose ``mesh`` is in the world frame (robot base at the
origin, z up, table plane z = 0, metres). The built-ins are made in code (the bunny comes from the
``pybullet`` wheel) and sized for the simulated robot: footprint within x, y in [0.02, 0.08],
height at most 0.075, standing on the table (min z = 0) centred at (0.05, 0.05).
``load_mesh`` reads any file trimesh reads, can apply the same fit, and by default stands the mesh
on the table clear of the base axis (``place_on_table``); ``check_placement`` tells whether the
robot can work on an object, and ``export_object`` writes the placed mesh.
"""

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh
from scipy.interpolate import PchipInterpolator

from posecom.budget import check_mesh_faces, file_face_count
from posecom.errors import ConfigError, MeshError, MissingDependencyError
from posecom.io.files import write_atomic
from posecom.region import DEFAULT_REGION, check_region
from posecom.scene.geometry import SurfaceDistance, profile_arc, profile_line, revolve
from posecom.scene.meshcheck import check_solid
from posecom.wrapping.planes import AXIS_CLEARANCE

__all__ = ["BUILTIN_OBJECTS", "DEFAULT_OBJECT", "ObjectInfo", "SceneObject", "builtin_object",
           "export_object", "fit_limits", "list_objects", "load_mesh", "place_on_table"]

#: The built-in objects, in the order of the paper's Fig. 9.
BUILTIN_OBJECTS = ("bottle", "apple", "sphere", "bunny", "pentagon", "vase")
DEFAULT_OBJECT = "apple"
#: Margin (m) kept between an object's footprint and the sides of the query region.
FOOTPRINT_MARGIN = 0.02
#: Headroom (m) kept between an object's top and the top of the query region.
TOP_MARGIN = 0.005
_BUNNY_HINT = 'pip install "posecom[bunny]"'
_CENTRE_XY = (0.05, 0.05)


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A mesh placed in the world frame, with where it came from.

    Frozen (fields cannot be rebound); ``eq=False`` gives identity comparison and hashing, since
    meshes and arrays have no useful ``==``. The ``distance`` engine is built on first use and
    cached (``cached_property`` writes the instance ``__dict__``, which a frozen dataclass
    allows). Do not modify ``mesh`` in place: the cached engine would go stale.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"apple"`` or the file stem.
    source : str
        ``"builtin:<name>"`` or the path of the file read.
    mesh : trimesh.Trimesh
        The triangle mesh in the world frame (m).
    transform : ndarray, shape (4, 4)
        Homogeneous map (scale included) from the source mesh's coordinates to the world.
    description : str
        One line for listings.
    """

    name: str
    source: str
    mesh: trimesh.Trimesh
    transform: np.ndarray
    description: str = ""

    def __post_init__(self):
        t = np.array(self.transform, dtype=np.float64)
        if t.shape != (4, 4):
            raise ValueError(f"Expected transform of shape (4, 4), got {t.shape}")
        t.setflags(write=False)
        object.__setattr__(self, "transform", t)

    @property
    def vertices(self):
        """ndarray, shape (V, 3): world-frame vertices."""
        return self.mesh.vertices.view(np.ndarray)

    @property
    def faces(self):
        """ndarray of int64, shape (F, 3): triangle vertex indices."""
        return self.mesh.faces.view(np.ndarray)

    @property
    def bounds(self):
        """ndarray, shape (2, 3): rows min and max of the vertices."""
        return np.array(self.mesh.bounds, dtype=np.float64)

    @property
    def extents(self):
        """ndarray, shape (3,): size along x, y, z (m)."""
        b = self.bounds
        return b[1] - b[0]

    @cached_property
    def distance(self):
        """SurfaceDistance: the closest-point engine for this mesh (built once, cached)."""
        return SurfaceDistance(self.vertices, self.faces)


class ObjectInfo(NamedTuple):
    """One row of :func:`list_objects`; ``extents`` and ``n_faces`` are None if unavailable."""

    name: str
    description: str
    extents: np.ndarray | None
    n_faces: int | None


# --------------------------------------------------------------------------- shape helpers
def _bottle():
    shoulder_t = np.linspace(0.0, 1.0, 15)[1:]
    prof = np.concatenate([
        profile_line(0.0, 0.022, 0.0, 6),
        profile_arc(0.022, 0.003, 0.003, -np.pi / 2, 0.0, 4)[1:],
        np.column_stack([np.full(14, 0.025), np.linspace(0.003, 0.040, 15)[1:]]),
        np.column_stack([0.0175 + 0.0075 * np.cos(np.pi * shoulder_t),
                         0.040 + 0.018 * shoulder_t]),
        np.column_stack([np.full(7, 0.010), np.linspace(0.058, 0.0735, 8)[1:]]),
        profile_arc(0.0085, 0.0735, 0.0015, 0.0, np.pi / 2, 3)[1:],
        profile_line(0.0085, 0.0, 0.075, 4)[1:],
    ])
    return revolve(prof, 64), ("bottle: round body r 0.025 m, smooth shoulder, neck r 0.010 m, "
                               "capped (watertight)")


def _apple_body_profile(n=70):
    """(r, z) of the apple body from the bottom axis to the top axis, dimples at both poles."""
    u = np.linspace(0.0, np.pi, n)
    r = np.sin(u) * (1.0 - 0.12 * np.cos(u))
    r = 0.03 * r / r.max()
    z = 0.0305 * (1.0 - np.cos(u))
    top = u > np.pi / 2
    z = z - np.where(top, 0.009 * np.exp(-(r / 0.009) ** 2), -0.005 * np.exp(-(r / 0.008) ** 2))
    return np.column_stack([r, z - z.min()]), top


def _apple(stalk_radius=0.0025, stalk_length=0.015, tilt_deg=15.0):
    body, top = _apple_body_profile()
    # Cut the top dimple at the stalk radius and run the profile up the stalk: one closed
    # surface, i.e. an exact union of body and stalk (no boolean engine needed).
    keep = ~top | (body[:, 0] > stalk_radius)
    branch = body[top]
    z_join = float(np.interp(stalk_radius, branch[::-1, 0], branch[::-1, 1]))
    heights = z_join + stalk_length * np.linspace(0.0, 1.0, 11)
    prof = np.concatenate([body[keep],
                           np.column_stack([np.full(11, stalk_radius), heights]),
                           [[0.5 * stalk_radius, heights[-1]], [0.0, heights[-1]]]])
    v, f = revolve(prof, 64)
    # Tilt the stalk about the centre of its base, bending progressively over its first 5 mm.
    sel = (np.hypot(v[:, 0], v[:, 1]) <= stalk_radius + 1e-12) & (v[:, 2] >= z_join - 1e-12)
    h = v[sel, 2] - z_join
    ang = np.radians(tilt_deg) * np.clip(h / 0.005, 0.0, 1.0)
    x = v[sel, 0]
    v[sel, 0] = x * np.cos(ang) + h * np.sin(ang)
    v[sel, 2] = z_join - x * np.sin(ang) + h * np.cos(ang)
    return (v, f), ("apple: dimpled body r 0.030 m with a tilted stalk r 0.0025 m, one closed "
                    "surface (exact union, watertight)")


def _sphere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    low = m.vertices[np.argmin(m.vertices[:, 2])] / 0.03  # a vertex to the south pole
    v = m.vertices @ trimesh.geometry.align_vectors(low, [0.0, 0.0, -1.0])[:3, :3].T
    return (v + [0.0, 0.0, 0.03], m.faces), "sphere: icosphere r 0.030 m (watertight)"


def _pentagon():
    prof = [[0.0, 0.0], [0.03, 0.0], [0.03, 0.06], [0.0, 0.06]]
    v, f = revolve(prof, 5, theta0=np.pi / 2)  # a vertex toward +y
    m = trimesh.Trimesh(v, f, process=False).subdivide(iterations=4)
    return (m.vertices, m.faces), "pentagon: prism, circumradius 0.030 m, height 0.060 m " \
        "(watertight)"


def _vase(thickness=0.003, floor=0.008, top=0.07):
    knots_z = [0.0, 0.012, 0.027, 0.042, 0.058, 0.064, 0.07]
    knots_r = [0.022, 0.0275, 0.0295, 0.0265, 0.0205, 0.0200, 0.0210]
    outer = PchipInterpolator(knots_z, knots_r)
    slope = outer.derivative()

    def inner(z):  # horizontal offset that gives a wall of ~constant normal thickness
        return outer(z) - thickness * np.sqrt(1.0 + slope(z) ** 2)

    z_out = np.linspace(0.0, top, 32)
    z_in = np.linspace(top, floor, 28)
    r_floor = float(inner(floor))
    prof = np.concatenate([
        profile_line(0.0, float(outer(0.0)), 0.0, 8)[:-1],
        np.column_stack([outer(z_out), z_out]),
        np.column_stack([inner(z_in), z_in]),
        profile_line(r_floor, 0.0, floor, 7)[1:],
    ])
    return revolve(prof, 64), ("vase: hollow, open top (inner r 0.018 m), wall 0.003 m, cavity "
                               "from z 0.008 m (watertight shell)")


def _bunny():
    try:
        import pybullet_data
    except ImportError as exc:
        raise MissingDependencyError(
            f"the bunny needs pybullet's data files: {_BUNNY_HINT}") from exc
    path = Path(pybullet_data.getDataPath()) / "bunny.obj"
    obj = load_mesh(path, y_up=True, fit_region=True, recentre=True, name="bunny")
    return dataclasses.replace(
        obj, source="builtin:bunny",
        description="bunny: pybullet_data/bunny.obj (low-poly, watertight), y-up turned z-up")


_BUILDERS = {"bottle": _bottle, "apple": _apple, "sphere": _sphere, "pentagon": _pentagon,
             "vase": _vase}


def builtin_object(name=DEFAULT_OBJECT):
    """One of the paper's objects, placed on the table centred at (0.05, 0.05).

    ``transform`` of the result maps the shape's own frame (axis through the origin, base on
    z = 0; for the bunny, the coordinates of ``bunny.obj``) to the world. Raises ConfigError for
    a name not in :data:`BUILTIN_OBJECTS`, MissingDependencyError for the bunny without pybullet.
    """
    if name not in BUILTIN_OBJECTS:
        raise ConfigError(f"unknown object {name!r}; choose one of {', '.join(BUILTIN_OBJECTS)} "
                          f"or load a mesh file")
    if name == "bunny":
        return _bunny()
    (v, f), description = _BUILDERS[name]()
    v = np.array(v, dtype=np.float64)
    v[:, 2] -= v[:, 2].min()  # stand exactly on the table
    transform = np.eye(4)
    transform[:2, 3] = _CENTRE_XY
    mesh = trimesh.Trimesh(v + transform[:3, 3], np.asarray(f, dtype=np.int64), process=False)
    return SceneObject(name, f"builtin:{name}", mesh, transform, description)


def list_objects():
    """Rows describing the built-in objects, in :data:`BUILTIN_OBJECTS` order.

    Returns
    -------
    list of ObjectInfo
        (name, description, extents (3,) in m, number of faces). Without pybullet the bunny row
        has ``extents`` and ``n_faces`` None and a description saying what to install.
    """
    rows = []
    for name in BUILTIN_OBJECTS:
        try:
            obj = builtin_object(name)
        except MissingDependencyError:
            rows.append(ObjectInfo(name, f"bunny: not available, needs {_BUNNY_HINT}", None, None))
            continue
        rows.append(ObjectInfo(name, obj.description, obj.extents, len(obj.faces)))
    return rows


# --------------------------------------------------------------------------- user meshes
def fit_limits(region=DEFAULT_REGION):
    """The footprint box and height limit that built-ins and fitted meshes respect.

    Returns ``lo, hi`` (2,), the footprint corners in x, y (the (3, 2) ``region`` shrunk by
    :data:`FOOTPRINT_MARGIN` on each side), and ``max_height``, the region's height less
    :data:`TOP_MARGIN`; for the default region [0.02, 0.08]^2 and 0.075 m.
    """
    region = check_region(region)
    lo, hi = region[:2, 0] + FOOTPRINT_MARGIN, region[:2, 1] - FOOTPRINT_MARGIN
    max_height = region[2, 1] - region[2, 0] - TOP_MARGIN
    if np.any(hi <= lo) or max_height <= 0:
        raise ConfigError(f"region {region.tolist()} is too small to hold an object; enlarge it")
    return lo, hi, float(max_height)


def _read(path):
    """Vertices and faces of any file trimesh reads; scenes are concatenated."""
    if not path.is_file():
        raise MeshError(f"mesh file not found: {path}; check the path")
    if path.stat().st_size == 0:
        raise MeshError(f"mesh file {path} is empty (0 bytes); export the mesh again")
    declared = file_face_count(path)  # from the header or a scan: before trimesh parses it
    if declared is not None:
        check_mesh_faces(declared, path)
    try:
        loaded = trimesh.load(path, process=False)
    except Exception as exc:  # trimesh raises many kinds; all mean "cannot read"
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise MeshError(f"cannot read mesh file {path} ({reason}); use a file trimesh reads, "
                        f"e.g. .stl, .obj, .ply, .off, .glb") from exc
    parts = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    meshes = [p for p in parts if isinstance(p, trimesh.Trimesh) and len(p.faces)]
    if not meshes:
        if any(len(getattr(p, "vertices", ())) for p in parts):
            raise MeshError(f"mesh file {path} has no faces (a point cloud or lines); "
                            f"export a triangle mesh")
        raise MeshError(f"mesh file {path} has no vertices (empty or not a mesh); export the "
                        f"mesh again")
    check_mesh_faces(sum(len(m.faces) for m in meshes), path)  # other formats, split polygons
    v = np.concatenate([np.asarray(m.vertices, dtype=np.float64) for m in meshes])
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    f = np.concatenate([np.asarray(m.faces, dtype=np.int64) + o
                        for m, o in zip(meshes, offsets, strict=True)])
    return v, f


def _clean(v, f, path):
    """Check finiteness and extent, merge duplicates, drop unreferenced/degenerate elements."""
    if not np.all(np.isfinite(v)):
        raise MeshError(f"mesh file {path} has NaN or infinite vertices; repair or re-export it")
    mesh = trimesh.Trimesh(v, f, process=True, validate=False)
    mesh.update_faces(mesh.unique_faces())
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    extents = np.ptp(mesh.vertices, axis=0) if len(mesh.faces) else np.zeros(3)
    if np.any(extents <= 0.0):
        axes = "".join("xyz"[i] for i in np.flatnonzero(extents <= 0.0))
        raise MeshError(f"mesh file {path} is degenerate (zero extent along {axes}: flat, or "
                        f"zero-area triangles only); it must be a 3-D surface")
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def _apply(transform, v):
    return v @ transform[:3, :3].T + transform[:3, 3]


def place_on_table(vertices):
    """The translation that stands a mesh on the table, clear of the base axis.

    The footprint (bounding box in x, y) is centred at
    ``(max(0.05, hx + AXIS_CLEARANCE), max(0.05, hy + AXIS_CLEARANCE))`` and min z goes to 0,
    where hx, hy are the footprint half-extents and :data:`AXIS_CLEARANCE` is 0.02 m. Objects
    up to 3 cm in half-width (the built-ins) land at (0.05, 0.05); wider ones move out so their
    footprint keeps 2 cm from the base axis (x axis) and from the y axis.

    Parameters
    ----------
    vertices : array-like, shape (V, 3)
        Mesh vertices (m), in the frame the translation applies to.

    Returns
    -------
    ndarray, shape (4, 4)
        Homogeneous translation.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise ValueError(f"Expected vertices of shape (V, 3) with V >= 1, got {v.shape}")
    vmin, vmax = v.min(axis=0), v.max(axis=0)
    half = (vmax[:2] - vmin[:2]) / 2
    centre = np.maximum(_CENTRE_XY, half + AXIS_CLEARANCE)
    T = np.eye(4)
    T[:2, 3] = centre - (vmin[:2] + vmax[:2]) / 2
    T[2, 3] = -vmin[2]
    return T


def load_mesh(path, *, scale=1.0, fit_region=False, recentre=True, y_up=False,
              region=DEFAULT_REGION, name=None):
    """Read a mesh file (metres) and place it in the world frame.

    The steps, in order: ``y_up`` (+90 deg about x, so +y becomes +z), ``scale`` (about the
    origin), ``fit_region`` (the largest uniform scale, up or down, about the centre of the
    bounding box's bottom, that makes the footprint fit the box of :func:`fit_limits` and the
    height at most its limit; with ``recentre`` it then lies inside that box for any region that
    starts at 0 in x and y and is at least 0.1 m wide there, e.g. the default), ``recentre``
    (on by default: the translation of :func:`place_on_table`, min z to the table z = 0 and
    the footprint centre at (0.05, 0.05) m, farther out for footprints wider than 6 cm so they
    keep 2 cm from the base axis; pass ``recentre=False`` to keep the file's coordinates).
    Duplicate vertices and faces, degenerate and unreferenced elements are removed silently;
    open (non-watertight) meshes are fine.

    Parameters
    ----------
    path : str or Path
        Any format trimesh reads; a scene of several meshes is concatenated into one.
    scale : float
        Factor applied to the coordinates (e.g. 0.001 for a file in millimetres).
    fit_region, recentre, y_up : bool
        See above; ``recentre`` defaults to True.
    region : array-like, shape (3, 2)
        Query region (m) for ``fit_region``.
    name : str, optional
        Object name; defaults to the file stem.

    Returns
    -------
    SceneObject
        ``source`` is the path; ``transform`` (4, 4) maps the cleaned file vertices to the world.

    Raises
    ------
    MeshError
        File missing or unreadable, empty, without faces, with NaN/inf vertices or degenerate.
    ConfigError
        If ``scale`` is not a positive finite number.
    ResourceError
        More faces than :func:`posecom.budget.max_mesh_faces` (1,000,000 unless
        ``POSECOM_MAX_FACES``): for PLY, OFF, STL and OBJ known from the file before it is parsed,
        for other formats right after reading, before any work on the mesh.
    """
    path = Path(path)
    try:
        ok = math.isfinite(float(scale)) and float(scale) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(f"scale must be a positive number, got {scale!r}")
    scale = float(scale)
    v0, f = check_solid(*_clean(*_read(path), path), path)  # flat: refused; inside out: fixed
    T = np.eye(4)
    if y_up:
        T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    T = np.diag([scale, scale, scale, 1.0]) @ T
    if fit_region:
        lo, hi, max_height = fit_limits(region)
        v = _apply(T, v0)
        vmin, vmax = v.min(axis=0), v.max(axis=0)
        ext = vmax - vmin
        s = min(*((hi - lo) / ext[:2]), max_height / ext[2])
        c = np.array([(vmin[0] + vmax[0]) / 2, (vmin[1] + vmax[1]) / 2, vmin[2]])
        S = np.diag([s, s, s, 1.0])
        S[:3, 3] = c - s * c
        T = S @ T
    if recentre:
        T = place_on_table(_apply(T, v0)) @ T
    world = _apply(T, v0)
    if recentre:  # make min z exactly 0, keeping the transform consistent
        zmin = world[:, 2].min()
        world[:, 2] -= zmin
        T[2, 3] -= zmin
    mesh = trimesh.Trimesh(world, f, process=False)
    stem = name or path.stem
    # The absolute path: the run's record must find its truth from any working folder.
    return SceneObject(stem, str(path.resolve()), mesh, T,
                       f"{stem}: {len(f)} faces from {path.name}"
                       + ("" if mesh.is_watertight else " (an open surface: touched as it "
                                                         "is; its inside, for the IoU, by "
                                                         "winding number)"))


#: Extensions :func:`export_object` writes (trimesh's exporters that need no extra package and
#: write one file; .xyz, .dae, .3mf and .gltf do not).
EXPORT_FORMATS = (".stl", ".obj", ".ply", ".off", ".glb")


def export_object(obj, path):
    """Write the placed (world-frame) mesh in the format of its extension (:data:`EXPORT_FORMATS`).

    OBJ is written with 15 decimals (float64 survives); trimesh's binary PLY and STL store
    float32 (about 1e-8 m at these sizes). The extension is checked and the mesh encoded before
    anything is written, then the file is written beside ``path`` and renamed into place: a
    failure leaves no file, and an existing ``path`` as it was.

    Raises
    ------
    MeshError
        If the extension is not one of :data:`EXPORT_FORMATS` or the file cannot be written.
    """
    path = Path(path)
    formats = ", ".join(EXPORT_FORMATS)
    if path.suffix.lower() not in EXPORT_FORMATS:
        what = (f"{path.suffix} is not a mesh format posecom writes" if path.suffix
                else "no extension")
        raise MeshError(f"cannot write {path} ({what}); name the file with one of {formats}")
    file_type = path.suffix.lstrip(".").lower()
    options = {"digits": 15} if file_type == "obj" else {}  # OBJ is text: keep float64 digits
    data = obj.mesh.export(file_type=file_type, **options)
    try:
        write_atomic(path, data.encode() if isinstance(data, str) else data)
    except OSError as exc:
        raise MeshError(f"cannot write {path} ({exc.strerror or exc}); choose a writable "
                        f"folder that exists") from exc
