"""Shared fixtures: the robot presets and the built-in objects, built once per session."""

import pytest

from posecom.robot.spec import get_preset
from posecom.scene.objects import builtin_object


@pytest.fixture(scope="session")
def default_spec():
    return get_preset("default")


@pytest.fixture(scope="session")
def paper_spec():
    return get_preset("paper")


@pytest.fixture(scope="session")
def scene_objects():
    """Built-in objects by name; the bunny only when its optional extra is installed."""
    cache = {}

    def get(name):
        if name not in cache:
            if name == "bunny":
                pytest.importorskip("pybullet_data", reason='the bunny needs pip install '
                                    '"posecom[bunny]"')
            cache[name] = builtin_object(name)
        return cache[name]

    return get


@pytest.fixture()
def run():
    """Invoke the ``posecom`` command line with string arguments; returns click's Result."""
    from click.testing import CliRunner

    from posecom.cli import main

    runner = CliRunner()

    def invoke(*args):
        return runner.invoke(main, [str(a) for a in args], catch_exceptions=False)

    return invoke


@pytest.fixture(scope="session")
def sphere_wraps(scene_objects, default_spec):
    """Every default wrap on the sphere, planned once: (object, key -> wraps.json record,
    candidate planes), replayed by the sessions of several test modules."""
    from posecom.simulator.session import candidate_planes
    from posecom.wrapping.planes import wrapping_planes
    from posecom.wrapping.planner import plan_wrap

    obj = scene_objects("sphere")
    planes = wrapping_planes(default_spec)
    records = {f"{p.index}{p.direction}": plan_wrap(obj.distance, default_spec, p).to_dict()
               for p in planes}
    return obj, records, candidate_planes(planes)
