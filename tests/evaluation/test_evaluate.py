import numpy as np
import pytest
import trimesh

from posecom.evaluation import metrics
from posecom.evaluation.evaluate import GroundTruth, iou, surface_scores
from posecom.gpis.surface import Isosurface
from posecom.region import DEFAULT_REGION


@pytest.fixture(scope="module")
def sphere_truth(scene_objects, default_spec):
    return GroundTruth.of(scene_objects("sphere"), default_spec, samples=4000)


def estimate(radius):
    m = trimesh.creation.icosphere(4, radius=radius)
    m.apply_translation([0.05, 0.05, 0.03])
    return Isosurface(m.vertices, m.faces, np.zeros(len(m.vertices)), np.zeros((2, 2, 2)),
                      DEFAULT_REGION, 0.004, np.full(3, 0.004))


def test_cached_iou_equals_the_metric(sphere_truth):
    est = estimate(0.032)
    expected = metrics.volumetric_iou(est.vertices, est.faces, sphere_truth.obj.vertices,
                                      sphere_truth.obj.faces, DEFAULT_REGION, 0.004)
    assert iou(est, sphere_truth) == expected
    assert iou(est, sphere_truth) == pytest.approx((30 / 32) ** 3, abs=0.04)


def test_surface_scores_of_a_concentric_sphere(sphere_truth):
    scores = surface_scores(estimate(0.033), sphere_truth)
    # Every point of a sphere 3 mm larger is 3 mm away: Chamfer 3 mm, F@2 = 0, F@5 = 1.
    assert scores["chamfer_mm"] == pytest.approx(3.0, abs=0.1)
    assert scores["f2"] == 0 and scores["f5"] == 1 and scores["reach_f5"] == 1
    assert 0 < sphere_truth.samples_reachable.mean() < 1


def test_the_truth_takes_the_wraps_a_run_made_instead_of_planning_them(scene_objects,
                                                                       default_spec,
                                                                       sphere_truth,
                                                                       monkeypatch):
    """The same truth, to the bit, from the wraps of a run's wraps.json; the planes no record
    was made on (or on another plane) are planned."""
    import json

    import posecom.evaluation.evaluate as evaluate
    from posecom.wrapping.planner import plan_wrap

    made = [json.loads(json.dumps(w.to_dict())) for w in sphere_truth.wraps[::2]]
    made[0]["plane"]["tilt"] += 1e-9  # not the plane of the set: planned again
    planned = []

    def counting(*args):
        planned.append(args)
        return plan_wrap(*args)

    monkeypatch.setattr(evaluate, "plan_wrap", counting)
    truth = GroundTruth.of(scene_objects("sphere"), default_spec, samples=4000, made=made)
    assert len(planned) == len(sphere_truth.wraps) - len(made) + 1
    np.testing.assert_array_equal(truth.contacts, sphere_truth.contacts)
    np.testing.assert_array_equal(truth.samples_reachable, sphere_truth.samples_reachable)
    for a, b in zip(truth.wraps, sphere_truth.wraps, strict=True):
        np.testing.assert_array_equal(a.final_config, b.final_config)


def test_the_truth_plans_again_a_recorded_wrap_that_is_not_the_simulators(scene_objects,
                                                                          default_spec,
                                                                          sphere_truth,
                                                                          monkeypatch):
    """A record with only the fields recorded data need (no configurations: a real robot's)
    and one whose contacts are off the true surface (noisy or real data) are not taken as the
    truth's wraps: both are planned again on the true mesh, and the truth is the same."""
    import json

    import posecom.evaluation.evaluate as evaluate
    from posecom.wrapping.planner import plan_wrap

    records = [json.loads(json.dumps(w.to_dict())) for w in sphere_truth.wraps]
    with_contacts = [i for i, w in enumerate(sphere_truth.wraps) if len(w.contacts.point)]
    minimal, noisy = with_contacts[0], with_contacts[1]
    for key in ("initial_config", "final_config", "trajectory", "reason", "queries"):
        records[minimal].pop(key)
    for c in records[noisy]["contacts"]:
        c["point"][2] += 1e-4  # 0.1 mm off the surface
    planned = []

    def counting(*args):
        planned.append(args[2])
        return plan_wrap(*args)

    monkeypatch.setattr(evaluate, "plan_wrap", counting)
    truth = GroundTruth.of(scene_objects("sphere"), default_spec, samples=4000, made=records)
    assert [(p.index, p.direction) for p in planned] == [
        (sphere_truth.planes[i].index, sphere_truth.planes[i].direction) for i in (minimal, noisy)]
    np.testing.assert_array_equal(truth.contacts, sphere_truth.contacts)
