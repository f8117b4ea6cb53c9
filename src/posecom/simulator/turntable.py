"""A turntable: the object turned by known angles between wraps (simulator side).

Beyond the paper (issue 8, item 3). The object stands on a turntable whose axis is vertical
through a known point (x, y) of the table; between wraps the table can turn to any angle of a
known set. The estimator works in the **object frame**, the world frame with the table at
angle 0: a wrap the robot makes on its plane P with the table at angle phi is, in the object
frame, a wrap on the plane R(-phi) P, and its contacts, normals, tangents, arm points and base
pose map back by R(-phi) (R(phi) the rotation by phi about the turntable's axis). Each
(angle, plane) pair is one more candidate of the same active choice: angle ``a`` (its index in
:attr:`Turntable.angles`) and robot plane ``i`` give the candidate index ``a * n + i``, ``n``
the robot's plane count, the direction kept (so the first angle's candidates keep the robot's
keys). The records a session writes to ``wraps.json`` are in the object frame, each plane with
its ``turn`` (docs/wraps-json.md), so ``posecom estimate`` reads them as it reads any wraps.
"""

import dataclasses
import math

import numpy as np

from ..errors import ConfigError, PosecomError
from ..session.settings import CandidatePlane

#: Two angles closer than this (rad) modulo 2 pi are the same table position.
ANGLE_TOLERANCE = 1e-6


def turn_matrix(angle, axis):
    """Homogeneous rotation (4, 4) by ``angle`` (rad) about the vertical axis through ``axis``.

    Parameters
    ----------
    angle : float
        Counter-clockwise seen from above (rad).
    axis : array-like, shape (2,)
        (x, y) of the turntable's axis (m).

    Returns
    -------
    ndarray, shape (4, 4)
        The identity, exactly, for angle 0.
    """
    c, s = math.cos(angle), math.sin(angle)
    ax, ay = (float(v) for v in axis)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = [ax - (c * ax - s * ay), ay - (s * ax + c * ay)]
    return T


@dataclasses.dataclass(frozen=True)
class Turntable:
    """A turntable: its vertical axis through (x, y) and the angles it can turn to.

    Parameters
    ----------
    axis : tuple of float, shape (2,)
        (x, y) of the axis on the table (m).
    angles : tuple of float
        Table angles (rad, counter-clockwise seen from above), finite and distinct modulo
        2 pi; the object frame is the table at angle 0, whether or not 0 is among them.
    """

    axis: tuple
    angles: tuple

    def __post_init__(self):
        axis = tuple(float(v) for v in np.asarray(self.axis, float).reshape(-1))
        if len(axis) != 2 or not all(math.isfinite(v) for v in axis):
            raise ConfigError(f"turntable axis must be two finite numbers x, y (m), got "
                              f"{list(self.axis)}")
        angles = tuple(float(a) for a in np.asarray(self.angles, float).reshape(-1))
        if not angles or not all(math.isfinite(a) for a in angles):
            raise ConfigError(f"turntable angles must be finite numbers, at least one, got "
                              f"{list(self.angles)}; e.g. --turntable 0,90,180,270 (deg)")
        for i, a in enumerate(angles):
            for b in angles[:i]:
                gap = abs(math.remainder(a - b, 2 * math.pi))
                if gap < ANGLE_TOLERANCE:
                    raise ConfigError(
                        f"turntable angles {math.degrees(b):g} and {math.degrees(a):g} deg are "
                        f"the same table position (equal modulo 360 deg); give each once")
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "angles", angles)

    def check_region(self, region):
        """Refuse an axis outside the query region's floor (region (3, 2) rows, m)."""
        region = np.asarray(region, float)
        x, y = self.axis
        if not (region[0, 0] <= x <= region[0, 1] and region[1, 0] <= y <= region[1, 1]):
            raise ConfigError(f"turntable axis ({x:g}, {y:g}) m lies outside the query "
                              f"region's floor x {region[0].tolist()}, y {region[1].tolist()} m;"
                              f" give a --turntable-axis inside it")
        return self

    def matrix(self, angle):
        """:func:`turn_matrix` about this table's axis, shape (4, 4)."""
        return turn_matrix(angle, self.axis)

    def to_dict(self):
        """The JSON form (``wraps.json``'s ``turntable``): axis (m), angles (rad)."""
        return {"axis": list(self.axis), "angles": list(self.angles)}

    @classmethod
    def from_dict(cls, d, source="turntable"):
        """Inverse of :meth:`to_dict`; a one-line ConfigError on a malformed entry."""
        try:
            table = cls(tuple(d["axis"]), tuple(d["angles"]))
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, ConfigError):
                raise ConfigError(f"{source}: {err}") from None
            raise ConfigError(f"{source}: needs 'axis' [x, y] (m) and 'angles' [rad, ...] "
                              f"({type(err).__name__}: {err})") from None
        beyond = [a for a in table.angles if abs(a) > 2 * math.pi + ANGLE_TOLERANCE]
        if beyond:  # the file's angles are radians; the command line's degrees
            raise ConfigError(f"{source}: angle {beyond[0]:g} is beyond 2 pi: the angles are "
                              f"in radians ({beyond[0]:g} deg is "
                              f"{math.radians(beyond[0]):.4g} rad)")
        return table


