"""Wrapping planes: the pencil of planes about the base axis (paper Fig. 4).

Every wrapping plane contains the base point and the base tangent, so the arm can lie in it. A
plane is named by its tilt alpha from the table (alpha = 0 is the table plane, pi/2 the plane
orthogonal to it) and a wrap on it by a direction: ``ccw`` wraps turn left (toward the object
side of the plane) from a straight initial arm along the base axis, passing between the base
axis and the object first; ``cw`` wraps start with the first section curled up on the base side
and turn right, reaching the top of the cross-section first. Beyond the paper, ``cw-low``
wraps start the same way with a first section that rises by only 45 degrees: aimed at the side
of the cross-section that faces the base, which neither of the paper's two touches
(docs/estimation.md, "A third initial configuration"). In-plane coordinates (u, w):
u along the base tangent, w along the plane's in-plane direction away from the table edge.

Plane sets: :func:`wrapping_planes` takes an explicit count and tilt range (the paper's 12 wraps
by default); :func:`planes_for_region` derives both from a query region (docs/conventions.md).
"""

import dataclasses
import math

import numpy as np

from ..errors import ConfigError
from ..io.wraps import WRAP_DIRECTIONS
from ..region import check_region
from ..robot.spec import RobotSpec

#: The paper's two initial configurations (Fig. 4), the default wrap set.
DIRECTIONS = ("ccw", "cw")
#: Every direction a wrap may have: the paper's two and ``cw-low``.
ALL_DIRECTIONS = WRAP_DIRECTIONS

#: Default tilt range (rad): planes cut the built-in objects between about 1 cm and 6 cm high.
DEFAULT_TILT_RANGE = (math.radians(10.0), math.radians(50.0))
DEFAULT_PLANE_COUNT = 6

#: Height (m) of the lowest region plane above the table at the region's far side: low enough to
#: cut an object's foot, high enough that the arm (r 2.5 mm) does not lie on the table.
LOW_PLANE_HEIGHT = 0.01
#: Smallest distance (m) from the base axis at which the region's near edge is counted: the gap
#: that default placement (``posecom.scene.objects.place_on_table``) keeps, so the highest plane
#: still passes over the top of an object standing there.
AXIS_CLEARANCE = 0.02
#: Upper bound on a region plane's tilt (rad): a plane closer to vertical cuts the region only in
#: a thin sliver above the base axis.
MAX_REGION_TILT = math.radians(85.0)
#: Largest gap (m) between adjacent region planes at the region's farthest point from the base
#: axis. Counts of 6 tilts for the paper's region need a value in [0.0314, 0.0393); 0.035 sits in
#: the middle, so that count does not hinge on rounding.
PLANE_SPACING = 0.035

#: Turning angle of the first section in a ``cw`` initial configuration (rad).
CW_RISER_ANGLE = math.radians(100.0)
#: The same for ``cw-low`` (rad): the middle of the quarter between the base tangent (where the
#: ccw arm runs) and the normal to it, the quarter of a cross-section that faces the base.
LOW_RISER_ANGLE = math.radians(45.0)
_RISER_ANGLES = {"ccw": 0.0, "cw": CW_RISER_ANGLE, "cw-low": LOW_RISER_ANGLE}


