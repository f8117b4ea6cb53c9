"""Whole POSE-CoM session per object (wraps, fits, isosurfaces, plane uncertainties).

    python benchmarks/bench_session.py [--repeats 3] [--strategy active]

Prints the wraps made, the stop reason, the points in T, and the median wall time over
repeats (no figures, no files), beside the goal of 10 s per object.
"""

import argparse
import time

import numpy as np

from posecom.explore import CandidatePlane, Session, SessionSettings
from posecom.io import observation_from_record
from posecom.robot.spec import get_preset
from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
from posecom.wrapping.planes import wrapping_planes
from posecom.wrapping.planner import plan_wrap


def session(obj, spec, strategy, seed):
    planes = {f"{p.index}{p.direction}": p for p in wrapping_planes(spec)}
    candidates = [CandidatePlane(p.index, p.direction, p.origin, p.normal, p.tilt)
                  for p in planes.values()]

    def wrap(c):
        r = plan_wrap(obj.distance, spec, planes[c.key])
        return observation_from_record(r.to_dict()), r.time_ms

    return Session(candidates, wrap, SessionSettings(strategy=strategy, seed=seed)).run()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--strategy", default="active")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    spec = get_preset("default")
    print(f"{'object':<9} {'wraps':>5} {'stop':<17} {'points':>6} {'fit s (sum)':>11} "
          f"{'session s':>9} {'goal s':>6}")
    for name in BUILTIN_OBJECTS:
        obj = builtin_object(name)
        _ = obj.distance
        times, s = [], None
        for _ in range(args.repeats):
            start = time.perf_counter()
            s = session(obj, spec, args.strategy, args.seed)
            times.append(time.perf_counter() - start)
        fit = sum(it.fit_time_s for it in s.iterations)
        print(f"{name:<9} {len(s.iterations):>5} {s.stop_reason_:<17} "
              f"{len(s.training_set_):>6} {fit:>11.2f} {np.median(times):>9.2f} {10:>6}")


if __name__ == "__main__":
    main()
