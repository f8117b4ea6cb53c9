import numpy as np
import pytest
import trimesh

from posecom.scene.geometry import SurfaceDistance
from posecom.sensing.skin import arm_points, contacts_from_taxels, positively_spans


def unit(deg):
    a = np.radians(np.asarray(deg, float))
    return np.column_stack([np.cos(a), np.sin(a)])


@pytest.mark.parametrize(("angles", "expected"), [
    ([0, 120, 240], True),
    ([0, 90, 180], False),        # origin on the hull boundary: not strictly inside
    ([0, 90, 180, 270], True),
    ([0, 10, 20, 170], False),    # all in one half-plane
    ([-45, 135], False),          # two directions never span the plane
    ([-55, -35, 125, 145], True),  # two opposed contact patches with spread
])
def test_positive_spanning_closed_form(angles, expected):
    assert positively_spans(unit(angles)) is expected


def test_positive_spanning_matches_hull_test():
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(0)
    for _ in range(200):
        d = unit(rng.uniform(0, 360, rng.integers(3, 7)))
        hull = ConvexHull(d)
        # Origin strictly inside iff every facet's offset is negative.
        inside = bool(np.all(hull.equations[:, 2] < -1e-9))
        assert positively_spans(d) is inside


def test_contacts_on_a_sphere(default_spec):
    centre, radius = np.array([0.05, 0.05, 0.03]), 0.03
    mesh = trimesh.creation.icosphere(5, radius=radius)
    mesh.apply_translation(centre)
    engine = SurfaceDistance(mesh.vertices, mesh.faces)
    plane_normal = np.array([0.0, 0.0, 1.0])
    angles = np.radians(np.arange(0, 360, 30))
    gap = default_spec.radius + 0.0002
    radial = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    points = centre + (radius + gap) * radial
    far = centre + (radius + 0.01) * radial[:3]
    allp = np.vstack([points, far])
    tangents = np.cross(plane_normal, radial)
    tangents = np.vstack([tangents, tangents[:3]])
    d, c, _ = engine.query(allp)
    ends = points[[0, 6]]
    end_tangents = tangents[[0, 6]]
    contacts = contacts_from_taxels(allp, tangents, np.zeros(len(allp), int),
                                    np.arange(len(allp)), d, c, default_spec, plane_normal,
                                    ends, end_tangents)
    assert len(contacts) == 12  # the three far taxels do not touch
    # Outward and radial up to the facet angle of the polygonal sphere (~0.01 rad).
    np.testing.assert_allclose(contacts.normal, radial, atol=1.5e-2)
    np.testing.assert_allclose(np.einsum("ij,ij->i", contacts.normal, contacts.tangent), 0,
                               atol=1e-12)
    np.testing.assert_allclose(contacts.tangent @ plane_normal, 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(contacts.point - centre, axis=1), radius, atol=5e-5)


def test_arm_points_spacing(default_spec):
    config = np.array([[0.1, 10.0, 0.3], [0.08, 20.0, 0.3]])
    pts = arm_points(config, default_spec)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert len(pts) == int(np.ceil(0.18 / default_spec.arm_point_spacing))
    assert np.all(steps <= default_spec.arm_point_spacing + 1e-12)


def test_distinct_contacts_keep_the_final_and_the_latest_earlier():
    from posecom.sensing.skin import Contacts, distinct_contacts

    def contacts(points, steps):
        pts = np.array(points, float)
        n = np.tile([0, 0, 1.0], (len(pts), 1))
        return Contacts(pts, n, n, np.zeros(len(pts), int), np.arange(len(pts)),
                        np.array(steps))

    final = contacts([[0, 0, 0], [0.0005, 0, 0]], [9, 9])  # close, but both final: both kept
    earlier = contacts([[0.0001, 0, 0], [0.003, 0, 0], [0.0031, 0, 0], [0.01, 0, 0]],
                       [5, 1, 3, 2])
    kept = distinct_contacts(final, earlier, 0.002)
    # 0.0001 is within 2 mm of a final contact; of the pair at 3 mm the later (step 3) wins.
    assert kept.point[:, 0].tolist() == [0.01, 0.0031, 0.0, 0.0005]
    assert kept.step.tolist() == [2, 3, 9, 9]


def test_swept_points_are_outside_the_object_and_cover_the_trajectory(sphere_wraps,
                                                                     default_spec):
    """Every wrap's swept points: the voxel centroids of its configurations' backbone samples
    (against posecom.robot.kinematics.backbone at the same arc lengths), all outside the
    sphere (no configuration penetrates), each backbone sample within a voxel's diagonal of
    one; written to wraps.json and read back bit for bit."""
    from posecom.gpis.data import voxel_groups
    from posecom.io import observation_from_record
    from posecom.robot.kinematics import backbone

    obj, records, _ = sphere_wraps
    centre = obj.vertices.mean(axis=0)
    radius = np.linalg.norm(obj.vertices - centre, axis=1).max()
    spec = default_spec
    for record in records.values():
        P = np.array(record["swept_points"])
        trajectory = np.array(record["trajectory"])
        steps = int(np.ceil(trajectory[..., 0].max() / 0.005))
        samples = []
        for config in trajectory:  # the same arc lengths, one configuration at a time
            starts = np.concatenate([[0.0], np.cumsum(config[:-1, 0])])
            arc = (starts[:, None] + config[:, :1] * np.arange(1, steps + 1) / steps).ravel()
            samples.append(backbone(config, arc, spec.base)[0])
        samples = np.concatenate(samples)
        reference = voxel_groups(samples, np.zeros(len(samples), dtype=int), 0.01)[0]
        np.testing.assert_allclose(P, reference, rtol=0, atol=1e-12)
        # the arm's tube clears the surface by radius - tolerance; a centroid of samples on
        # an arc within one voxel lies inside the arc by its sagitta (< 0.5 mm here)
        clearance = spec.radius - spec.contact_tolerance - 0.0005
        assert np.linalg.norm(P - centre, axis=1).min() >= radius + clearance
        gap = np.linalg.norm(samples[:, None] - P[None], axis=2).min(axis=1)
        assert len(P) < len(samples) and gap.max() <= np.sqrt(3) * 0.01
        obs = observation_from_record(record)
        np.testing.assert_array_equal(obs.swept_points, P)
