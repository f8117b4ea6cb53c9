"""Wraps on planes clear of the object, made without a query (posecom.wrapping.touch.PlaneGap).

    python benchmarks/bench_plane_gap.py [--objects bottle,apple,...] [--repeats 3]

Every candidate of the default workspace wrap set (48) is planned on each object with the
plane gap and without it (the reference: every taxel queried on the mesh), in turn, and the
two wraps are compared field by field (all but the query count and the time): the table says
how many planes are clear of the object, the planning time of the whole set both ways (median
of the repeats) and their ratio, and that the wraps are the same.
"""

import argparse
import dataclasses
import time

import numpy as np

from posecom.region import WORKSPACE_REGION
from posecom.robot.spec import get_preset
from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
from posecom.simulator.session import planes_for
from posecom.wrapping import touch
from posecom.wrapping.planner import plan_wrap
from posecom.wrapping.result import WrapResult

GAP = touch.PlaneGap.around


def same(a, b):
    """Whether two WrapResults agree on every field but the query count and the time."""
    for field in dataclasses.fields(WrapResult):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "contacts":
            if not all(np.array_equal(getattr(x, f.name), getattr(y, f.name))
                       for f in dataclasses.fields(x)):
                return False
        elif isinstance(x, np.ndarray):
            if x.shape != y.shape or not np.array_equal(x, y):
                return False
        elif field.name not in ("queries", "time_ms") and x != y:
            return False
    return True


def timed_set(obj, spec, planes, gap):
    """(seconds, wraps) of the whole set, with or without the plane gap."""
    touch.PlaneGap.around = GAP if gap else classmethod(lambda cls, s, plane, t: s)
    try:
        start = time.perf_counter()
        wraps = [plan_wrap(obj.distance, spec, p) for p in planes]
        return time.perf_counter() - start, wraps
    finally:
        touch.PlaneGap.around = GAP


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default=",".join(BUILTIN_OBJECTS))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    spec = get_preset("default")
    planes = planes_for(spec, WORKSPACE_REGION)
    touch_at = spec.radius + spec.contact_tolerance
    print(f"{len(planes)} candidates of the workspace set, {args.repeats} repeats (median)")
    print("| object | planes clear | with the gap (s) | every taxel queried (s) | ratio | "
          "same wraps |")
    print("|---|---|---|---|---|---|")
    for name in args.objects.split(","):
        obj = builtin_object(name)
        clear = sum(isinstance(GAP(obj.distance, p, touch_at), touch.PlaneGap) for p in planes)
        fast, slow, agree = [], [], True
        for _ in range(args.repeats):  # in turn: the machine's speed drifts
            t, a = timed_set(obj, spec, planes, True)
            fast.append(t)
            t, b = timed_set(obj, spec, planes, False)
            slow.append(t)
            agree &= all(same(x, y) for x, y in zip(a, b, strict=True))
        f, s = float(np.median(fast)), float(np.median(slow))
        print(f"| {name} | {clear} | {f:.2f} | {s:.2f} | {s / f:.2f}x | "
              f"{'yes' if agree else 'NO'} |", flush=True)


if __name__ == "__main__":
    main()
