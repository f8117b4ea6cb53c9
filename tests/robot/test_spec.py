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
