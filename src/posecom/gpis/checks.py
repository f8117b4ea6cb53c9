"""Physical checks of the wraps the estimator is given, recorded or told one at a time.

The same rules for ``posecom estimate``'s reader (:mod:`posecom.io.recorded`) and for
:meth:`posecom.session.engine.Explorer.tell`: a bad reading is refused, with the wrap and the
field named, before it enters T (docs/reliability.md).
"""

import warnings

import numpy as np

from ..errors import DataError, DataWarning

#: Contact normals point out of the object: a contact's normal points away from the centre of
#: its wrap's contacts for at least this share of all decided contacts, or the normals are
#: refused as pointing inward (:func:`check_outward_normals`; on the simulated wraps of the 6
#: built-in and 24 generality objects the share was 0.87-1.00 a session; flipped, it is
#: 0.00-0.13). Wraps of fewer than 3 contacts, and sets of fewer than
#: :data:`MIN_OUTWARD_CONTACTS` decided contacts, are not judged.
OUTWARD_SHARE = 0.5
MIN_OUTWARD_CONTACTS = 10
#: The same of one wrap's own contacts, about their median (:func:`warn_inward_wrap`): a
#: wrap across a concave side has fewer outward, and on the 1,217 simulated wraps of 10 or more
#: decided contacts of 42 objects (the built-ins on both regions, the generality set, held-out
#: draw 1) the lowest share was 0.20 (pb_rand_827), the next 0.25 and 0.26: half of the
#: lowest. A wrap that points mostly outward, flipped, falls below it.
OUTWARD_WRAP_SHARE = 0.1
#: Judged wraps in a row, each with its normals inward by that rule, that ``tell`` refuses
#: the last of (:func:`check_inward_run`). One simulated wrap since had them so, alone among
#: wraps 0.80-1.00 outward (pb_rand_916's 5cw-low, held-out draw 12); flipped, all are.
INWARD_RUN = 3
#: A contact's normal decides its side where its component along the contact's offset from
#: the wrap's centre exceeds this share of the wrap's RMS spread (m / m).
OUTWARD_TOLERANCE = 1e-3

#: A wrap's contacts lie on its plane, within the arm's radius (the backbone is on the plane,
#: the surface it touches a radius away); a median distance beyond this (m) says the plane
#: recorded is not the one the wrap was made on. On the simulated wraps above the largest
#: median was 3.0 mm; a real arm also bends out of its plane under load.
MAX_OFF_PLANE = 0.03

#: Tolerance on the norm of a unit vector (the reader's and ``tell``'s).
UNIT_TOLERANCE = 1e-3
#: Angle (deg) between a wrap's plane normal and that of the candidate (or the wrap set's
#: plane) it is given as, above which a warning says it may be another plane's wrap.
PLANE_ANGLE_TOLERANCE = 1.0
#: Distance (m) of a wrap's plane from the plane of the candidate it is given as (both through
#: the base point on a fixed base), above which the same warning says so: what a 1 deg turn
#: moves a point 10 cm out, 1.7 mm, rounded up.
PLANE_OFFSET_TOLERANCE = 0.002


def plane_angle(normal, other):
    """Angle (deg) between two planes of unit normals ``normal`` and ``other`` (0-90)."""
    cos = abs(float(np.dot(normal, other)))
    return float(np.degrees(np.arccos(min(1.0, cos))))


def normal_tilt(normal):
    """A plane's tilt (rad) from the table, 0 to pi/2, from its unit ``normal``: the angle of
    the normal from the vertical."""
    return float(np.arccos(min(1.0, abs(float(np.asarray(normal, float)[2])))))


def plane_mismatch(candidate, normal, point):
    """How a wrap's plane (unit ``normal``, a ``point`` on it, m) differs from that of
    ``candidate`` (a CandidatePlane): ``"12.0 deg"`` or ``"14.1 cm"`` (its point's distance
    from the candidate's plane), or ``""`` within :data:`PLANE_ANGLE_TOLERANCE` and
    :data:`PLANE_OFFSET_TOLERANCE`."""
    angle = plane_angle(candidate.normal, normal)
    if angle > PLANE_ANGLE_TOLERANCE:
        return f"{angle:.1f} deg"
    offset = abs(float(np.dot(candidate.normal, np.subtract(point, candidate.point))))
    return f"{100 * offset:.1f} cm" if offset > PLANE_OFFSET_TOLERANCE else ""


