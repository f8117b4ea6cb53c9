"""Robot specification (sections, bounds, skin) and its presets; TOML loading.

All values in SI units. ``paper`` holds the paper's literal numbers (section 4): 3 sections,
width 0.5 cm, s in [2, 15] cm, kappa in [0, 0.1] cm^-1 = [0, 10] m^-1. With kappa <= 10 m^-1 the
tightest bend has a 10 cm radius, wider than the objects themselves, so the paper preset cannot
close a wrap around them; ``default`` raises kappa_max to 1 cm^-1 and adds a fourth section
(see docs/robot.md for the measurements).
"""

import dataclasses
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np

from ..errors import ConfigError, PosecomWarning


def base_pose(tangent=(1.0, 0.0, 0.0), origin=(0.0, 0.0, 0.0)):
    """Base frame whose local z is the (horizontal) base tangent and local x lies in the table.

    Local x = z_world x tangent (the table side where alpha = 0 points), local y = tangent x
    local x (up). With the default tangent +x, local x = +y and local y = +z, so a wrapping
    plane of tilt alpha bends toward (cos alpha, sin alpha, 0) of the base frame.

    Parameters
    ----------
    tangent : array-like, shape (3,)
        Horizontal direction of the first section at the base.
    origin : array-like, shape (3,)
        Base point in the world.

    Returns
    -------
    base : ndarray, shape (4, 4)
    """
    t = np.asarray(tangent, float)
    if t.shape != (3,) or not np.all(np.isfinite(t)) or np.linalg.norm(t[:2]) < 1e-9 \
            or abs(t[2]) > 1e-9 * np.linalg.norm(t):
        raise ConfigError(f"base_tangent must be a horizontal 3-vector (z = 0), got {tangent}")
    z = t / np.linalg.norm(t)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    base = np.eye(4)
    base[:3, 0], base[:3, 1], base[:3, 2], base[:3, 3] = x, y, z, origin
    return base


#: Plausible sizes of a tabletop continuum arm: field -> (low, high, unit, the range in words).
#: Generous (the presets use radius 2.5 mm, sections 2-15 cm, kappa_max 10-100 1/m, arm points
#: every 2 cm): they are there to refuse a robot file written in other units, not to judge a
#: design.
PLAUSIBLE = {
    "radius": (5e-4, 0.05, "m", "0.5 mm to 5 cm"),
    "s_min": (1e-3, 1.0, "m", "1 mm to 1 m"),
    "s_max": (0.01, 1.0, "m", "1 cm to 1 m"),
    "kappa_max": (0.1, 1000.0, "1/m", "tightest bend radii 10 m to 1 mm"),
    "arm_point_spacing": (1e-3, 0.2, "m", "1 mm to 20 cm"),
}


def _unit_hint(key, value):
    """The likely cause of an implausible ``value`` of the field ``key``."""
    if key == "kappa_max":
        bend = 1.0 / value
        bend = f"{bend:.3g} m" if bend >= 1.0 else f"{1e3 * bend:.3g} mm"
        return (f"it allows bends of {bend} radius; kappa is 1 / bend radius in 1/m "
                f"(1 cm^-1 = 100 1/m)")
    low, high = PLAUSIBLE[key][:2]
    guesses = [f"{unit} ({value * factor:g} m)" for unit, factor in
               (("millimetres", 1e-3), ("centimetres", 1e-2)) if low <= value * factor <= high]
    return "the robot file's lengths are in metres" + (
        f": was it in {' or '.join(guesses)}?" if guesses else "")