def parse_turntable(angles_deg, axis=None, default_axis=None, region=None):
    """The turntable of the command line: ``--turntable 0,90,180,270 [--turntable-axis X,Y]``.

    Parameters
    ----------
    angles_deg : str or None
        Comma-separated angles in degrees (converted to rad here, once); None for no table.
    axis : str, optional
        ``X,Y`` in metres; ``default_axis`` if omitted.
    default_axis : array-like, shape (2,), optional
        The axis when ``axis`` is not given (m).
    region : array-like, shape (3, 2), optional
        The query region: the axis must lie on its floor.

    Returns
    -------
    Turntable or None
    """
    if angles_deg is None:
        if axis is not None:
            raise ConfigError("--turntable-axis needs --turntable ANGLES (deg), e.g. "
                              "--turntable 0,90,180,270")
        return None
    angles = _numbers(angles_deg, "--turntable", "angles in degrees, e.g. 0,90,180,270")
    turned = [a for a in angles if math.isfinite(a) and not -360.0 < a < 360.0]
    if turned:
        raise ConfigError(f"--turntable {turned[0]:g}: a table angle is within one turn "
                          f"(-360..360 deg); {turned[0]:g} deg is the position "
                          f"{math.fmod(turned[0], 360.0) + 0.0:g}")
    xy = default_axis if axis is None else _numbers(axis, "--turntable-axis",
                                                    "X,Y in metres, e.g. 0.05,0.05")
    table = Turntable(tuple(xy), tuple(math.radians(a) for a in angles))
    return table if region is None else table.check_region(region)


def _numbers(text, option, what):
    try:
        return [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"{option} {text!r}: give comma-separated {what}") from None


def footprint_centre(obj):
    """(x, y) of the centre of an object's footprint (bounding box) on the table (m)."""
    lo, hi = obj.bounds
    return (0.5 * float(lo[0] + hi[0]), 0.5 * float(lo[1] + hi[1]))


def place_for_turntable(obj):
    """The object moved out, if needed, so that it stays clear of the axes at every angle.

    Turned about its footprint's centre, the object sweeps the circle of its footprint's
    circumscribed radius r; the centre moves to at least ``r + AXIS_CLEARANCE`` from the base
    axis (x) and from the y axis, as :func:`posecom.scene.objects.place_on_table` keeps the
    footprint's half-extents for a fixed object. An object already clear is returned as is.
    """
    from ..wrapping.planes import AXIS_CLEARANCE

    centre = np.array(footprint_centre(obj))
    r = float(np.max(np.hypot(*(obj.vertices[:, :2] - centre).T)))
    shift = np.maximum(centre, r + AXIS_CLEARANCE) - centre
    if not np.any(shift > 0):
        return obj
    T = np.eye(4)
    T[:2, 3] = shift
    return _moved(obj, T)


@dataclasses.dataclass(frozen=True)
class TurnedCandidate(CandidatePlane):
    """A candidate wrap in the object frame: a robot plane with the table at an angle.

    Attributes (beyond :class:`~posecom.session.settings.CandidatePlane`)
    -------------------------------------------------------------
    turn : float
        The table angle (rad).
    robot_index : int
        The index of the robot's plane.
    """

    turn: float = 0.0
    robot_index: int = 0

    def to_dict(self):
        d = super().to_dict()
        d.update(point=np.asarray(self.point).tolist(), turn=self.turn,
                 turn_deg=round(math.degrees(self.turn), 9), robot_index=self.robot_index)
        return d


def _affine(T, points):
    return np.asarray(points, float).reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]


def _linear(T, vectors):
    return np.asarray(vectors, float).reshape(-1, 3) @ T[:3, :3].T


def plane_count(planes):
    """The robot's plane count n of the candidate indices (its largest index + 1)."""
    return max(p.index for p in planes) + 1


