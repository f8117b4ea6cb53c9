import math

import numpy as np
import pytest

from posecom.errors import ConfigError
from posecom.robot.spec import PRESETS, RobotSpec, base_pose, get_preset, load_spec


def test_paper_preset_has_the_papers_numbers():
    p = get_preset("paper")
    assert (p.n_sections, p.radius, p.s_min, p.s_max, p.kappa_max) == (3, 0.0025, 0.02, 0.15,
                                                                       10.0)
    assert (p.phi_min, p.phi_max) == (-math.pi, math.pi)


def test_default_base_frame():
    base = get_preset("default").base
    np.testing.assert_allclose(base[:3, 2], [1, 0, 0])  # tangent along +x
    np.testing.assert_allclose(base[:3, 0], [0, 1, 0])  # alpha = 0 toward the object side
    np.testing.assert_allclose(base[:3, 1], [0, 0, 1])
    assert np.linalg.det(base[:3, :3]) == pytest.approx(1.0)


def test_base_pose_for_another_tangent():
    base = base_pose((0.0, 2.0, 0.0))
    np.testing.assert_allclose(base[:3, 2], [0, 1, 0])
    np.testing.assert_allclose(base[:3, :3].T @ base[:3, :3], np.eye(3), atol=1e-15)
    with pytest.raises(ConfigError, match="horizontal"):
        base_pose((0, 0, 1))


def test_toml_round_trip(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('preset = "paper"\nn_sections = 5\nkappa_max = 50.0\n')
    spec = load_spec(str(path))
    assert (spec.n_sections, spec.kappa_max, spec.s_max) == (5, 50.0, 0.15)
    # to_dict carries the base pose; it loads back to the same spec.
    d = spec.to_dict()
    assert np.array(d["base"]).shape == (4, 4)
    assert RobotSpec(**{k: v for k, v in d.items() if k != "base"}) == spec


@pytest.mark.parametrize(("text", "match"), [
    ("n_sections = 0\n", "n_sections"),
    ("s_min = 0.2\n", "s_min"),
    ("radius = -1.0\n", "radius"),
    ("wheels = 4\n", "unknown key"),
    ('preset = "huge"\n', "unknown robot preset"),
    ("contact_tolerance = 0.01\n", "contact_tolerance"),
    ("n_sections = [\n", "not valid TOML"),
])
def test_bad_toml_values_name_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_spec(str(path))


def test_missing_config_file():
    with pytest.raises(ConfigError, match="neither a preset"):
        load_spec("/no/such/robot.toml")


def test_presets_are_valid():
    assert set(PRESETS) == {"paper", "default", "dense"}
    assert get_preset("dense").taxel_spacing == 0.001
    assert get_preset("dense").replace(taxel_spacing=0.002, name="default") == get_preset("default")
    assert get_preset("default").reach == pytest.approx(4 * 0.15)


def test_a_data_files_robot_block_may_hold_keys_of_its_own():
    """A config file refuses a key that is no field (a misspelling); a wraps.json robot block
    keeps the fields and warns of the rest (docs/wraps-json.md)."""
    from posecom.errors import PosecomWarning
    from posecom.robot.spec import spec_from_dict

    d = {**get_preset("default").to_dict(), "serial": "A-17"}
    with pytest.raises(ConfigError, match="unknown key.*serial; valid keys: preset, base, "):
        spec_from_dict(d, source="robot.toml")
    with pytest.warns(PosecomWarning, match="data.json: robot: serial: not a field"):
        spec = spec_from_dict(d, source="data.json: robot", extra_keys="warn")
    assert spec == get_preset("default")


@pytest.mark.parametrize("change", ["moved", "turned", "shape"])
def test_a_recorded_base_that_is_not_the_tangents_is_refused(change):
    """to_dict writes the base pose, which base_tangent fixes at the world origin: a base
    elsewhere says the data are in another frame, and is refused, not ignored."""
    from posecom.robot.spec import spec_from_dict

    d = get_preset("default").to_dict()
    assert spec_from_dict(d) == get_preset("default")  # its own base: the round trip
    base = np.array(d["base"])
    if change == "moved":
        base[0, 3] = 0.3
    elif change == "turned":
        base[:3, :3] = base_pose((0.0, 1.0, 0.0))[:3, :3]
    d["base"] = base.tolist() if change != "shape" else [1, 0, 0]
    with pytest.raises(ConfigError, match="base is not the pose base_tangent"):
        spec_from_dict(d, source="data.json: robot")
