"""Closest-point queries on triangle meshes: the simulator's collision and contact engine.

:class:`SurfaceDistance` wraps libigl's AABB tree (built once per mesh) and answers *unsigned*
point-to-surface distance queries, so it works on any triangle mesh, watertight or not (real scans
such as the Stanford bunny are not). It also answers generalised-winding-number inside tests and
first-hit ray casts, which need no optional dependency (trimesh's ``contains`` and ray casting need
``rtree``, which posecom does not require).

:func:`closest_points_bruteforce` is a slow, exact numpy reference (all triangles for every point)
kept to test the fast path. :func:`revolve` (with :func:`profile_line`, :func:`profile_arc`) builds
closed surfaces of revolution from an (r, z) profile, for the built-in objects.

All lengths are in metres; arrays are float64 with the shapes given in each docstring.
"""

from functools import cached_property

import igl
import numpy as np

from posecom.errors import MeshError
from posecom.validation import check_points

__all__ = ["SurfaceDistance", "closest_points_bruteforce", "profile_arc", "profile_line", "revolve",
           "triangle_normals"]

_EMPTY_F = np.zeros(0, dtype=np.float64)
_EMPTY_I = np.zeros(0, dtype=np.int64)


def triangle_normals(vertices, faces):
    """Unit normals of the triangles, following the right-hand rule on the vertex order.

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
        Vertex positions.
    faces : ndarray, shape (F, 3)
        Vertex indices of each triangle.

    Returns
    -------
    normals : ndarray, shape (F, 3)
        Unit normals; a zero-area triangle gets the zero vector.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


class SurfaceDistance:
    """Unsigned distance, closest point and closest face from points to a triangle mesh.

    The AABB tree is built once at construction; vertex and face arrays are stored C-contiguous
    (float64, int64) and read-only so that no query copies them.

    Parameters
    ----------
    vertices : array-like, shape (V, 3)
        Finite vertex positions (m).
    faces : array-like, shape (F, 3)
        Vertex indices of the triangles, ``0 <= index < V``; F >= 1.

    Raises
    ------
    MeshError
        If there are no faces, a face index is out of range or a vertex is not finite.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box()
    >>> d, p, f = SurfaceDistance(box.vertices, box.faces).query([[0.0, 0.0, 2.0]])
    >>> float(d[0])
    1.5
    """

    def __init__(self, vertices, faces):
        v = np.array(vertices, dtype=np.float64, order="C", copy=True)
        f = np.array(faces, dtype=np.int64, order="C", copy=True)
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
            raise MeshError(f"mesh has no usable vertices (shape {v.shape}); expected (V, 3)")
        if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
            raise MeshError(f"mesh has no triangles (faces shape {f.shape}); expected (F, 3)")
        if not np.all(np.isfinite(v)):
            raise MeshError("mesh has NaN or infinite vertices; repair or re-export the mesh")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise MeshError("mesh face indices out of range; repair or re-export the mesh")
        v.setflags(write=False)
        f.setflags(write=False)
        self._v = v
        self._f = f
        self._tree = igl.AABB()
        self._tree.init(v, f)
        # Bound methods looked up once: the planner calls query() thousands of times.
        self._sqd = self._tree.squared_distance
        # libigl takes column-major matrices: C-ordered ones are copied on every call (tens of
        # microseconds per query on a 5,000-face mesh), so the queries get Fortran copies.
        self._vq, self._fq = np.asfortranarray(v), np.asfortranarray(f)
        self._vq.setflags(write=False)
        self._fq.setflags(write=False)

    # ------------------------------------------------------------------ properties
    @property
    def vertices(self):
        """ndarray, shape (V, 3): the (read-only) vertex positions."""
        return self._v

    @property
    def faces(self):
        """ndarray, shape (F, 3): the (read-only) triangle vertex indices."""
        return self._f

    @property
    def n_faces(self):
        """int: number of triangles F."""
        return self._f.shape[0]

    @cached_property
    def face_normals(self):
        """ndarray, shape (F, 3): unit normal of each triangle (outward for a consistently
        oriented closed mesh; zero for zero-area triangles)."""
        n = triangle_normals(self._v, self._f)
        n.setflags(write=False)
        return n

    # ------------------------------------------------------------------ queries
    def _points(self, points):
        """Fast path of :func:`check_points`: no copy for a finite C-contiguous (m, 3) array."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
            p = check_points(points)  # raises the canonical ValueError
        return p

    def query(self, points):
        """Closest surface point, its distance and its triangle for each query point.

        Parameters
        ----------
        points : array-like, shape (m, 3)
            Finite query points; m = 0 is allowed.

        Returns
        -------
        distance : ndarray, shape (m,)
            Unsigned Euclidean distance to the surface (m).
        closest : ndarray, shape (m, 3)
            The closest point on the surface.
        face : ndarray of int64, shape (m,)
            Index of the triangle holding ``closest`` (one of them on a shared edge or vertex).

        Raises
        ------
        ValueError
            If ``points`` is not a finite (m, 3) array.
        """
        p = self._points(points)
        if p.shape[0] == 0:
            return _EMPTY_F.copy(), np.zeros((0, 3)), _EMPTY_I.copy()
        sqrd, face, closest = self._sqd(self._vq, self._fq, p)
        return np.sqrt(sqrd), closest, face

    def distance(self, points):
        """Unsigned distance to the surface, shape (m,), for points of shape (m, 3)."""
        p = self._points(points)
        if p.shape[0] == 0:
            return _EMPTY_F.copy()
        return np.sqrt(self._sqd(self._vq, self._fq, p)[0])

    def min_distance(self, points):
        """Smallest unsigned distance from any of the points (m, 3) to the surface.

        Returns
        -------
        float
            ``min(distance)``, or ``inf`` when m = 0.
        """
        p = self._points(points)
        if p.shape[0] == 0:
            return float("inf")
        return float(np.sqrt(self._sqd(self._vq, self._fq, p)[0].min()))

    def winding_number(self, points):
        """Generalised winding number of the surface about each point, shape (m,).

        About 1 inside and 0 outside a closed, outward-oriented mesh; fractional near holes of an
        open mesh (Jacobson et al. 2013). Exact evaluation, O(F) per point: meant for tests and
        occasional checks, not for the planner's inner loop.
        """
        p = self._points(points)
        if p.shape[0] == 0:
            return _EMPTY_F.copy()
        return igl.winding_number(self._v, self._f, p)

    def contains(self, points):
        """Whether each point (m, 3) is inside the surface: winding number > 0.5, shape (m,) bool.

        Unlike ``trimesh.Trimesh.contains`` this needs no ``rtree``; on a closed mesh it is the
        exact inside test, on an open mesh a robust generalisation of it. A point outside the
        mesh's bounding box sees the whole surface on one side of a plane, a solid angle of at
        most 2 pi, so its winding number is at most 0.5: it is outside without the O(F) sum
        (the robot's base beside a large mesh: 9.5 s a test at 1.3 M faces).
        """
        p = self._points(points)
        lo, hi = self._v.min(axis=0), self._v.max(axis=0)
        inside_box = np.all((p >= lo) & (p <= hi), axis=1)
        out = np.zeros(len(p), dtype=bool)
        if inside_box.any():
            out[inside_box] = self.winding_number(p[inside_box]) > 0.5
        return out

    def ray_first_hit(self, origins, directions):
        """First intersection of rays with the surface.

        Parameters
        ----------
        origins : array-like, shape (m, 3)
            Ray origins.
        directions : array-like, shape (m, 3)
            Ray directions (any non-zero length; ``t`` is in units of their length).

        Returns
        -------
        hit : ndarray of bool, shape (m,)
            Whether the ray meets the surface at some ``t >= 0``.
        t : ndarray, shape (m,)
            Ray parameter of the first hit (``inf`` where there is none).
        face : ndarray of int64, shape (m,)
            Triangle hit first (-1 where there is none).

        Notes
        -----
        libigl's ray-triangle test is not watertight: a ray through exactly an edge or vertex
        shared by triangles may in rare cases miss. Hit parameters are single precision (about
        1e-7 relative).
        """
        o = self._points(origins)
        d = check_points(directions, "directions")
        if d.shape != o.shape:
            raise ValueError(f"Expected directions of shape {o.shape}, got {d.shape}")
        if o.shape[0] == 0:
            return np.zeros(0, dtype=bool), _EMPTY_F.copy(), _EMPTY_I.copy()
        # libigl's box test turns 0 * inf into NaN for a ray that has a zero direction component
        # and starts on a box plane, and then misses: nudge exact zeros (no effect otherwise).
        # Its triangle test drops hits with |det| < 1e-6, an absolute bound that at millimetre
        # triangles (det ~ |d| edge^2) drops valid hits: lengthen d so that det ~ 1e3, rescale t.
        length = np.linalg.norm(d, axis=1)
        if np.any(length == 0.0):
            raise ValueError("Expected non-zero ray directions, got a zero vector")
        k = self._ray_scale / length
        d = np.where(d == 0.0, 1e-30, d) * k[:, None]
        face, t, _ = self._tree.intersect_ray_first(self._v, self._f, o, d)
        hit = face >= 0
        return hit, np.where(hit, t * k, np.inf), face

    @cached_property
    def _ray_scale(self):
        """Direction length (m) giving libigl's ray test a determinant ~1e3 at the mean edge."""
        e = self._v[self._f[:, 1]] - self._v[self._f[:, 0]]
        mean_edge = float(np.mean(np.linalg.norm(e, axis=1))) or 1.0
        return 1e3 / mean_edge ** 2