def turntable_candidates(planes, turntable):
    """The candidates of a turntable session: every robot plane at every table angle.

    Parameters
    ----------
    planes : sequence of WrapPlane
        The robot's wrap set (robot frame).
    turntable : Turntable

    Returns
    -------
    list of TurnedCandidate
        In the object frame: angle ``a`` and plane ``i`` have index ``a * n + i``
        (:func:`plane_count`), point R(-phi) o and normal R(-phi) n of the robot's plane; the
        tilt and direction kept. Ordered by angle, then as ``planes``.
    """
    n = plane_count(planes)
    out = []
    for a, phi in enumerate(turntable.angles):
        back = turntable.matrix(-phi)
        for p in planes:
            point, normal = p.origin, p.normal
            if phi != 0.0:
                point, normal = _affine(back, point)[0], _linear(back, normal)[0]
            out.append(TurnedCandidate(a * n + p.index, p.direction, point, normal, p.tilt,
                                       turn=phi, robot_index=p.index))
    return out


def turned_object(obj, angle, axis):
    """A copy of a SceneObject turned by ``angle`` (rad) about the vertical through ``axis``.

    Its ``transform`` is the turn times the object's, its mesh the turned vertices (the same
    faces); its own ``distance`` engine is built on first use. Angle 0 returns ``obj``.
    """
    if angle == 0.0:
        return obj
    return _moved(obj, turn_matrix(angle, axis))


def _moved(obj, T):
    """A copy of a SceneObject moved by the rigid transform ``T`` (4, 4): its vertices, and
    ``T`` times its transform; its own ``distance`` engine is built on first use."""
    import trimesh

    from ..scene.objects import SceneObject

    mesh = trimesh.Trimesh(_affine(T, obj.vertices), obj.faces.copy(), process=False)
    return SceneObject(obj.name, obj.source, mesh, T @ obj.transform, obj.description)


def to_object_frame(result, back, index, turn):
    """A robot-frame WrapResult mapped into the object frame by ``back`` = R(-phi), (4, 4).

    The plane's base pose, the contacts (points, normals, tangents), the arm points and the
    swept points are mapped; configurations stay as the robot made them (relative to the
    plane's base pose, so their backbone lands in the object frame too). ``index`` is the
    candidate's, ``turn`` the record's ``plane.turn`` (docs/wraps-json.md).
    """
    from ..sensing.skin import Contacts
    from ..wrapping.planes import WrapPlane

    p, c = result.plane, result.contacts
    plane = WrapPlane(index, p.tilt, p.direction, back @ p.base)
    contacts = Contacts(_affine(back, c.point), _linear(back, c.normal),
                        _linear(back, c.tangent), c.section, c.taxel, c.step)
    return dataclasses.replace(result, plane=plane, contacts=contacts,
                               arm_points=_affine(back, result.arm_points), turn=turn,
                               swept_points=(None if result.swept_points is None
                                             else _affine(back, result.swept_points)))


class TurntableScene:
    """The simulated robot and a turntable: wraps of (angle, plane) candidates.

    The turned copies of the object are made once per angle, so each one's distance engine is
    built once.

    Parameters
    ----------
    obj : SceneObject
        The object at table angle 0 (the object frame).
    spec : RobotSpec
    planes : sequence of WrapPlane
        The robot's wrap set.
    turntable : Turntable
    """

    def __init__(self, obj, spec, planes, turntable):
        self.obj, self.spec, self.turntable = obj, spec, turntable
        self.planes = list(planes)
        self.candidates = turntable_candidates(self.planes, turntable)
        n = plane_count(self.planes)
        by_index = {(p.index, p.direction): p for p in self.planes}
        self._by_key = {c.key: (c.index // n, by_index[(c.robot_index, c.direction)])
                        for c in self.candidates}
        self._objects = {}

    def turned(self, a):
        """The object with the table at angle index ``a`` (cached SceneObject)."""
        if a not in self._objects:
            self._objects[a] = turned_object(self.obj, self.turntable.angles[a],
                                             self.turntable.axis)
        return self._objects[a]

    def wrap(self, candidate):
        """Plan the candidate's wrap on the turned object; the WrapResult in the object frame."""
        from ..wrapping.planner import plan_wrap

        a, plane = self._by_key[candidate.key]
        phi = self.turntable.angles[a]
        result = plan_wrap(self.turned(a).distance, self.spec, plane)
        turn = {"angle": phi, "axis": list(self.turntable.axis), "robot_index": plane.index}
        return to_object_frame(result, self.turntable.matrix(-phi), candidate.index, turn)

    def check(self, region):
        """The scene's checks (:func:`posecom.simulator.runs.check_scene`) at every table angle.

        Raises
        ------
        PosecomError
            Of the failed check's kind, one line that names the angle.
        """
        from .runs import check_scene

        self.turntable.check_region(region)
        for a, phi in enumerate(self.turntable.angles):
            try:
                check_scene(self.turned(a), self.spec, region, self.planes)
            except PosecomError as err:
                raise type(err)(f"with the turntable at {math.degrees(phi):g} deg: {err}") \
                    from None

