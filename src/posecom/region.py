"""The query region: the axis-aligned box known to hold the object (paper section 3.3)."""

import numpy as np

#: The paper's query region [0, 1] x [0, 1] x [0, 0.8] dm, in metres; rows are (min, max) per axis.
DEFAULT_REGION = np.array([[0.0, 0.10], [0.0, 0.10], [0.0, 0.08]])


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
