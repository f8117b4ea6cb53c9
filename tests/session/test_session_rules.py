"""Issue 8's session rules end to end: same data same estimate, no early certainty, refusals."""

import json

import numpy as np
import pytest

from posecom.evaluation.metrics import mesh_chamfer
from posecom.report.estimate import read_estimate_ply
from posecom.session.explore import SessionSettings


@pytest.mark.parametrize("name", ["vase", "sphere"])
def test_estimate_on_a_runs_wraps_gives_the_runs_estimate(run, tmp_path, name):
    out, est = tmp_path / "run", tmp_path / "est"
    result = run("run", "--object", name, "--max-wraps", 6, "--no-figures", "--out", out)
    assert result.exit_code == 0, result.output
    result = run("estimate", "--data", out / "wraps.json", "--no-figures", "--out", est)
    assert result.exit_code == 0, result.output
    a, b = read_estimate_ply(out / "estimate.ply"), read_estimate_ply(est / "estimate.ply")
    assert mesh_chamfer(a[0], a[1], b[0], b[1]) <= 1e-3
    ran = json.loads((out / "session.json").read_text())["iterations"][-1]
    redone = json.loads((est / "session.json").read_text())["iterations"][-1]
    assert ran["hyperparameters"] == pytest.approx(redone["hyperparameters"], rel=1e-6)


def test_the_final_estimate_does_not_depend_on_the_order_of_the_fits(scene_objects,
                                                                     default_spec):
    from posecom.session.explore import assess
    from posecom.simulator.session import simulated_session

    settings = SessionSettings(max_wraps=6, region="paper")
    session, _ = simulated_session(scene_objects("apple"), default_spec, settings)
    shuffled = session.observations[::-1]
    assert len(shuffled) >= 4
    other = assess(shuffled, [], settings)  # one cold fit on the same wraps in another order
    np.testing.assert_allclose(other.model.theta_, session.model_.theta_, atol=1e-5)


def test_a_tall_object_is_not_certain_after_its_initial_wraps(default_spec):
    pytest.importorskip("trimesh")
    from posecom.scene.testset import testset_object as member
    from posecom.simulator.session import simulated_session

    obj = member("tall_bottle")  # 23 cm: the initial wraps see a part of it
    session, _ = simulated_session(obj, default_spec, SessionSettings(max_wraps=5))
    assert session.stop_reason_ == "max wraps"
    assert session.continue_reason_  # the rule said why it went on after wrap 4


@pytest.mark.slow  # two sessions on the paper's box: ~6 s
def test_a_stop_waits_for_an_estimate_its_contacts_support(scene_objects, default_spec,
                                                           monkeypatch):
    """The sphere stops on "threshold" on the paper's box; were its estimate's surface far from
    the contacts (the share patched to 50 %), no u would let it stop: it wraps every plane and
    says why its estimate is not known."""
    from posecom.session import explore
    from posecom.simulator.session import simulated_session

    settings = SessionSettings(region="paper")
    session, _ = simulated_session(scene_objects("sphere"), default_spec, settings)
    assert session.stop_reason_ == "threshold"
    wraps = len(session.observations)
    monkeypatch.setattr(explore, "unsupported_share", lambda *args: 0.5)
    session, _ = simulated_session(scene_objects("sphere"), default_spec, settings)
    assert session.stop_reason_ == "planes exhausted" and len(session.observations) > wraps
    assert session.continue_reason_  # the final estimate's first unmet condition


def test_an_object_that_blocks_the_arm_is_refused(run, tmp_path):
    import trimesh

    box = trimesh.creation.box([0.10, 0.10, 0.05])
    box.apply_translation([0.08, 0.04, 0.025])  # spans y in [-0.01, 0.09]: over the base axis
    path = tmp_path / "box.stl"
    box.export(path)
    result = run("run", "--mesh", path, "--keep-position", "--out", tmp_path / "r")
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "blocks the arm's initial configuration" in lines[0]
    # The default placement moves it 2 cm clear of the base axis and it runs.
    result = run("run", "--mesh", path, "--max-wraps", 4, "--no-figures", "--out",
                 tmp_path / "s")
    assert result.exit_code == 0, result.output


def test_an_object_the_region_does_not_hold_is_refused(run, tmp_path):
    result = run("run", "--object", "sphere", "--region", "0,0.05,0,0.1,0,0.08", "--out",
                 tmp_path / "r")
    assert result.exit_code == 2 and "does not fit the query region" in result.output


def test_an_object_that_stands_outside_the_region_is_told_a_region_that_holds_it(run, tmp_path):
    result = run("run", "--object", "sphere", "--region", "0.3,0.5,0.3,0.5,0,0.2", "--out",
                 tmp_path / "r")
    assert result.exit_code == 2
    line = result.output.strip()
    assert "stands outside the query region" in line and "larger" not in line
    assert "--region workspace (the default)" in line  # where the sphere is placed
    import trimesh

    # Kept where the file has it, 30 cm off, in reach: a region around it.
    far = trimesh.creation.icosphere(radius=0.03)
    far.apply_translation([0.3, 0.3, 0.03])
    far.export(tmp_path / "far.stl")
    result = run("run", "--mesh", tmp_path / "far.stl", "--keep-position", "--out",
                 tmp_path / "t")
    line = result.output.strip().splitlines()[-1]
    assert "stands outside" in line and "--region=0.24,0.36,0.24,0.36,0.00,0.09" in line, line
    # 1 m off, out of reach: not a matter of units.
    far.apply_translation([0.7, 0.0, 0.0])
    far.export(tmp_path / "far.stl")
    result = run("run", "--mesh", tmp_path / "far.stl", "--keep-position", "--out",
                 tmp_path / "t")
    line = result.output.strip().splitlines()[-1]
    assert "out of reach" in line and "units" not in line and "--recentre" in line, line


def test_a_region_floor_below_the_table_is_refused(run, tmp_path):
    result = run("run", "--object", "sphere", "--region=-0.1,0.2,0,0.2,-0.1,0.3", "--out",
                 tmp_path / "r")
    assert result.exit_code == 2
    assert "floor z = -0.1 m is below the table" in result.output
    assert "--region=-0.1,0.2,0,0.2,0,0.3" in result.output


def test_the_vase_on_twelve_planes_does_not_end_on_an_overfit(scene_objects, default_spec):
    """With sigma_f capped at 2 this session's cold final fit ran to the cap (a second optimum
    of the likelihood: sheets in the region's walls, F5 0.48); at the cap of 1 it is sound."""
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.simulator.session import planes_for, simulated_session

    settings = SessionSettings(seed=2)
    assert settings.bounds[0][1] == 1.0
    planes = planes_for(default_spec, np.asarray(settings.region), count=12)
    session, _ = simulated_session(scene_objects("vase"), default_spec, settings, planes=planes)
    truth = GroundTruth.of(scene_objects("vase"), default_spec, 2000, region=settings.region)
    assert surface_scores(session.isosurfaces_[-1], truth)["f5"] > 0.85
    if session.model_.sigma_f_ >= 1.0 * (1 - 1e-6):  # at the cap: the stop must say so
        assert "upper bound" in session.continue_reason_