def _implausible(spec):
    """One message for each size of ``spec`` outside :data:`PLAUSIBLE`."""
    problems = []
    for key, (low, high, unit, words) in PLAUSIBLE.items():
        value = getattr(spec, key)
        if not low <= value <= high:
            problems.append(f"{key} {value:g} {unit} is not a continuum arm's (plausible "
                            f"{low:g} to {high:g} {unit}, {words}); {_unit_hint(key, value)}")
    return problems


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """A continuum arm of ``n_sections`` constant-curvature sections covered by a tactile skin.

    Parameters
    ----------
    n_sections : int
        Number of sections n.
    radius : float
        Arm radius (m): half the section width.
    s_min, s_max : float
        Bounds on each section's length (m).
    kappa_max : float
        Upper bound on curvature (1/m); the lower bound is 0.
    phi_min, phi_max : float
        Bounds on orientation (rad), the paper's [-pi, pi]. The wrap planner does not enforce
        narrower ones (each section bends where its wrapping plane needs); giving them is a
        warning.
    taxel_spacing : float
        Distance between taxels along the backbone (m).
    contact_tolerance : float
        A taxel touches within radius + tolerance of the surface; closer than radius - tolerance
        is penetration (m).
    arm_point_spacing : float
        Spacing of the arm points sampled on the final wrap's backbone (m).
    base_tangent : tuple of float
        Horizontal direction of the arm at its base (the base point is the world origin).
    name : str
        Preset name or ``"custom"``.

    Raises
    ------
    ConfigError
        On a value out of range. Besides the hard limits (positive, ``s_min < s_max``,
        ``contact_tolerance < radius``), the sizes must be plausible for a tabletop continuum
        arm (:data:`PLAUSIBLE`), so that a file in millimetres or centimetres is refused:
        radius 0.5 mm to 5 cm, s_min 1 mm to 1 m, s_max 1 cm to 1 m, kappa_max 0.1 to
        1000 1/m (tightest bend radii 10 m to 1 mm) and below 1 / radius, arm_point_spacing
        1 mm to 20 cm.
        taxel_spacing is bounded above by ``2 * radius + 0.01`` and below by the training-point
        budget (:func:`posecom.budget.check_taxels`).
    """

    n_sections: int = 4
    radius: float = 0.0025
    s_min: float = 0.02
    s_max: float = 0.15
    kappa_max: float = 100.0
    phi_min: float = -math.pi
    phi_max: float = math.pi
    taxel_spacing: float = 0.002
    contact_tolerance: float = 0.0005
    arm_point_spacing: float = 0.02
    base_tangent: tuple = (1.0, 0.0, 0.0)
    name: str = "custom"

    def __post_init__(self):
        object.__setattr__(self, "base_tangent", tuple(float(v) for v in self.base_tangent))
        problems = []
        if not (isinstance(self.n_sections, int) and not isinstance(self.n_sections, bool)
                and 1 <= self.n_sections <= 20):
            problems.append(f"n_sections must be an integer in [1, 20], got {self.n_sections!r}")
        for key in ("radius", "s_min", "s_max", "kappa_max", "taxel_spacing",
                    "contact_tolerance", "arm_point_spacing"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0):  # true is an int to Python
                problems.append(f"{key} must be a positive number (SI units), got {value!r}")
        if not isinstance(self.name, str):
            problems.append(f"name must be a string, got {self.name!r}")
        if problems:
            raise ConfigError("; ".join(problems))
        problems = _implausible(self)
        plausible = not problems  # then a bend within the arm is its own error, not units
        if self.s_min >= self.s_max:
            problems.append(f"s_min ({self.s_min}) must be below s_max ({self.s_max})")
        if self.contact_tolerance >= self.radius:
            problems.append(f"contact_tolerance ({self.contact_tolerance}) must be below the "
                            f"radius ({self.radius})")
        if plausible and self.kappa_max * self.radius >= 1.0:  # its inner side would fold
            problems.append(f"kappa_max {self.kappa_max:g} 1/m bends the arm to a radius of "
                            f"{1e3 / self.kappa_max:.3g} mm, within its own radius "
                            f"{1e3 * self.radius:.3g} mm; give kappa_max below 1 / radius")
        if not -math.pi <= self.phi_min < self.phi_max <= math.pi:
            problems.append("phi bounds must satisfy -pi <= phi_min < phi_max <= pi")
        elif (self.phi_min, self.phi_max) != (-math.pi, math.pi):
            warnings.warn(f"phi_min {self.phi_min:g} and phi_max {self.phi_max:g} rad are not "
                          f"enforced by the wrap planner: its wraps bend each section where the "
                          f"plane needs (-pi to pi)", PosecomWarning, stacklevel=3)
        if self.taxel_spacing > 2 * self.radius + 0.01:
            problems.append(f"taxel_spacing ({self.taxel_spacing} m) is too coarse to sense "
                            "contacts reliably; use at most 2 * radius + 0.01")
        if problems:
            raise ConfigError("; ".join(problems))
        base_pose(self.base_tangent)  # validates the tangent

    @property
    def base(self):
        """Base pose (4, 4) in the world."""
        return base_pose(self.base_tangent)

    @property
    def reach(self):
        """Longest arm (m): n * s_max."""
        return self.n_sections * self.s_max

    def to_dict(self):
        """JSON-ready dict; includes the base pose as a 4x4 list."""
        d = dataclasses.asdict(self)
        d["base_tangent"] = list(self.base_tangent)
        d["base"] = self.base.tolist()
        return d

    def replace(self, **changes):
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)


