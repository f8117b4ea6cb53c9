"""When a scalable GPIS keeps its hyperparameters between fits (an incremental update).

:class:`~posecom.gpis.local.LocalGPIS` and :class:`~posecom.gpis.sparse.SparseGPIS` given a
previous fit of their own kind as ``warm_start`` keep its hyperparameters, and what was built
at them, while the new rows are that fit's rows and a few more; other data are a new fit.
"""

import numpy as np

#: A warm fit re-optimises the hyperparameters once T has grown by this factor since they were
#: last optimised (doubling would leave them stale on a T that grows a few percent a wrap).
REOPTIMISE_GROWTH = 1.25
#: ...and only while T holds this share of the rows the previous model was fitted on (an
#: incremental update: a wrap drops 0.5-1 % of them, generated points a new contact
#: contradicts); other data are a new fit.
INCREMENTAL_SHARE = 0.9


def kept_schedule(previous, X):
    """Whether a fit of rows ``X`` keeps the hyperparameters of ``previous`` (a fitted
    LocalGPIS or SparseGPIS, or None): T has grown by less than :data:`REOPTIMISE_GROWTH`
    since they were optimised and holds :data:`INCREMENTAL_SHARE` of its rows."""
    if previous is None or len(X) >= REOPTIMISE_GROWTH * previous.optimised_at_:
        return False
    row = np.dtype((np.void, 3 * np.dtype(np.float64).itemsize))
    old = np.ascontiguousarray(previous.X_train_, dtype=np.float64).view(row).ravel()
    new = np.ascontiguousarray(X, dtype=np.float64).view(row).ravel()
    return len(old) > 0 and np.isin(old, new).mean() >= INCREMENTAL_SHARE

