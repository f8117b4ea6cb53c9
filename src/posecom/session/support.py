"""How much of an estimate the contacts support: the low-confidence flag of a result.

The stopping rule (:mod:`posecom.session.stopping`) says whether the GPIS is sure along the
candidate planes; it cannot say what no wrap touched. Where the object has a concavity or a
part no plane's wrap reaches (the space under an arch, a thin bar at table height), the estimate
there is the prior mean's (the hull of the wrapped sections): a closed surface the posterior is
sure of, since the prior says so, and wrong. Such surface lies far from every contact, which
the estimator can see. So every result carries the share of its surface area farther than
:data:`UNSUPPORTED_DISTANCE` from every contact (faces on the table excluded: the robot never
touches the face the object stands on, nor the band where the estimate is closed onto it),
and a share above :data:`UNSUPPORTED_SHARE` flags it as low-confidence, whatever the stop. The
``coverage`` stopping rule does not stop on "threshold" while the share is above it: a
low-confidence result is never a claim that the shape is known (the paper's rule, ``--stop
paper``, does not look).

The constants were set on the generality set and two held-out draws and checked, unchanged,
on six more (docs/estimation.md, "Low confidence"; docs/results.md, "Held-out draws").
"""

import numpy as np

__all__ = ["UNSUPPORTED_DISTANCE", "UNSUPPORTED_SHARE", "low_confidence_reason",
           "unsupported_share"]

#: Surface farther than this (m) from every contact is the prior's guess: twice the length-scale
#: floor of the geometric priors (2 d = 1 cm), where one contact's correlation with a point has
#: fallen to exp(-2) = 0.14 of the prior variance at that floor.
UNSUPPORTED_DISTANCE = 0.02
#: A result with more of its surface area than this unsupported is flagged low-confidence: the
#: guess alone could then take the estimate's F-score (precision) below 0.95.
UNSUPPORTED_SHARE = 0.05


def unsupported_share(vertices, faces, contacts, floor=None, step=0.0, distance=None):
    """Share of an estimate's surface area farther than ``distance`` from every contact.

    Parameters
    ----------
    vertices : array-like of shape (n, 3)
        The estimate's vertices (m).
    faces : array-like of shape (k, 3)
        Its triangles (vertex indices).
    contacts : array-like of shape (c, 3)
        The contact points of the wraps (m).
    floor : float, optional
        Height (m) of the table the surface is closed on: faces whose centre is within ``step``
        of it are left out (the face the object stands on, and the band of one grid step where
        the closing joins it to the walls). None keeps every face.
    step : float
        The isosurface's grid step (m).
    distance : float, optional
        Support radius (m); :data:`UNSUPPORTED_DISTANCE` if None.

    Returns
    -------
    float
        In [0, 1]; 1.0 with no contact; NaN for an estimate with no face outside the table's
        band (nothing to support: no flag).
    """
    from scipy.spatial import cKDTree

    distance = UNSUPPORTED_DISTANCE if distance is None else float(distance)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(f):
        return float("nan")
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if floor is not None:
        area = np.where(tri[:, :, 2].mean(axis=1) <= floor + step, 0.0, area)
    total = area.sum()
    if total <= 0:
        return float("nan")
    c = np.asarray(contacts, dtype=np.float64).reshape(-1, 3)
    if not len(c):
        return 1.0
    far, _ = cKDTree(c).query(tri.mean(axis=1), distance_upper_bound=distance)
    return float(area[~np.isfinite(far)].sum() / total)


def low_confidence_reason(share, distance=None, limit=None):
    """Why a result with ``share`` unsupported (at ``distance``, :data:`UNSUPPORTED_DISTANCE`
    if None) is low-confidence: above ``limit`` (:data:`UNSUPPORTED_SHARE` if None); "" if not.
    """
    distance = UNSUPPORTED_DISTANCE if distance is None else distance
    limit = UNSUPPORTED_SHARE if limit is None else limit
    if share is None or not np.isfinite(share) or share <= limit:
        return ""
    return (f"{100 * share:.1f} % of the estimate's surface is more than {100 * distance:g} cm "
            f"from every contact: there it is the prior's guess (a concavity or a part no wrap "
            f"reached), not a measurement; more planes or a turntable (--turntable 0,180) may "
            f"reach it")
