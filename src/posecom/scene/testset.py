"""The generality test set: objects nobody tuned the estimator on, chosen by fixed rules.

Two kinds of member, all :class:`~posecom.scene.objects.SceneObject` in the world frame (metres,
z up, table z = 0, robot base at the origin with its arm along +x):

- generated shapes with what real objects have (:data:`GENERATED`): a bottle with shoulder and
  neck, a can, a flat box, a hollow mug with a handle, a torus standing up, an L-shaped block, a
  curved capsule (banana), a cone, an ellipsoid and a hexagonal prism; all watertight;
- meshes of the ``pybullet`` wheel's ``pybullet_data``: :data:`N_RANDOM` of the
  ``random_urdfs/*/*.obj`` files drawn with ``np.random.default_rng(SEED)`` from the list sorted by
  path (the first :data:`N_RANDOM` of a seeded permutation that are not degenerate: fewer than
  :data:`MIN_FACES` faces or a zero extent), plus the duck and the teddy bear. Each is scaled
  uniformly so that its largest extent is a size drawn from :data:`SIZE_RANGE` by a generator
  seeded with :data:`SEED` and the member's name. The duck and teddy files are y-up and are
  turned z-up (+90 deg about x); the random meshes are used as their URDFs place them (rpy 0).

Every member is then scaled down if needed (never up) to fit :data:`WORKSPACE` with
:data:`WALL_CLEARANCE` from its walls and ceiling, and placed by :func:`_place`. No rule looks at
how well the estimator does on a member.
"""

import zlib
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh

from posecom.errors import ConfigError, MeshError, MissingDependencyError
from posecom.scene.geometry import profile_arc, profile_line, revolve, stitch_rings
from posecom.scene.objects import SceneObject
from posecom.wrapping.planes import AXIS_CLEARANCE

__all__ = ["GENERATED", "MAX_HELD_OUT_DRAW", "MIN_FACES", "N_RANDOM", "PYBULLET_NAMED", "SEED",
           "SIZE_RANGE", "WALL_CLEARANCE", "WORKSPACE", "check_members", "generality_set",
           "held_out_set", "testset_object"]

#: Seed of every random choice of the set (which random meshes, their sizes).
SEED = 2026
#: Number of meshes drawn from ``pybullet_data/random_urdfs``.
N_RANDOM = 12
#: Highest held-out draw (:func:`held_out_set`): 40 draws of 12, 480 of ~975 meshes outside it.
MAX_HELD_OUT_DRAW = 40
#: Range (m) of the largest extent a pybullet mesh is scaled to.
SIZE_RANGE = (0.06, 0.20)
#: A pybullet mesh with fewer faces than this (after cleaning) is skipped.
MIN_FACES = 20
#: The workspace box (m), rows (min, max) for x, y, z, that every member fits.
WORKSPACE = ((0.0, 0.2), (0.0, 0.2), (0.0, 0.3))
#: Clearance (m) kept from the workspace's walls and ceiling.
WALL_CLEARANCE = 0.005
#: Gap (m) kept between a footprint and the planes x = 0 and y = 0 (the base axis): the
#: default placement's (posecom.scene.objects.place_on_table).
BASE_GAP = AXIS_CLEARANCE
#: The generated members, in table order.
GENERATED = ("tall_bottle", "can", "flat_box", "mug", "ring_torus", "l_block", "banana", "cone",
             "ellipsoid", "hex_prism")
#: Named pybullet members: name -> file in ``pybullet_data`` (both y-up files).
PYBULLET_NAMED = {"pb_duck": "duck_vhacd.obj", "pb_teddy": "teddy2_VHACD_CHs.obj"}
_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_HINT = 'pip install "posecom[bunny]"'