def warn_other_plane(candidate, observation):
    """A DataWarning if ``observation``'s plane is not that of the candidate it is told as
    (:func:`plane_mismatch`; its points are used as they are; its label may be wrong)."""
    off = plane_mismatch(candidate, observation.plane_normal, observation.plane_point)
    if off:
        warnings.warn(f"the wrap told as plane {candidate.key}: its plane is {off} from that "
                      f"candidate's; tell it as the plane it was made on", DataWarning,
                      stacklevel=4)


def _outward(points, normals, centre=np.mean):
    """(outward, decided) contacts of one wrap (0, 0 when it cannot be judged), about the
    ``centre`` of its contacts (the mean, or the median: one stray point cannot move it)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 3:
        return 0, 0
    offset = p - centre(p, axis=0)
    spread = float(np.sqrt((offset ** 2).sum(axis=1).mean()))
    if spread < 1e-6:  # every contact at one point (m): no side to take
        return 0, 0
    along = np.einsum("ij,ij->i", np.asarray(normals, float).reshape(-1, 3), offset)
    decided = np.abs(along) > OUTWARD_TOLERANCE * spread
    return int((along[decided] > 0).sum()), int(decided.sum())


def check_outward_normals(wraps, source="the recorded wraps"):
    """Refuse contact normals that point into the object (:data:`OUTWARD_SHARE` of all).

    A whole-arm wrap surrounds the object's cross-section, so an outward normal points away
    from the centre of its wrap's contacts except where the section is concave; flipped
    normals put the points "above" the surface inside the object and the estimate inside out.

    Parameters
    ----------
    wraps : iterable of (points, normals)
        Each wrap's contact points and unit normals, array-likes of shape (k, 3) (m).
    source : str
        What the wraps are, for the message.

    Raises
    ------
    DataError
        When fewer than :data:`OUTWARD_SHARE` of the decided contacts point away from their
        wrap's centre (with :data:`MIN_OUTWARD_CONTACTS` or more decided in all). A contact
        is decided where its normal's component along the offset from the centre exceeds
        :data:`OUTWARD_TOLERANCE` of the wrap's spread: contacts on one flat face (a partial
        wrap across a box top) or at one point say nothing.
    """
    counts = [_outward(p, n) for p, n in wraps]
    outward, total = sum(c[0] for c in counts), sum(c[1] for c in counts)
    if total >= MIN_OUTWARD_CONTACTS and outward < OUTWARD_SHARE * total:
        raise DataError(f"{source}: {total - outward} of {total} contact normals point into "
                        f"the object (toward the middle of their wrap's contacts): {_FLIP}")


def _inward(points, normals):
    """(inward, outward, decided) of one wrap about its contacts' median: inward when of its
    contacts decided (:func:`check_outward_normals`), :data:`MIN_OUTWARD_CONTACTS` or more,
    fewer than :data:`OUTWARD_WRAP_SHARE` point outward; None for a wrap too small to judge."""
    out, decided = _outward(points, normals, np.median)
    if decided < MIN_OUTWARD_CONTACTS:
        return None
    return out < OUTWARD_WRAP_SHARE * decided, out, decided


def inward_wrap(points, normals):
    """Whether one wrap's normals seem to point into the object (:func:`_inward`)."""
    judged = _inward(points, normals)
    return judged is not None and judged[0]


def warn_inward_wrap(points, normals, name):
    """A DataWarning for one wrap whose normals seem to point into the object
    (:func:`inward_wrap`). A warning, not an error: a wrap that touched only a concave side
    (the inside of a ring) has its true normals so."""
    judged = _inward(points, normals)
    if judged is not None and judged[0]:
        _, out, decided = judged
        warnings.warn(f"{name}: {decided - out} of its {decided} contact normals point into "
                      f"the object (toward the middle of its contacts): if the wrap did not "
                      f"touch only a concave side, {_FLIP} in that wrap", DataWarning,
                      stacklevel=4)


def check_inward_run(told, observation):
    """Refuse ``observation`` if it and the :data:`INWARD_RUN` - 1 wraps with contacts told
    before it (``told``, WrapObservations; those judged by :func:`inward_wrap`) all have their
    normals pointing inward: the normals are flipped, not the sides concave.

    Raises
    ------
    DataError
        Naming the wraps, what to do, and how to start again from the corrected wraps.
    """
    if not inward_wrap(observation.contact_points, observation.contact_normals):
        return  # the wrap told is not inward (or not judged): no run ends with it
    run = [observation]
    for o in reversed(told):  # back to the last INWARD_RUN - 1 judged wraps
        if len(run) == INWARD_RUN:
            break
        judged = _inward(o.contact_points, o.contact_normals)
        if judged is None:
            continue
        if not judged[0]:
            return
        run.insert(0, o)
    if len(run) == INWARD_RUN:
        planes = ", ".join(o.key for o in run)
        raise DataError(f"the wraps of planes {planes}: in each, most contact normals point "
                        f"into the object: {_FLIP}; this wrap is not taken, and the wraps "
                        f"told before stay: start again from the corrected wraps "
                        f"(Explorer.from_recorded)")


