"""The query region: the axis-aligned box known to hold the object (paper section 3.3).

The region is part of the setup, as a real robot's user knows it: where the object was put on
the table beside the arm. It is never computed from the object: the estimator knows what a real
robot's user knows, not the object's bounds (docs/estimation.md, "The query region"). Two boxes
are named:

- ``workspace`` (the default): 0.2 x 0.2 x 0.3 m beside the arm, x, y in [0, 0.2], z in
  [0, 0.3]. It holds what people bring to a tabletop arm of this size (reach 0.6 m): bottles up
  to 25 cm tall with 5 cm of headroom, boxes up to 15 x 15 cm placed 2 cm from the base axis.
- ``paper``: the paper's [0, 1] x [0, 1] x [0, 0.8] dm, for its tables (objects of <= 7.5 cm).

Any other box is given as six numbers (xmin, xmax, ymin, ymax, zmin, zmax), metres.
"""

import numpy as np

#: The paper's query region [0, 1] x [0, 1] x [0, 0.8] dm, in metres; rows are (min, max) per axis.
PAPER_REGION = np.array([[0.0, 0.10], [0.0, 0.10], [0.0, 0.08]])

#: The default workspace box of a session (m): see the module docstring.
WORKSPACE_REGION = np.array([[0.0, 0.20], [0.0, 0.20], [0.0, 0.30]])

#: Default of the low-level functions that take a region (grids, fits to a box); a session's
#: default is :data:`WORKSPACE_REGION`.
DEFAULT_REGION = PAPER_REGION

#: The regions known by name (``posecom run --region NAME``).
NAMED_REGIONS = {"workspace": WORKSPACE_REGION, "paper": PAPER_REGION}
DEFAULT_REGION_NAME = "workspace"


def check_region(region, name="region"):
    """Return ``region`` as a (3, 2) float array of (min, max) rows with min < max.

    Raises
    ------
    ValueError
        If the shape is not (3, 2), a value is not finite or a row is empty.
    """
    region = np.asarray(region, dtype=np.float64)
    if region.shape != (3, 2):
        raise ValueError(f"Expected {name} of shape (3, 2), got {region.shape}")
    if not np.all(np.isfinite(region)):
        raise ValueError(f"Expected finite values in {name}, got NaN or inf")
    if np.any(region[:, 1] <= region[:, 0]):
        raise ValueError(f"Expected {name} rows (min, max) with min < max, got {region.tolist()}")
    return region


def resolve_region(region=None, name="region"):
    """A region from a name, six numbers, a (3, 2) array, or None (the default workspace).

    Parameters
    ----------
    region : None, str or array-like
        ``None``: :data:`WORKSPACE_REGION`; a name of :data:`NAMED_REGIONS`; a string of six
        numbers separated by commas or spaces, or any array of six numbers, read as
        (xmin, xmax, ymin, ymax, zmin, zmax) in metres.

    Returns
    -------
    ndarray, shape (3, 2)

    Raises
    ------
    ValueError
        For an unknown name, a wrong count of numbers, or a box that is empty.
    """
    if region is None:
        return WORKSPACE_REGION.copy()
    if isinstance(region, str):
        text = region.strip()
        if text in NAMED_REGIONS:
            return NAMED_REGIONS[text].copy()
        try:
            region = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            raise ValueError(f"{name} must be one of {', '.join(NAMED_REGIONS)} or six numbers "
                             f"XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX (m), got {text!r}") from None
    values = np.asarray(region, dtype=np.float64)
    if values.size != 6:
        raise ValueError(f"{name} must be six numbers XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX (m), got "
                         f"{values.size}")
    box = values.reshape(3, 2)
    empty = [(axis, lo, hi) for axis, (lo, hi) in zip("xyz", box, strict=True) if not lo < hi]
    if empty and np.all(np.isfinite(box)):
        axis, lo, hi = empty[0]
        raise ValueError(f"{name} {','.join(f'{v:g}' for v in values)}: each axis needs min < max "
                         f"({axis} from {lo:g} to {hi:g}); give XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX (m)")
    return check_region(box, name)


def region_name(region):
    """The name of a region if it is a named one, else None."""
    region = np.asarray(region, float)
    for key, value in NAMED_REGIONS.items():
        if region.shape == value.shape and np.allclose(region, value, rtol=0, atol=1e-12):
            return key
    return None
