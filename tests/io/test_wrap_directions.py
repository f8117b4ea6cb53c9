"""The wrap directions a wraps.json may name: one list, in the code and in the schema."""

import json
from importlib import resources

import pytest

from posecom.errors import DataError
from posecom.io.wraps import WRAP_DIRECTIONS, observation_from_record
from posecom.wrapping.planes import ALL_DIRECTIONS


def test_the_schema_names_the_directions_the_code_does():
    schema = json.loads(resources.files("posecom.io").joinpath(
        "schemas/wraps-1.schema.json").read_text())
    enums = []

    def walk(node):
        if isinstance(node, dict):
            if isinstance(node.get("direction"), dict) and "enum" in node["direction"]:
                enums.append(node["direction"]["enum"])  # the one definition; the rest $ref it
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(schema)
    assert enums == [list(WRAP_DIRECTIONS)]
    assert ALL_DIRECTIONS == WRAP_DIRECTIONS


RECORD = {"plane": {"index": 3, "tilt": 0.3, "normal": [0.0, 0.0, 1.0]},
          "contacts": [{"point": [0.05, 0.05, 0.02], "normal": [0.0, -1.0, 0.0]}],
          "arm_points": [], "status": "partial"}


@pytest.mark.parametrize("direction", WRAP_DIRECTIONS)
def test_every_direction_reads(direction):
    obs = observation_from_record(dict(RECORD, direction=direction))
    assert obs.direction == direction and obs.key == f"3{direction}"


def test_another_direction_is_refused_in_one_line():
    with pytest.raises(DataError, match=r"direction must be one of ccw, cw, cw-low, got 'up'"):
        observation_from_record(dict(RECORD, direction="up"))