PRESETS = {
    # The paper's literal numbers (section 4).
    "paper": RobotSpec(n_sections=3, radius=0.0025, s_min=0.02, s_max=0.15, kappa_max=10.0,
                       name="paper"),
    # What closes wraps on the six objects (docs/robot.md): curvature up to 1 cm^-1 and a
    # fourth section (a cw wrap spends its first section curling up beside the base).
    "default": RobotSpec(n_sections=4, radius=0.0025, s_min=0.02, s_max=0.15, kappa_max=100.0,
                         name="default"),
    # The default arm with a dense skin: taxels every 1 mm (docs/scale.md, "Dense sessions").
    "dense": RobotSpec(n_sections=4, radius=0.0025, s_min=0.02, s_max=0.15, kappa_max=100.0,
                       taxel_spacing=0.001, name="dense"),
}


def get_preset(name):
    """The preset ``name`` (``paper``, ``default`` or ``dense``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown robot preset {name!r}; choose one of "
                          f"{', '.join(PRESETS)}") from None


_FIELDS = {f.name for f in dataclasses.fields(RobotSpec)}


def spec_from_dict(values, source="robot spec", extra_keys="refuse"):
    """Build a RobotSpec from a mapping: an optional ``preset`` key, then overrides.

    ``extra_keys`` is what a key that is not a field does: ``"refuse"`` (a config file: a
    misspelt field), or ``"warn"`` (a data file's ``robot`` block, where a robot may record
    its own keys: docs/wraps-json.md). A ``base`` (to_dict writes it) must be the pose that
    ``base_tangent`` gives, at the world origin: data in another frame would otherwise be
    read as in the base's.

    Raises
    ------
    ConfigError
        On an unknown key (``extra_keys="refuse"``), a base elsewhere or a value out of range;
        the message names the key and the source.
    """
    values = dict(values)
    base = values.pop("base", None)  # written by to_dict; derived from base_tangent
    preset = values.pop("preset", "default")
    unknown = sorted(set(values) - _FIELDS)
    if unknown and extra_keys == "refuse":
        raise ConfigError(f"{source}: unknown key(s) {', '.join(unknown)}; valid keys: "
                          f"preset, base, {', '.join(sorted(_FIELDS))}")
    if unknown:
        warnings.warn(f"{source}: {', '.join(unknown)}: not a field posecom reads; "
                      f"ignored", PosecomWarning, stacklevel=2)
    values = {k: v for k, v in values.items() if k in _FIELDS}
    values.setdefault("name", "custom" if values else preset)
    try:
        spec = get_preset(preset).replace(**values)
    except (ConfigError, TypeError) as err:
        raise ConfigError(f"{source}: {err}") from None
    _check_base(base, spec, source)
    return spec


def _check_base(base, spec, source):
    """Refuse a recorded ``base`` that is not the spec's (the world origin, ``base_tangent``)."""
    if base is None:
        return
    try:
        given = np.asarray(base, dtype=np.float64)
    except (TypeError, ValueError):
        given = np.zeros(0)
    if given.shape != (4, 4) or not np.allclose(given, spec.base, atol=BASE_TOLERANCE):
        raise ConfigError(
            f"{source}: base is not the pose base_tangent {list(spec.base_tangent)} gives: the "
            f"robot's base is the world origin (docs/wraps-json.md); express the data in the "
            f"base's frame (points x' = R^T (x - t) with the base's R, t) and drop 'base' or "
            f"write the one posecom wrote")


#: How far (m, and in each rotation entry) a recorded base may be from the spec's.
BASE_TOLERANCE = 1e-6


def load_spec(path_or_preset):
    """A preset name, or a TOML file (top-level keys or a ``[robot]`` table)."""
    if path_or_preset in PRESETS:
        return PRESETS[path_or_preset]
    path = Path(path_or_preset)
    if not path.is_file():
        raise ConfigError(f"robot config {str(path)!r} is neither a preset "
                          f"({', '.join(PRESETS)}) nor an existing TOML file")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None
    return spec_from_dict(data.get("robot", data), source=str(path))