def _closest_on_triangles(p, a, b, c):
    """Ericson's closest point on triangles (a, b, c) to points p; all shapes broadcast to (..., 3).

    Real-Time Collision Detection, section 5.1.5: the Voronoi regions of the vertices, then of the
    edges, then the face, each tested with dot products; evaluated for all regions and selected.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        v_ab = d1 / (d1 - d3)
        w_ac = d2 / (d2 - d6)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v_in, w_in = vb * denom, vc * denom
    conditions = [
        (d1 <= 0) & (d2 <= 0),  # vertex a
        (d3 >= 0) & (d4 <= d3),  # vertex b
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),  # edge ab
        (d6 >= 0) & (d5 <= d6),  # vertex c
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),  # edge ac
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),  # edge bc
    ]
    shape = np.broadcast_shapes(p.shape, a.shape)
    choices = [
        np.broadcast_to(a, shape),
        np.broadcast_to(b, shape),
        a + v_ab[..., None] * ab,
        np.broadcast_to(c, shape),
        a + w_ac[..., None] * ac,
        b + w_bc[..., None] * (c - b),
    ]
    interior = a + v_in[..., None] * ab + w_in[..., None] * ac
    out = interior
    for cond, choice in zip(reversed(conditions), reversed(choices), strict=True):
        out = np.where(cond[..., None], choice, out)
    return out


def closest_points_bruteforce(vertices, faces, points, chunk=256):
    """Exact closest points by testing every triangle for every point (slow reference).

    Parameters
    ----------
    vertices : array-like, shape (V, 3)
        Vertex positions.
    faces : array-like, shape (F, 3)
        Triangle vertex indices.
    points : array-like, shape (m, 3)
        Query points.
    chunk : int
        Points processed at once (memory is about ``chunk * F * 200`` bytes).

    Returns
    -------
    distance : ndarray, shape (m,)
        Unsigned distance to the closest triangle.
    closest : ndarray, shape (m, 3)
        The closest point.
    face : ndarray of int64, shape (m,)
        Index of the closest triangle (the lowest index on ties).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p = check_points(points)
    tri = v[f]  # (F, 3, 3)
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    dist = np.empty(len(p))
    closest = np.empty((len(p), 3))
    face = np.empty(len(p), dtype=np.int64)
    for start in range(0, len(p), chunk):
        q = p[start:start + chunk, None, :]  # (k, 1, 3)
        cp = _closest_on_triangles(q, a, b, c)  # (k, F, 3)
        d2 = ((cp - q) ** 2).sum(-1)
        d2[~np.isfinite(d2)] = np.inf  # degenerate triangles
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(best))
        dist[start:start + chunk] = np.sqrt(d2[rows, best])
        closest[start:start + chunk] = cp[rows, best]
        face[start:start + chunk] = best
    return dist, closest, face


