"""Tactile skin and proprioception: contacts and arm points from a configuration.

The arm is a tube of ``spec.radius`` around the backbone, with taxels every
``spec.taxel_spacing`` along it. A taxel touches when its backbone point is within
radius + tolerance of the surface (unsigned distance, so open meshes work). Its contact point is
the closest surface point; the outward normal n points from there to the backbone (toward the
arm, which is outside the object); the tangent t is the unit surface tangent in the wrapping
plane, flipped so that it agrees with the z axis of the section end frame nearest the contact
(paper footnote 1): t points the way the wrap advances.
"""

import dataclasses

import numpy as np

from ..robot.kinematics import sample_backbone, section_samples


@dataclasses.dataclass
class Contacts:
    """Contact points as arrays, one row per touching taxel.

    Attributes
    ----------
    point : ndarray, shape (k, 3)
        Closest surface points (m).
    normal : ndarray, shape (k, 3)
        Outward unit surface normals n.
    tangent : ndarray, shape (k, 3)
        Unit surface tangents t in the wrapping plane (footnote 1 orientation).
    section : ndarray of int, shape (k,)
        Section (0-based) whose taxel touched.
    taxel : ndarray of int, shape (k,)
        Taxel index along the arm (0 at the base).
    step : ndarray of int, shape (k,)
        Index of the configuration (in a wrap's trajectory) in which the taxel touched.
    """

    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray
    section: np.ndarray
    taxel: np.ndarray
    step: np.ndarray | None = None

    def __post_init__(self):
        if self.step is None:
            self.step = np.zeros(len(self.point), int)

    @classmethod
    def empty(cls):
        z = np.zeros((0, 3))
        return cls(z, z.copy(), z.copy(), np.zeros(0, int), np.zeros(0, int))

    def __len__(self):
        return len(self.point)

    def select(self, mask):
        return Contacts(self.point[mask], self.normal[mask], self.tangent[mask],
                        self.section[mask], self.taxel[mask], self.step[mask])

    @classmethod
    def concatenate(cls, parts):
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts])
                     for f in dataclasses.fields(cls)))

    @classmethod
    def from_list(cls, items):
        """The contacts of a :meth:`to_list` (a ``wraps.json`` record's), exactly."""
        if not items:
            return cls.empty()
        vectors = [np.array([c[k] for c in items], dtype=np.float64).reshape(-1, 3)
                   for k in ("point", "normal", "tangent")]
        return cls(*vectors, *(np.array([c.get(k, 0) for c in items], dtype=int)
                               for k in ("section", "taxel", "step")))

    def to_list(self):
        """JSON-ready list of {point, normal, tangent, section, taxel, step}."""
        return [{"point": p.tolist(), "normal": n.tolist(), "tangent": t.tolist(),
                 "section": int(s), "taxel": int(x), "step": int(k)}
                for p, n, t, s, x, k in zip(self.point, self.normal, self.tangent, self.section,
                                            self.taxel, self.step, strict=True)]


def distinct_contacts(final, earlier, spacing):
    """A wrap's contacts: all of its final configuration, plus the distinct earlier ones.

    A wrap touches the same spot in many consecutive configurations. Every contact of the final
    configuration is kept (the complete-wrap test was made on them); an earlier contact is kept
    when it lies at least ``spacing`` from every contact kept so far, latest first.

    Parameters
    ----------
    final : Contacts
        Contacts of the final configuration.
    earlier : Contacts
        Contacts of the configurations before, with their ``step``.
    spacing : float
        Smallest distance (m) from an earlier contact to the others kept.

    Returns
    -------
    Contacts
        In time order (by ``step``).
    """
    from scipy.spatial import cKDTree

    if len(earlier) == 0:
        return final
    tree = cKDTree(earlier.point)
    free = np.ones(len(earlier), bool)
    # Greedy, latest first: a kept contact (the final ones first) suppresses its neighbours.
    for near in tree.query_ball_point(final.point, spacing * (1 - 1e-9)) if len(final) else []:
        free[near] = False
    keep = []
    for i in np.argsort(-earlier.step, kind="stable"):
        if free[i]:
            keep.append(i)
            free[tree.query_ball_point(earlier.point[i], spacing * (1 - 1e-9))] = False
    keep = sorted(keep, key=lambda i: (earlier.step[i], i))
    return Contacts.concatenate([earlier.select(np.array(keep, dtype=int)), final])