# --------------------------------------------------------------------------- placement
def _place(vertices):
    """Stand vertices on the table beside the base: the placement rule of every member.

    Parameters
    ----------
    vertices : array-like, shape (V, 3)
        Vertex positions (m), any placement.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
        Translated so that min z = 0 and the footprint (x, y bounding box) centre is at
        (max(0.05, hx + 0.02), max(0.05, hy + 0.02)), hx, hy its half-extents: the footprint
        keeps 0.02 m from the planes x = 0 and y = 0.
    transform : ndarray, shape (4, 4)
        The translation applied.
    """
    from posecom.scene.objects import place_on_table  # the rule of user meshes, once

    v = np.asarray(vertices, dtype=np.float64)
    transform = place_on_table(v)
    out = v + transform[:3, 3]
    out[:, 2] -= out[:, 2].min()  # exactly on the table despite rounding
    return out, transform


def _fit_scale(extents):
    """Largest factor <= 1 that lets extents (3,) (m), placed by :func:`_place`, fit
    :data:`WORKSPACE` with :data:`WALL_CLEARANCE` from its walls and ceiling."""
    box = np.asarray(WORKSPACE, dtype=np.float64)
    limit = box[:, 1] - WALL_CLEARANCE - np.array([BASE_GAP, BASE_GAP, box[2, 0]])
    return float(min(1.0, *(limit / np.asarray(extents, dtype=np.float64))))


# --------------------------------------------------------------------------- mesh helpers
def _outward(v, f):
    """(v, f) with the faces reversed if the closed mesh's signed volume is negative."""
    f = np.asarray(f, dtype=np.int64)
    if trimesh.Trimesh(v, f, process=False).volume < 0:
        f = f[:, ::-1].copy()
    return np.asarray(v, dtype=np.float64), f