# --------------------------------------------------------------------------- mesh construction
def revolve(profile, segments=64, theta0=0.0):
    """Triangulated surface of revolution of an (r, z) polyline about the z axis.

    Parameters
    ----------
    profile : array-like, shape (k, 2)
        Points (r, z), r >= 0. Points with r = 0 become single pole vertices, so a profile that
        starts and ends on the axis gives a closed, watertight surface. Traverse it so that the
        solid lies to the left (e.g. bottom centre -> outer wall -> top centre); the normals,
        (dz, -dr) in the profile plane, then point out of the solid.
    segments : int
        Number of angular segments (>= 3).
    theta0 : float
        Angle (rad) of the first vertex of every ring, from +x toward +y.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
    faces : ndarray of int64, shape (F, 3)
    """
    prof = np.asarray(profile, dtype=np.float64)
    theta = theta0 + 2.0 * np.pi * np.arange(segments) / segments
    ids, verts = [], []
    for r, z in prof:
        start = sum(len(v) for v in verts)
        if r == 0.0:
            verts.append(np.array([[0.0, 0.0, z]]))
            ids.append(np.full(segments, start))
        else:
            verts.append(np.column_stack([r * np.cos(theta), r * np.sin(theta),
                                          np.full(segments, z)]))
            ids.append(start + np.arange(segments))
    return np.concatenate(verts), stitch_rings(ids)


def stitch_rings(ids):
    """Triangles joining consecutive rings of vertex indices into a closed band.

    Parameters
    ----------
    ids : array-like of int, shape (rings, segments)
        Vertex indices of each ring, in the same angular order; a ring of one repeated index
        (a pole) gives fans.

    Returns
    -------
    faces : ndarray of int64, shape (f, 3)
        Two triangles per quad, those with a repeated vertex (at poles) dropped.
    """
    ids = np.asarray(ids)
    a, b = ids[:-1], np.roll(ids[:-1], -1, axis=1)
    c, d = np.roll(ids[1:], -1, axis=1), ids[1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return tris[keep].astype(np.int64)


def profile_line(r0, r1, z, n):
    """(n + 1, 2) profile points (r, z) across a flat annulus from radius r0 to r1 at height z."""
    return np.column_stack([np.linspace(r0, r1, n + 1), np.full(n + 1, z)])


def profile_arc(cr, cz, radius, a0, a1, n):
    """(n + 1, 2) profile points on the arc of centre (cr, cz) from angle a0 to a1 (rad)."""
    t = np.linspace(a0, a1, n + 1)
    return np.column_stack([cr + radius * np.cos(t), cz + radius * np.sin(t)])