def contacts_from_taxels(points, tangents, section, taxel, distance, closest, spec, plane_normal,
                         section_ends, section_end_tangents):
    """Contacts of the taxels within radius + tolerance of the surface.

    Parameters
    ----------
    points, tangents : ndarray, shape (k, 3)
        Backbone points and unit tangents of the taxels (world).
    section, taxel : ndarray of int, shape (k,)
    distance : ndarray, shape (k,)
        Unsigned distance of each taxel's backbone point to the surface.
    closest : ndarray, shape (k, 3)
        Closest surface points.
    spec : RobotSpec
    plane_normal : ndarray, shape (3,)
        Unit normal of the wrapping plane.
    section_ends, section_end_tangents : ndarray, shape (n, 3)
        End points p_1..p_n of the sections and their end-frame z axes.

    Returns
    -------
    Contacts
    """
    # a backbone point on the surface itself (a plane in the table's face) has no normal there
    touching = (distance <= spec.radius + spec.contact_tolerance) & (distance > 1e-9)
    if not touching.any():
        return Contacts.empty()
    p, c = points[touching], closest[touching]
    offset = p - c
    n = offset / row_norms(offset)
    t = _cross(plane_normal, n)
    norm_t = row_norms(t)
    # A surface normal along the plane normal has no in-plane tangent: use the backbone's.
    degenerate = norm_t[:, 0] < 1e-6
    t = np.where(degenerate[:, None], tangents[touching], t / np.maximum(norm_t, 1e-12))
    nearest_end = np.argmin(row_norms(c[:, None, :] - section_ends[None], keepdims=False), axis=1)
    flip = np.einsum("ij,ij->i", t, section_end_tangents[nearest_end]) < 0
    t[flip] *= -1.0
    return Contacts(c, n, t, section[touching].astype(int), taxel[touching].astype(int))


def row_norms(x, keepdims=True):
    """``np.linalg.norm(x, axis=-1, keepdims=keepdims)`` without its checks: the same bits
    (the same products and reduction), a fraction of the time on the planner's small arrays."""
    return np.sqrt(np.add.reduce(x * x, axis=-1, keepdims=keepdims))


def _cross(a, b):
    """``np.cross(a, b)`` of a vector (3,) and rows (k, 3): its products and differences."""
    out = np.empty_like(b)
    np.subtract(a[1] * b[:, 2], a[2] * b[:, 1], out=out[:, 0])
    np.subtract(a[2] * b[:, 0], a[0] * b[:, 2], out=out[:, 1])
    np.subtract(a[0] * b[:, 1], a[1] * b[:, 0], out=out[:, 2])
    return out


def arm_points(config, spec, base=None):
    """Arm points: backbone samples of a configuration every ``spec.arm_point_spacing``.

    The base point itself is left out (it is the robot's, not the object's neighbourhood).

    Returns
    -------
    points : ndarray, shape (k, 3)
    """
    points, _, _, _ = sample_backbone(config, spec.arm_point_spacing, base)
    return points[1:]


def swept_points(trajectory, spec, base=None, voxel=None):
    """Free space the arm swept: backbone samples of every configuration of a wrap, merged to
    one point per voxel of side ``voxel`` (m) at their centroid.

    A wrap passes only through admissible configurations (no backbone point closer than
    radius - tolerance to the surface), so every backbone point it took lies outside the
    object; a start rejected as penetrating is no such configuration (pass none of it). Each
    section is sampled at equal steps of at most ``voxel / 2``, its end included, so each voxel
    the backbone crosses gets a sample; the base point is left out as in :func:`arm_points`.
    All configurations at once (:func:`posecom.robot.kinematics.section_samples`).

    Parameters
    ----------
    trajectory : array-like, shape (k, n, 3)
        The wrap's configurations, initial to final.
    spec : RobotSpec
    base : array-like, shape (4, 4), optional
    voxel : float, optional
        The free points' lattice spacing if None (:data:`posecom.gpis.data.FREE_POINT_SPACING`).

    Returns
    -------
    points : ndarray, shape (p, 3)
        In the frame of ``base`` (m).
    """
    from ..gpis.data import FREE_POINT_SPACING, voxel_groups

    voxel = FREE_POINT_SPACING if voxel is None else voxel
    q = np.asarray(trajectory, float)
    if q.size == 0:
        return np.zeros((0, 3))
    steps = max(1, int(np.ceil(q[..., 0].max() / (voxel / 2))))
    points = section_samples(q, steps, base).reshape(-1, 3)
    return voxel_groups(points, np.zeros(len(points), dtype=np.int64), voxel)[0]


def positively_spans(directions, margin=1e-9):
    """Whether 2-D directions positively span the plane (the origin strictly inside their hull).

    Unit vectors positively span R^2 exactly when no half-plane holds them all, i.e. when every
    angular gap between consecutive directions is below pi.

    Parameters
    ----------
    directions : ndarray, shape (k, 2)
    margin : float
        Gaps must be below pi - margin (rad).

    Returns
    -------
    bool
    """
    d = np.asarray(directions, float)
    if len(d) < 3:
        return False
    angles = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]]))
    return bool(np.max(gaps) < np.pi - margin)
