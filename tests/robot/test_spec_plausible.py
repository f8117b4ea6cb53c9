"""Plausibility ranges of a robot spec: a file in other units is refused, naming the field."""

import pytest

from posecom.errors import ConfigError
from posecom.robot.spec import PLAUSIBLE, PRESETS, RobotSpec, get_preset, load_spec


@pytest.mark.parametrize(("text", "fragments"), [
    # The new-user trial's files: each ran (or failed on the object) before.
    ("radius = 2.5\n", ("radius 2.5 m is not a continuum arm's", "plausible 0.0005 to 0.05 m",
                        "millimetres (0.0025 m) or centimetres (0.025 m)")),
    ("s_max = 15.0\n", ("s_max 15 m", "plausible 0.01 to 1 m", "centimetres (0.15 m)")),
    ("arm_point_spacing = 20\n", ("arm_point_spacing 20 m", "plausible 0.001 to 0.2 m",
                                  "millimetres (0.02 m)")),
    ("kappa_max = 100000\n", ("kappa_max 100000 1/m", "plausible 0.1 to 1000 1/m",
                              "bends of 0.01 mm radius", "1 cm^-1 = 100 1/m")),
    ("kappa_max = 0.01\n", ("kappa_max 0.01 1/m", "bends of 100 m radius")),
    ("radius = 0.0002\ncontact_tolerance = 0.0001\n", ("radius 0.0002 m",
                                                       "lengths are in metres")),
    ("s_min = 0.0001\n", ("s_min 0.0001 m", "plausible 0.001 to 1 m")),
])
def test_implausible_sizes_are_refused_with_range_and_cause(tmp_path, text, fragments):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_spec(str(path))
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_a_robot_file_in_millimetres_names_every_field():
    with pytest.raises(ConfigError) as err:
        RobotSpec(radius=2.5, s_min=20.0, s_max=150.0, contact_tolerance=0.5)
    message = str(err.value)
    assert [key for key in PLAUSIBLE if f"{key} " in message] == ["radius", "s_min", "s_max"]


@pytest.mark.parametrize("key", sorted(PLAUSIBLE))
def test_the_bounds_themselves_are_accepted(key):
    low, high = PLAUSIBLE[key][:2]
    # Neighbours that keep the other rules (s_min < s_max, tolerance < radius) at each bound.
    # (and kappa_max * radius < 1 at the largest radius and the largest kappa_max)
    fit = {"radius": {"contact_tolerance": 1e-4, "kappa_max": 10.0}, "s_max": {"s_min": 0.005},
           "s_min": {"s_max": 1.0},
           "kappa_max": {"radius": 5e-4, "contact_tolerance": 1e-4}}.get(key, {})
    for value in (low, high if key != "s_min" else 0.99):
        spec = get_preset("default").replace(**fit, **{key: value})
        assert getattr(spec, key) == value
    for value in (low / 1.01, high * 1.01):
        with pytest.raises(ConfigError, match=f"{key} .* is not a continuum arm's"):
            get_preset("default").replace(**fit, **{key: value})


def test_presets_sit_well_inside_the_ranges():
    # Generous: every preset value at least a factor 2 from each bound.
    for preset in PRESETS.values():
        for key, (low, high, *_) in PLAUSIBLE.items():
            value = getattr(preset, key)
            assert 2 * low <= value <= high / 2, (preset.name, key, value)


def test_a_bend_tighter_than_the_arm_is_thick_is_refused():
    from posecom.errors import ConfigError
    from posecom.robot.spec import RobotSpec

    with pytest.raises(ConfigError, match=r"kappa_max 500 1/m bends the arm to a radius of 2 mm, "
                                          r"within its own radius 2.5 mm"):
        RobotSpec(radius=0.0025, kappa_max=500.0)
    assert RobotSpec(radius=0.0025, kappa_max=390.0).kappa_max == 390.0


def test_phi_bounds_the_planner_does_not_enforce_are_said_so():
    import warnings

    from posecom.errors import PosecomWarning

    with pytest.warns(PosecomWarning, match="not enforced by the wrap planner"):
        RobotSpec(phi_min=-0.1, phi_max=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PosecomWarning)
        RobotSpec()  # the paper's [-pi, pi]: no warning
