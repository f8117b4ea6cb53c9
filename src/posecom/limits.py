"""Limits of the settings and conflicts between them, each refused with one line.

The rules (docs/reliability.md):

- a seed is an integer in [0, 2^32) (numpy's seeds are non-negative);
- ``max_wraps`` is at least ``n_initial``: the initial planes are always wrapped;
- the offset d of the generated points is positive and at most :data:`MAX_OFFSET_FRACTION`
  of the query region's smallest side: the points at +-d must stay near the surface of an
  object the region holds, and an object in the region is at most that side across (the
  default 5 mm is 6 % of the paper's 8 cm box, 2.5 % of the workspace's 20 cm). The bound
  refuses the absurd (``--offset 0.5``), it does not make a large d accurate;
- skin noise standard deviations are finite and >= 0, the normal's at most
  :data:`MAX_NORMAL_NOISE` rad;
- tilts are given in degrees on the command line, and refused in degrees:
  0 <= min < max <= 90.
"""

import math

import numpy as np

from .errors import ConfigError

#: Largest offset d as a fraction of the query region's smallest side.
MAX_OFFSET_FRACTION = 0.25
#: Largest standard deviation (rad) of the skin's normal noise: beyond, normals carry nothing.
MAX_NORMAL_NOISE = math.pi / 2
SEED_MAX = 2**32 - 1


def check_seed(seed, name="seed"):
    """Refuse a seed numpy cannot take (negative, not an integer, >= 2^32)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) \
            or not 0 <= seed <= SEED_MAX:
        raise ConfigError(f"{name} must be an integer in 0..{SEED_MAX}, got {seed!r}")


def check_max_wraps(max_wraps, n_initial):
    """Refuse a wrap limit below the number of initial planes (they are always wrapped)."""
    if max_wraps is not None and max_wraps < n_initial:
        raise ConfigError(f"max wraps ({max_wraps}) is below the initial planes ({n_initial}), "
                          f"which are always wrapped; give --max-wraps >= {n_initial} or "
                          f"--initial {max(max_wraps, 1)}")


def check_offset(offset, region):
    """Refuse an offset d that is not positive or exceeds the region's documented fraction."""
    if not (isinstance(offset, int | float) and math.isfinite(offset) and offset > 0):
        raise ConfigError(f"offset must be a positive length (m), got {offset!r}")
    side = float(np.min(np.ptp(np.asarray(region, float), axis=1)))
    if offset > MAX_OFFSET_FRACTION * side:
        raise ConfigError(f"offset {offset:g} m is more than {MAX_OFFSET_FRACTION:.0%} of the "
                          f"query region's smallest side ({side:g} m): the points at +-d would "
                          f"lie far from any object the region holds; use --offset <= "
                          f"{MAX_OFFSET_FRACTION * side:.3g} (default 0.005)")


def check_settings(settings):
    """The limits of :class:`posecom.session.settings.SessionSettings` beyond its own field
    checks."""
    check_seed(settings.seed)
    check_max_wraps(settings.max_wraps, settings.n_initial)
    check_offset(settings.offset, settings.region)
    check_table_floor(settings.region, settings.table)


def check_table_floor(region, table=True):
    """Refuse a region whose floor is below the table (z = 0, docs/conventions.md) when the
    estimator takes the floor for the table the object rests on (``table``).

    Parameters
    ----------
    region : array-like, shape (3, 2)
        The query region (m), rows (min, max).
    table : bool
        Whether the object rests on the table (:class:`SessionSettings` ``table``).

    Raises
    ------
    ConfigError
        If ``table`` and the region's floor is below z = 0; the message gives the region with
        its floor at 0.
    """
    (x0, x1), (y0, y1), (z0, z1) = region
    if table and z0 < 0.0:
        raise ConfigError(f"the query region's floor z = {z0:g} m is below the table (z = 0): "
                          f"the estimator takes the floor for the table the object rests on; "
                          f"give ZMIN 0, e.g. --region={x0:g},{x1:g},{y0:g},{y1:g},0,{z1:g}")


def check_skin_noise(position_std, normal_std):
    """Refuse skin noise that is NaN, negative or (normals) beyond :data:`MAX_NORMAL_NOISE`."""
    values = {"position std (m)": position_std, "normal std (rad)": normal_std}
    for name, value in values.items():
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"--skin-noise {name} must be a finite number >= 0, got {value}")
    if normal_std > MAX_NORMAL_NOISE:
        raise ConfigError(f"--skin-noise normal std {normal_std:g} rad is beyond "
                          f"{MAX_NORMAL_NOISE:.3g} rad (90 deg): the normals would carry no "
                          f"direction; give it in radians")


def check_tilts_degrees(tilt_min, tilt_max, count):
    """Refuse a tilt range (degrees) outside 0 <= min < max <= 90, in degrees."""
    ok = all(math.isfinite(v) for v in (tilt_min, tilt_max)) \
        and 0.0 <= tilt_min <= tilt_max <= 90.0 and (count == 1 or tilt_min < tilt_max)
    if not ok:
        raise ConfigError(f"--tilt-min and --tilt-max must satisfy 0 <= min < max <= 90 "
                          f"(degrees from the table), got {tilt_min:g} and {tilt_max:g}")


def check_wrap_choice(all_wraps, plane_index, direction, plane_count):
    """``posecom wrap``'s choice of wraps: --all, or --plane (and --direction), not both."""
    if all_wraps and plane_index is not None:
        raise ConfigError(f"give --all or --plane {plane_index}, not both")
    if not (isinstance(plane_count, int) and plane_count >= 1):
        raise ConfigError(f"--planes must be a positive integer, got {plane_count}")
    if plane_index is not None and not 0 <= plane_index < plane_count:
        raise ConfigError(f"--plane must be in 0..{plane_count - 1}, got {plane_index}")
    if not all_wraps and plane_index is None and direction is None:
        raise ConfigError("choose the wraps: --all, or --plane I (and --direction ccw|cw)")


def check_initial(n_initial, n_candidates):
    """Refuse more initial planes than the session has candidate wraps."""
    if n_initial > n_candidates:
        raise ConfigError(f"--initial {n_initial} is more than the {n_candidates} candidate "
                          f"wraps; give --initial <= {n_candidates} or more --planes")