def _concat(*parts):
    """One (v, f) of several (v, f) components (kept separate: overlapping closed parts)."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    return (np.concatenate([v for v, _ in parts]),
            np.concatenate([f + o for (_, f), o in zip(parts, offsets, strict=True)]))


def _sweep(path, radii, binormal=(0.0, 1.0, 0.0), segments=24):
    """Closed tube of circles swept along a planar polyline.

    Parameters
    ----------
    path : array-like, shape (k, 3)
        Centre line (m), in a plane of normal ``binormal``.
    radii : array-like, shape (k,)
        Circle radius (m) at each path point; 0 gives a pole vertex (a rounded tip). An end of
        non-zero radius is closed by a flat cap (a pole at the end point).
    binormal : array-like, shape (3,)
        Unit normal of the path's plane.
    segments : int
        Vertices per circle.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int64, shape (F, 3)
        Outward oriented, watertight.
    """
    p, r = np.asarray(path, dtype=np.float64), np.asarray(radii, dtype=np.float64)
    b = np.asarray(binormal, dtype=np.float64)
    t = np.gradient(p, axis=0)
    n = np.cross(t / np.linalg.norm(t, axis=1, keepdims=True), b)
    for end in (0, -1):  # flat caps: a pole at the end point, before the first or after the last
        if r[end] > 0:
            k = 0 if end == 0 else len(p)
            p, r, n = np.insert(p, k, p[end], 0), np.insert(r, k, 0.0), np.insert(n, k, n[end], 0)
    a = 2.0 * np.pi * np.arange(segments) / segments
    verts, ids = [], []
    for pi, ri, ni in zip(p, r, n, strict=True):
        start = sum(len(x) for x in verts)
        ring = pi + ri * (np.cos(a)[:, None] * ni + np.sin(a)[:, None] * b)
        verts.append(ring[:1] if ri == 0 else ring)
        ids.append(np.full(segments, start) if ri == 0 else start + np.arange(segments))
    return _outward(np.concatenate(verts), stitch_rings(ids))


def _fine(mesh, max_edge=0.01):
    """(v, f) of a mesh subdivided until no edge is longer than ``max_edge`` (m)."""
    return trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge)


# --------------------------------------------------------------------------- generated shapes
def _tall_bottle():
    u = np.linspace(0.0, 1.0, 17)[1:]
    prof = np.concatenate([
        profile_line(0.0, 0.032, 0.0, 8),
        profile_arc(0.032, 0.003, 0.003, -np.pi / 2, 0.0, 4)[1:],
        np.column_stack([np.full(20, 0.035), np.linspace(0.003, 0.150, 21)[1:]]),
        np.column_stack([0.02425 + 0.01075 * np.cos(np.pi * u), 0.150 + 0.045 * u]),
        np.column_stack([np.full(6, 0.0135), np.linspace(0.195, 0.222, 7)[1:]]),
        [[0.0155, 0.2225], [0.0155, 0.2295], [0.0145, 0.230]],
        profile_line(0.0145, 0.0, 0.230, 5)[1:],
    ])
    return revolve(prof, 64), ("tall_bottle: body r 0.035 m to z 0.15 m, shoulder, neck "
                               "r 0.0135 m, lip; 0.23 m tall (revolved, watertight)")


def _can():
    prof = np.concatenate([
        profile_line(0.0, 0.048, 0.0, 10),
        profile_arc(0.048, 0.002, 0.002, -np.pi / 2, 0.0, 4)[1:],
        np.column_stack([np.full(15, 0.05), np.linspace(0.002, 0.118, 16)[1:]]),
        profile_arc(0.048, 0.118, 0.002, 0.0, np.pi / 2, 4)[1:],
        profile_line(0.048, 0.0, 0.12, 10)[1:],
    ])
    return revolve(prof, 96), "can: cylinder r 0.05 m, 0.12 m tall, 2 mm rounded rims (watertight)"


def _flat_box():
    box = trimesh.creation.box(extents=(0.15, 0.10, 0.04))
    return _fine(box), "flat_box: 0.15 x 0.10 x 0.04 m box (watertight)"


def _mug(radius=0.04, height=0.09, wall=0.005, floor=0.006, tube=0.005):
    inner = radius - wall
    prof = np.concatenate([
        profile_line(0.0, radius - 0.002, 0.0, 8),
        profile_arc(radius - 0.002, 0.002, 0.002, -np.pi / 2, 0.0, 4)[1:],
        np.column_stack([np.full(12, radius), np.linspace(0.002, height - wall / 2, 13)[1:]]),
        profile_arc(radius - wall / 2, height - wall / 2, wall / 2, 0.0, np.pi, 6)[1:],
        np.column_stack([np.full(12, inner), np.linspace(height - wall / 2, floor, 13)[1:]]),
        profile_line(inner, 0.0, floor, 7)[1:],
    ])
    body = _outward(*revolve(prof, 64))
    # Handle: a D-shaped tube in the xz plane, its flat-capped ends buried in the wall.
    zc, rh, cx, x_end = 0.045, 0.025, radius + 0.005, radius - 0.003
    phi = np.linspace(np.pi / 2, -np.pi / 2, 25)
    path = np.concatenate([
        np.column_stack([np.linspace(x_end, cx, 4)[:-1], np.zeros(3), np.full(3, zc + rh)]),
        np.column_stack([cx + rh * np.cos(phi), np.zeros(25), zc + rh * np.sin(phi)]),
        np.column_stack([np.linspace(cx, x_end, 4)[1:], np.zeros(3), np.full(3, zc - rh)]),
    ])
    handle = _sweep(path, np.full(len(path), tube))
    return _concat(body, handle), (
        "mug: hollow, r 0.04 m, 0.09 m tall, wall 5 mm, closed bottom; D handle (tube r 5 mm) "
        "as a second closed component overlapping the wall (no boolean union; watertight)")


def _ring_torus():
    m = trimesh.creation.torus(major_radius=0.04, minor_radius=0.015, major_sections=96,
                               minor_sections=32)
    v = m.vertices @ _Y_UP.T  # axis z -> -y: standing up, axis horizontal along y
    return _outward(v, m.faces), ("ring_torus: major r 0.04 m, minor r 0.015 m, standing, axis "
                                  "along y (watertight)")


def _l_block():
    uv = np.array([[0.0, 0.0], [0.12, 0.0], [0.12, 0.04], [0.04, 0.04], [0.04, 0.14],
                   [0.0, 0.14]])
    tri = np.array([[3, 4, 5], [3, 5, 0], [3, 0, 1], [3, 1, 2]])  # fan from the reflex corner
    m = trimesh.creation.extrude_triangulation(uv, tri, 0.05)
    v = m.vertices @ _Y_UP.T  # polygon plane (u, v) -> (x, z), extruded along -y
    return _fine(trimesh.Trimesh(*_outward(v, m.faces), process=False)), (
        "l_block: L prism in the xz plane (bar 0.12 x 0.04 m, post 0.04 x 0.14 m), 0.05 m deep "
        "(watertight)")


def _banana(bend=0.10, length=0.16, radius=0.018):
    cap = radius * (1.0 - np.cos(np.linspace(0.0, np.pi / 2, 9)))  # denser near the tips
    s = np.concatenate([cap, np.linspace(radius, length - radius, 30)[1:-1],
                        length - cap[::-1]])
    d = np.minimum(s, length - s)
    r = np.where(d < radius, np.sqrt(np.clip(radius ** 2 - (radius - d) ** 2, 0.0, None)), radius)
    phi = (s - length / 2) / bend
    path = np.column_stack([bend * np.sin(phi), np.zeros_like(phi), bend * (1 - np.cos(phi))])
    return _sweep(path, r, segments=32), (
        "banana: capsule r 0.018 m bent on an arc of r 0.10 m, 0.16 m along its axis, lying "
        "along x with the tips up (watertight)")


def _cone():
    prof = np.concatenate([profile_line(0.0, 0.05, 0.0, 10),
                           np.column_stack([np.linspace(0.05, 0.0, 21),
                                            np.linspace(0.0, 0.10, 21)])[1:]])
    return revolve(prof, 96), "cone: base r 0.05 m, 0.10 m tall (watertight)"


def _ellipsoid():
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    return (m.vertices * [0.04, 0.03, 0.025], m.faces), (
        "ellipsoid: semi-axes 0.04, 0.03, 0.025 m, lying (watertight)")


def _hex_prism():
    v, f = revolve([[0.0, 0.0], [0.04, 0.0], [0.04, 0.15], [0.0, 0.15]], 6, theta0=np.pi / 6)
    return _fine(trimesh.Trimesh(v, f, process=False)), (
        "hex_prism: hexagonal prism, circumradius 0.04 m, 0.15 m tall, standing (watertight)")


_BUILDERS = {"tall_bottle": _tall_bottle, "can": _can, "flat_box": _flat_box, "mug": _mug,
             "ring_torus": _ring_torus, "l_block": _l_block, "banana": _banana, "cone": _cone,
             "ellipsoid": _ellipsoid, "hex_prism": _hex_prism}


# --------------------------------------------------------------------------- pybullet meshes
def _data_dir():
    """Path of ``pybullet_data``; MissingDependencyError without the pybullet wheel."""
    try:
        import pybullet_data
    except ImportError as exc:
        raise MissingDependencyError(f"the pybullet members of the test set need pybullet's "
                                     f"data files: {_HINT}") from exc
    return Path(pybullet_data.getDataPath())


def _read(path):
    """Cleaned (v, f) of a mesh file: duplicates merged, degenerate faces dropped.

    Raises MeshError if it is degenerate by the set's rule: fewer than :data:`MIN_FACES` faces
    or a zero extent (below 1e-6 of the largest).
    """
    loaded = trimesh.load(path, force="mesh", process=False)
    mesh = trimesh.Trimesh(loaded.vertices, loaded.faces, process=True, validate=True)
    ext = mesh.extents if len(mesh.faces) else np.zeros(3)
    if len(mesh.faces) < MIN_FACES or ext.min() <= 1e-6 * max(ext.max(), 1e-300):
        raise MeshError(f"{path} is degenerate ({len(mesh.faces)} faces, extents {ext}); "
                        f"skipped by the test set's rule")
    return np.array(mesh.vertices, dtype=np.float64), np.array(mesh.faces, dtype=np.int64)


def _seeded_draw(files, rng, n, taken=()):
    """Paths of the first ``n`` non-degenerate ``files`` (by the set's rule) in the order of
    ``rng``'s permutation, leaving out those whose ``pb_rand_<stem>`` name is in ``taken``."""
    drawn = []
    for i in rng.permutation(len(files)):
        if len(drawn) == n:
            break
        if f"pb_rand_{files[i].stem}" in taken:  # a member, or in an earlier draw
            continue
        try:
            _read(files[i])
        except MeshError:
            continue
        drawn.append(files[i])
    return drawn


def _random_files():
    """The ``random_urdfs`` meshes of ``pybullet_data``, sorted by path."""
    root = _data_dir()
    return sorted((root / "random_urdfs").glob("*/*.obj"),
                  key=lambda p: p.relative_to(root).as_posix())


@lru_cache(maxsize=1)
def _pybullet_members():
    """Mapping name -> (path, y_up) of the pybullet members (the seeded draw, then named)."""
    root, draw = _data_dir(), _seeded_draw(_random_files(), np.random.default_rng(SEED), N_RANDOM)
    members = {f"pb_rand_{p.stem}": (p, False) for p in draw}
    for name, file in PYBULLET_NAMED.items():
        if (root / file).is_file():
            members[name] = (root / file, True)
    return members


def _random_path(name):
    """The ``random_urdfs`` file of a ``pb_rand_<stem>`` name (member or not), or None."""
    stem = name.removeprefix("pb_rand_")
    if stem == name or not stem.isalnum():
        return None
    path = _data_dir() / "random_urdfs" / stem / f"{stem}.obj"
    return path if path.is_file() else None


@lru_cache(maxsize=4)
def _held_out(last, n):
    """Draws 1 to ``last``: each the first ``n`` non-degenerate meshes of its permutation
    outside the set and outside every earlier draw (so that no two draws share a mesh)."""
    files, taken, draws = _random_files(), set(_pybullet_members()), []
    for draw in range(1, last + 1):
        names = tuple(f"pb_rand_{path.stem}" for path in
                      _seeded_draw(files, np.random.default_rng([SEED, draw]), n, taken))
        if len(names) < n:
            raise ConfigError(f"held-out draw {draw}: only {len(names)} random_urdfs meshes "
                              f"are left outside the set and earlier draws; ask for a lower one")
        taken.update(names)
        draws.append(names)
    return tuple(draws)


def _size(name):
    """The largest extent (m) a pybullet member is scaled to, seeded by SEED and its name."""
    rng = np.random.default_rng([SEED, zlib.crc32(name.encode())])
    return float(rng.uniform(*SIZE_RANGE))


def _pybullet_object(name):
    members = _pybullet_members()
    path, y_up = members[name] if name in members else (_random_path(name), False)
    v, f = _read(path)
    T = np.eye(4)
    if y_up:
        T[:3, :3] = _Y_UP
    v = v @ T[:3, :3].T
    size = _size(name)
    s = size / float(np.ptp(v, axis=0).max())
    s *= _fit_scale(s * np.ptp(v, axis=0))
    world, place = _place(s * v)
    T = place @ np.diag([s, s, s, 1.0]) @ T
    mesh = trimesh.Trimesh(world, f, process=False)
    closed = "watertight" if mesh.is_watertight else "open surface"
    return SceneObject(name, str(path), mesh, T,
                       f"{name}: pybullet_data/{path.relative_to(_data_dir()).as_posix()}, "
                       f"{len(f)} faces, largest extent {size:.3f} m drawn ({closed})")


# --------------------------------------------------------------------------- public API
def generality_set():
    """Names of the test set's members: :data:`GENERATED`, then the pybullet meshes.

    Returns
    -------
    list of str
        Member names (24 with the pybullet wheel: 10 generated, 12 random, duck, teddy).

    Raises
    ------
    MissingDependencyError
        Without pybullet's data files (the set would be incomplete).
    """
    return list(GENERATED) + list(_pybullet_members())


def held_out_set(draw=1, n=N_RANDOM):
    """Names of ``n`` pybullet meshes outside the set: a held-out draw, by the set's rules.

    The first ``n`` non-degenerate ``random_urdfs`` meshes of a permutation drawn with
    ``np.random.default_rng([SEED, draw])`` that are neither members of :func:`generality_set`
    nor of an earlier draw (draws 1, 2, ... share no mesh);
    each is sized and placed as a member is (its size seeded by its name). A second test set
    no one has looked at: what the set's figures say about objects never seen.

    Parameters
    ----------
    draw : int, default=1
        Which held-out draw, 1 to :data:`MAX_HELD_OUT_DRAW`.
    n : int, default=N_RANDOM

    Returns
    -------
    list of str
        ``pb_rand_<stem>`` names, accepted by :func:`testset_object` and ``--objects``.

    Raises
    ------
    MissingDependencyError
        Without pybullet's data files.
    """
    if not (isinstance(draw, int | np.integer) and 1 <= draw <= MAX_HELD_OUT_DRAW):
        raise ConfigError(f"the held-out draw must be an integer from 1 to "
                          f"{MAX_HELD_OUT_DRAW}, got {draw!r}")
    return list(_held_out(int(draw), int(n))[-1])


def check_members(names=None):
    """The members ``names`` of the test set, checked (all of :func:`generality_set` if None).

    The generated members need nothing; a pybullet one (``pb_...``), or the whole set, needs
    pybullet's data files.

    Raises
    ------
    ConfigError
        For a name that is no member (said without loading the pybullet meshes).
    MissingDependencyError
        For a pybullet member, or the whole set, without pybullet.
    """
    if names is None:
        return generality_set()
    bad = [n for n in names if n not in GENERATED and not n.startswith("pb_")]
    if not bad and any(n not in GENERATED for n in names):  # a pb_ name: the meshes' list
        members = generality_set()
        bad = [n for n in names if n not in members and _random_path(n) is None]
    if bad or not names:
        raise ConfigError(f"not member(s) of the generality set: {', '.join(bad) or '(none)'}; "
                          f"its members: {', '.join(GENERATED)} and the pb_ meshes of "
                          f"pybullet (posecom.scene.generality_set; any pb_rand_<NNN> of "
                          f"pybullet_data/random_urdfs is accepted too)")
    return list(names)


def testset_object(name):
    """One member of the test set, placed in the world frame.

    Parameters
    ----------
    name : str
        A name of :func:`generality_set`.

    Returns
    -------
    SceneObject
        ``source`` is ``"testset:<name>"`` for a generated shape, the file path otherwise;
        ``transform`` (4, 4) maps the shape's own frame (or the file's coordinates) to the world.

    Raises
    ------
    ConfigError
        For a name that is not a member (the message lists the members).
    MissingDependencyError
        For a pybullet member without the pybullet wheel.

    Notes
    -----
    In a test module, import it under another name: pytest collects ``test*`` functions.
    """
    if name in _BUILDERS:
        (v, f), description = _BUILDERS[name]()
        v, f = _outward(v, f)
        s = _fit_scale(np.ptp(v, axis=0))
        world, place = _place(s * v)
        T = place @ np.diag([s, s, s, 1.0])
        return SceneObject(name, f"testset:{name}", trimesh.Trimesh(world, f, process=False), T,
                           description)
    try:
        members = _pybullet_members()
    except MissingDependencyError:
        members = {}
    if name in members or (members and _random_path(name) is not None):
        return _pybullet_object(name)
    valid = list(GENERATED) + list(members)
    raise ConfigError(f"unknown test-set member {name!r}; choose one of {', '.join(valid)}"
                      + ("" if members else f" (the pybullet members need {_HINT})"))