@dataclasses.dataclass(frozen=True)
class WrapPlane:
    """A wrapping plane and the direction of the wrap on it.

    Attributes
    ----------
    index : int
        Index of the plane in its set (planes are numbered by tilt, from the table up).
    tilt : float
        Angle alpha from the table plane (rad).
    direction : str
        One of :data:`ALL_DIRECTIONS`.
    base : ndarray, shape (4, 4)
        Robot base pose; the plane contains its origin and z axis.
    """

    index: int
    tilt: float
    direction: str
    base: np.ndarray = dataclasses.field(repr=False, compare=False)

    def __post_init__(self):
        if self.direction not in ALL_DIRECTIONS:
            raise ValueError(f"Expected a direction among {ALL_DIRECTIONS}, got "
                             f"{self.direction!r}")
        if not (np.isfinite(self.tilt) and -1e-9 <= self.tilt <= np.pi / 2 + 1e-9):
            raise ValueError(f"Expected a tilt from the table in radians, 0 to pi/2, got "
                             f"{self.tilt!r}")

    @property
    def origin(self):
        """Base point, shape (3,)."""
        return self.base[:3, 3].copy()

    @property
    def u_axis(self):
        """Unit in-plane axis along the base tangent, shape (3,)."""
        return self.base[:3, 2].copy()

    @property
    def w_axis(self):
        """Unit in-plane axis perpendicular to the base tangent, away from the table edge."""
        return self.base[:3, :3] @ np.array([math.cos(self.tilt), math.sin(self.tilt), 0.0])

    @property
    def normal(self):
        """Unit plane normal u x w, shape (3,)."""
        return self.base[:3, :3] @ np.array([-math.sin(self.tilt), math.cos(self.tilt), 0.0])

    @property
    def wrap_sign(self):
        """+1 if the wrap turns left (ccw, positive planar curvature), -1 if right (cw, cw-low)."""
        return 1.0 if self.direction == "ccw" else -1.0

    @property
    def name(self):
        return f"plane {self.index} {self.direction}"

    def to_world(self, uw):
        """Map in-plane points (k, 2) to world points (k, 3)."""
        uw = np.asarray(uw, float)
        return self.origin + uw[..., :1] * self.u_axis + uw[..., 1:2] * self.w_axis

    def to_plane(self, points):
        """Project world points (k, 3) to in-plane coordinates (k, 2)."""
        d = np.asarray(points, float) - self.origin
        return np.stack([d @ self.u_axis, d @ self.w_axis], axis=-1)

    def to_config(self, s, kappa):
        """Planar (s, signed kappa) to an (n, 3) configuration of (s, kappa >= 0, phi).

        Section 1 bends toward +w when phi = tilt. The section transform rotates each end frame
        about the plane normal, so later sections stay in the plane when phi_i = phi_1 (same
        side) or phi_1 + pi (other side); straight sections keep phi_1.
        """
        s, kappa = np.asarray(s, float), np.asarray(kappa, float)
        phi = np.where(kappa < 0, self.tilt - math.pi, self.tilt)
        phi = np.where(phi <= -math.pi, phi + 2 * math.pi, phi)
        return np.column_stack([s, np.abs(kappa), phi])

    def from_config(self, config):
        """Inverse of :meth:`to_config`: (s, signed kappa) from an in-plane configuration."""
        config = np.asarray(config, float)
        same_side = np.cos(config[:, 2] - self.tilt) >= 0
        return config[:, 0].copy(), np.where(same_side, config[:, 1], -config[:, 1])

    def initial_planar(self, spec: RobotSpec):
        """Initial planar configuration (s, signed kappa) of the wrap.

        ``ccw``: every section straight and ``s_min`` long, along the base axis.
        ``cw``: the same, but the first section curls up by :data:`CW_RISER_ANGLE` on the base
        side (as tight as kappa_max allows); ``cw-low`` by :data:`LOW_RISER_ANGLE`.
        """
        s = np.full(spec.n_sections, spec.s_min)
        kappa = np.zeros(spec.n_sections)
        if self.direction != "ccw":
            kappa[0] = min(spec.kappa_max, _RISER_ANGLES[self.direction] / spec.s_min)
        return s, kappa

    def initial_config(self, spec: RobotSpec):
        """Initial configuration, shape (n, 3)."""
        return self.to_config(*self.initial_planar(spec))

    def rigid_start(self, spec: RobotSpec):
        """The part of the initial configuration that must clear the object, shape (r, 3).

        All of it for the paper's two. A ``cw-low`` arm past its riser is aimed at the object
        and gives way where it would run into it (the planner's compliance), so only the
        riser must clear it.
        """
        config = self.initial_config(spec)
        return config[:1] if self.direction == "cw-low" else config

    def to_dict(self):
        return {"index": self.index, "tilt": self.tilt, "normal": self.normal.tolist(),
                "direction": self.direction}


def wrapping_planes(spec: RobotSpec, count=DEFAULT_PLANE_COUNT, tilt_range=DEFAULT_TILT_RANGE,
                    directions=DIRECTIONS):
    """The default wrap set: ``count`` tilts evenly over ``tilt_range``, each in every direction.

    Parameters
    ----------
    spec : RobotSpec
    count : int
        Number of planes (tilts). The default 6 tilts x 2 directions give the paper's 12 wraps.
    tilt_range : tuple of float
        (min, max) tilt in rad, within [0, pi/2].
    directions : sequence of str
        Subset of :data:`ALL_DIRECTIONS`; the paper's two by default.

    Returns
    -------
    wraps : list of WrapPlane
        Ordered by plane index, then direction.
    """
    lo, hi = (float(v) for v in tilt_range)
    if not (isinstance(count, int) and count >= 1):
        raise ConfigError(f"plane count must be a positive integer, got {count!r}")
    if not 0.0 <= lo <= hi <= math.pi / 2 or (count > 1 and lo == hi):
        raise ConfigError(f"tilt range must satisfy 0 <= min < max <= pi/2 (rad), got {tilt_range}")
    directions = list(directions)
    bad = [d for d in directions if d not in ALL_DIRECTIONS]
    if bad or not directions or len(set(directions)) < len(directions):
        raise ConfigError(f"wrap directions must be distinct, among {', '.join(ALL_DIRECTIONS)}; "
                          f"got {', '.join(map(str, directions)) or 'none'}")
    tilts = np.linspace(lo, hi, count) if count > 1 else np.array([0.5 * (lo + hi)])
    base = spec.base
    return [WrapPlane(i, float(t), d, base) for i, t in enumerate(tilts) for d in directions]


