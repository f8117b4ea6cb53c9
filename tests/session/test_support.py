"""The low-confidence flag: the share of an estimate's surface far from every contact."""

import math

import numpy as np
import pytest
import trimesh

from posecom.session import (
    UNSUPPORTED_DISTANCE,
    UNSUPPORTED_SHARE,
    low_confidence_reason,
    unsupported_share,
)


def test_a_sphere_touched_on_its_upper_half_has_its_closed_form_share():
    # contacts cover the upper hemisphere; a point at polar angle 90 deg + delta is a chord
    # 2 R sin(delta / 2) from the equator, so the unsupported cap starts at
    # delta0 = 2 asin(d / 2 R) and holds (1 - sin delta0) / 2 of the area
    R, d = 0.05, 0.02
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=R)
    v = np.asarray(sphere.vertices)
    contacts = v[v[:, 2] >= 0]
    share = unsupported_share(v, sphere.faces, contacts, distance=d)
    delta0 = 2 * math.asin(d / (2 * R))
    assert share == pytest.approx((1 - math.sin(delta0)) / 2, abs=0.01)
    assert unsupported_share(v, sphere.faces, v) == 0.0
    assert unsupported_share(v, sphere.faces, np.zeros((0, 3))) == 1.0


def test_the_face_on_the_table_and_the_closing_band_are_left_out():
    # a 10 cm cube on the table touched all over its walls above 1 cm. With the floor: the
    # bottom face and the band within one grid step (4 mm; faces of 5 mm) are left out, and
    # the top's square farther than 2 cm from its rim is unsupported, 36 of 480 cm^2. Without:
    # the bottom's square farther than 2 cm from contacts 1 cm up adds (10 - 2 sqrt(3))^2 cm^2
    # of 600.
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, 0.005)
    v = v + [0.05, 0.05, 0.05]
    on_wall = np.any(np.isclose(v[:, :2], 0.0) | np.isclose(v[:, :2], 0.1), axis=1)
    walls = v[on_wall & (v[:, 2] > 0.01)]
    assert unsupported_share(v, f, walls, floor=0.0, step=0.004) == pytest.approx(
        36 / 480, abs=0.015)
    assert unsupported_share(v, f, walls) == pytest.approx(
        (36 + (10 - 2 * math.sqrt(3)) ** 2) / 600, abs=0.015)


def test_the_reason_names_the_share_and_the_distance():
    assert low_confidence_reason(UNSUPPORTED_SHARE) == ""
    assert low_confidence_reason(float("nan")) == "" and low_confidence_reason(None) == ""
    reason = low_confidence_reason(0.12)
    assert reason.startswith("12.0 % of the estimate's surface is more than "
                             f"{100 * UNSUPPORTED_DISTANCE:g} cm from every contact")
    assert low_confidence_reason(0.12, limit=0.2) == ""
