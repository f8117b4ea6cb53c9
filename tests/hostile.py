"""What the hostile-input tests share: a valid wraps.json and the check of a refusal."""

import json

from posecom.io import wraps_document
from posecom.region import WORKSPACE_REGION
from posecom.wrapping.planes import planes_for_region
from posecom.wrapping.planner import plan_wrap

WRAP_KEYS = ("2ccw", "5cw", "8ccw")


def make_wraps_doc(scene_objects):
    """A valid wraps.json document: the sphere wrapped on three workspace planes."""
    from posecom.robot.spec import get_preset

    spec, sphere = get_preset("default"), scene_objects("sphere")
    planes = {f"{p.index}{p.direction}": p for p in planes_for_region(spec, WORKSPACE_REGION)}
    results = [plan_wrap(sphere.distance, spec, planes[k]) for k in WRAP_KEYS]
    assert all(len(r.contacts) >= 5 for r in results)
    return json.loads(json.dumps(wraps_document(spec, sphere, results)))


def refused(result, *fragments, code=2):
    """The command ended with one ``error:`` line holding the fragments, and no traceback."""
    assert result.exit_code == code, result.output
    assert isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.output
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    return errors[0]


def write_doc(path, doc):
    """``doc`` as JSON at ``path``; returns the path."""
    path.write_text(json.dumps(doc))
    return path


def interrupting(function, n):
    """``function`` that raises KeyboardInterrupt (a Ctrl-C) on its ``n``-th call instead."""
    calls = []

    def wrapper(*args, **kwargs):
        calls.append(1)
        if len(calls) == n:
            raise KeyboardInterrupt
        return function(*args, **kwargs)

    return wrapper