def _region_tilts(spec, region, spacing):
    """Tilt range (rad) and plane count of :func:`planes_for_region`; see its docstring."""
    region = check_region(region)
    if not (isinstance(spacing, int | float) and math.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"plane spacing must be a positive number (m), got {spacing!r}")
    corners = np.stack(np.meshgrid(*region, indexing="ij"), axis=-1).reshape(-1, 3)
    # Base-frame coordinates; columns: across the table (y), up (z), along the base axis.
    local = (corners - spec.base[:3, 3]) @ spec.base[:3, :3]
    y_min, y_far = local[:, 0].min(), local[:, 0].max()
    z_max = local[:, 1].max()
    if y_far <= 0.0 or z_max <= 0.0:
        raise ConfigError(f"region {region.tolist()} must reach above the table (z > 0) on the "
                          f"wrapping side of the base axis (y > 0); move or enlarge it")
    lo = math.atan(LOW_PLANE_HEIGHT / y_far)
    hi = min(math.atan(z_max / max(y_min, AXIS_CLEARANCE)), MAX_REGION_TILT)
    if hi < lo:
        raise ConfigError(f"region {region.tolist()} is too low for wrapping planes (its top "
                          f"edge lies under the plane {LOW_PLANE_HEIGHT} m above the table at "
                          f"its far side); raise its top")
    rho_max = math.hypot(np.abs(local[:, 0]).max(), z_max)
    count = math.ceil((hi - lo) * rho_max / spacing - 1e-9) + 1
    return lo, hi, count


def planes_for_region(spec: RobotSpec, region, spacing=PLANE_SPACING, directions=DIRECTIONS,
                      count=None):
    """Wrapping planes that cover a query region, from the table plane up (paper Fig. 4).

    With y the distance from the base axis across the table and z the height (the region's
    corners in the base frame; world y, z for the default base tangent +x):

    - lowest tilt: the plane :data:`LOW_PLANE_HEIGHT` (1 cm) above the table at the region's far
      side, ``alpha_lo = atan(0.01 / y_max)``;
    - highest tilt: the plane through the region's top edge, its near edge counted at least
      :data:`AXIS_CLEARANCE` (2 cm) from the axis,
      ``alpha_hi = min(atan(z_max / max(y_min, 0.02)), 85 deg)``;
    - count: the fewest evenly spaced tilts whose planes are at most ``spacing`` apart at the
      region's farthest point from the axis, ``rho_max = hypot(max |y|, z_max)``:
      ``n = ceil((alpha_hi - alpha_lo) * rho_max / spacing) + 1``.

    So every point of the region between the lowest and highest plane lies within
    ``spacing / 2`` of a plane. With the default spacing (0.035 m):

    - paper region [[0, 0.1], [0, 0.1], [0, 0.08]]: tilts 5.71 to 75.96 deg, rho_max 0.128 m,
      6 tilts (14.05 deg apart; 12 wraps, the paper's count);
    - workspace [[0, 0.2], [0, 0.2], [0, 0.3]]: tilts 2.86 to 85 deg (capped; atan 15 =
      86.2 deg), rho_max 0.361 m, 16 tilts (5.48 deg, 3.45 cm apart at rho_max; 32 wraps).

    Parameters
    ----------
    spec : RobotSpec
    region : array-like, shape (3, 2)
        Query region, rows (min, max) of x, y, z in the world (m).
    spacing : float
        Largest gap between adjacent planes at ``rho_max`` (m).
    directions : sequence of str
        Subset of :data:`ALL_DIRECTIONS`; the paper's two by default.
    count : int, optional
        Number of tilts over the same range instead of the one from ``spacing``.

    Returns
    -------
    wraps : list of WrapPlane
        Indexed by tilt from the table up, each tilt in every direction (as
        :func:`wrapping_planes`, which takes an explicit count and tilt range instead).

    Raises
    ------
    ConfigError
        If ``spacing`` is not positive, or the region does not reach above the table on the
        wrapping side of the base axis. ``ValueError`` for a malformed region.
    """
    lo, hi, n = _region_tilts(spec, region, spacing)
    count = n if count is None else count
    if count == 1:  # a single tilt: wrapping_planes takes the middle of the range
        return wrapping_planes(spec, 1, (lo, lo), directions)
    return wrapping_planes(spec, count, (lo, hi), directions)
