"""Which empty wraps say their plane is empty (posecom.gpis.empty): the pencil of a plane and
the tilts of a connected object's planes, an interval."""

import numpy as np
import pytest

from posecom.gpis.data import WrapObservation
from posecom.gpis.empty import _pencil, contradicted, empty_sweeps


def _wrap(tilt, direction="ccw", touched=True, turn=0.0, axis=(0.1, 0.1)):
    """A wrap on the plane of ``tilt`` (rad) about the base axis (x through the origin), the
    whole pencil turned by ``turn`` (rad) about the vertical through ``axis`` (a turntable)."""
    c, s = np.cos(turn), np.sin(turn)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    a = np.array([*axis, 0.0])
    normal = R @ np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    point = R @ (np.zeros(3) - a) + a
    in_plane = R @ np.array([0.05, 0.04 * np.cos(tilt), 0.04 * np.sin(tilt)]) + point
    contacts = np.array([in_plane]) if touched else np.zeros((0, 3))
    return WrapObservation(0, direction, point, normal, contacts,
                           np.tile(normal, (len(contacts), 1)), np.zeros((0, 3)), True, tilt)


@pytest.mark.parametrize("turn", [0.0, 1.0, -2.5])
def test_a_planes_pencil_is_its_trace_and_its_angle_its_tilt(turn):
    keys = set()
    tilts = np.radians([3.0, 20.0, 45.0, 80.0, 90.0])
    for tilt in tilts:
        w = _wrap(tilt, turn=turn)
        for normal in (w.plane_normal, -w.plane_normal):  # a plane's normal has two signs
            key, angle = _pencil(normal, w.plane_point)
            keys.add(key)
            assert angle == pytest.approx(tilt, abs=1e-9)
    assert len(keys) == 1  # one pencil: one trace on the table
    assert _pencil((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) is None  # the table is in every pencil
    turned = _wrap(0.3, turn=turn + 1.0)
    assert _pencil(turned.plane_normal, turned.plane_point)[0] not in keys


def test_only_an_empty_sweep_between_touched_planes_of_its_pencil_is_contradicted():
    t = np.radians
    wraps = [_wrap(t(10)), _wrap(t(30), touched=False), _wrap(t(50)),
             _wrap(t(70), touched=False),                          # beyond: empty indeed
             _wrap(t(40), direction="cw-low", touched=False),      # not a sweeping direction
             _wrap(t(20), touched=False, turn=1.0)]                # another pencil (turntable)
    assert empty_sweeps(wraps) == [1, 3, 5]
    assert contradicted(wraps) == [1]
    # on a touched plane (another direction touched it), or on the lowest touched one
    assert contradicted(wraps + [_wrap(t(50), direction="cw", touched=False),
                                 _wrap(t(10), direction="cw", touched=False)]) == [1, 6, 7]
    # a touched wrap in the turned pencil on either side makes its empty one contradicted
    assert contradicted(wraps + [_wrap(t(5), turn=1.0), _wrap(t(60), turn=1.0)]) == [1, 5]