_FLIP = "a normal must point out of the object, toward the arm; flip their sign"


def check_on_plane(points, plane_point, plane_normal, name):
    """Refuse a wrap whose contacts lie off its plane (median distance > MAX_OFF_PLANE)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if not len(p):
        return
    off = float(np.median(np.abs((p - np.asarray(plane_point, float))
                                 @ np.asarray(plane_normal, float))))
    if off > MAX_OFF_PLANE:
        raise DataError(f"{name}: its contacts lie {off * 100:.1f} cm from its plane (median; "
                        f"at most {MAX_OFF_PLANE * 100:g} cm, the arm lies on the plane): the "
                        f"plane's point and normal are not those of the wrap; record the plane "
                        f"the wrap was made on (m, unit normal)")


def first_bad_row(rows, unit):
    """(index, problem) of the first row (k, 3) not finite (or, if ``unit``, not unit);
    (None, None) if every row is good."""
    try:
        rows = np.asarray(rows, dtype=float).reshape(-1, 3)
    except OverflowError:  # an integer beyond float64 (JSON allows any)
        rows = np.array([[float(v) if abs(v) < 1e308 else np.inf for v in r] for r in rows])
    finite = np.isfinite(rows).all(axis=1)
    norm = np.linalg.norm(np.where(finite[:, None], rows, 0.0), axis=1)
    bad = ~finite | (unit & (np.abs(norm - 1.0) > UNIT_TOLERANCE))
    if not bad.any():
        return None, None
    i = int(np.argmax(bad))
    if not finite[i]:
        v = rows[i][~np.isfinite(rows[i])][0]
        return i, "NaN" if np.isnan(v) else ("inf" if v > 0 else "-inf")
    return i, "zero vector" if norm[i] < 1e-12 else f"not a unit vector (norm {norm[i]:.4g})"


def check_observation(observation, source="the wrap told", told=()):
    """Refuse a :class:`~posecom.gpis.data.WrapObservation` that is not a physical wrap.

    Shapes, finite values, unit normals and contacts on the wrap's plane (a DataError naming
    the field and the row); normals that point into the object (a DataWarning,
    :func:`warn_inward_wrap`; a DataError for the third wrap in a row so, with the wraps
    ``told`` before it: :func:`check_inward_run`).

    Raises
    ------
    DataError
    """
    check_fields(observation, source)
    check_on_plane(observation.contact_points, observation.plane_point,
                   observation.plane_normal, f"{source} (plane {observation.key})")
    check_inward_run(told, observation)
    warn_inward_wrap(observation.contact_points, observation.contact_normals,
                     f"{source} (plane {observation.key})")


def check_fields(observation, source="the wrap"):
    """Refuse a WrapObservation's arrays of the wrong shape, not finite, or normals not of unit
    length, and contact points without one normal each (a DataError naming the field)."""
    fields = (("plane_point", False), ("plane_normal", True), ("contact_points", False),
              ("contact_normals", True), ("arm_points", False), ("swept_points", False))
    for field, unit in fields:
        value = np.asarray(getattr(observation, field), dtype=float)
        if value.ndim not in (1, 2) or value.shape[-1] != 3 or (
                field.startswith("plane") and value.shape != (3,)):
            raise DataError(f"{source}: {field} has shape {value.shape}; expected "
                            f"{'(3,)' if field.startswith('plane') else '(k, 3)'} (m)")
        i, problem = first_bad_row(value, unit)
        if problem:
            row = "" if field.startswith("plane") else f"[{i}]"
            raise DataError(f"{source}: {field}{row}: {problem}; a wrap's points are finite "
                            f"(m) and its normals unit vectors")
    k = (len(np.reshape(observation.contact_points, (-1, 3))),
         len(np.reshape(observation.contact_normals, (-1, 3))))
    if k[0] != k[1]:
        raise DataError(f"{source}: {k[0]} contact points but {k[1]} contact normals; give "
                        f"one normal per contact")
