"""Accuracy against the query region's slack around the object (issue: the region is setup).

    python benchmarks/bench_region.py [--objects bottle,apple,...] [--prior hull]
                                      [--stop coverage] [--jobs 2]

For each built-in object, sessions on regions that hold its bounding box with 1, 3 and 10 cm
to spare on every side but the table, then on the default workspace box. Only this benchmark,
the experimenter, reads the object's bounds to make the regions; each session sees its region
as a user's setup. Prints F-score@5 mm, Chamfer (mm), wraps and stop reason per object and
region, then the median and minimum F5 per region.
"""

import argparse
import time

import numpy as np

from posecom.evaluation.engines import map_jobs
from posecom.evaluation.evaluate import GroundTruth, surface_scores
from posecom.region import WORKSPACE_REGION
from posecom.robot.spec import get_preset
from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
from posecom.session.explore import SessionSettings
from posecom.simulator.session import simulated_session

SLACKS = (0.01, 0.03, 0.10)


def slack_region(bounds, slack):
    """The bounding box grown by ``slack`` (m) on every side, its floor on the table."""
    region = np.stack([bounds[0] - slack, bounds[1] + slack], axis=1)
    region[2, 0] = 0.0
    return region


def one(name, label, region, prior, stop):
    spec = get_preset("default")
    obj = builtin_object(name)
    settings = SessionSettings(region=region, prior=prior, stop=stop)
    start = time.perf_counter()
    session, _ = simulated_session(obj, spec, settings)
    seconds = time.perf_counter() - start
    scores = surface_scores(session.isosurfaces_[-1], GroundTruth.of(obj, spec, 5000))
    return (name, label, scores["f5"], scores["chamfer_mm"], len(session.iterations),
            session.stop_reason_, seconds)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default=",".join(BUILTIN_OBJECTS))
    parser.add_argument("--prior", default="hull")
    parser.add_argument("--stop", default="coverage")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    plan = []
    for name in args.objects.split(","):
        bounds = builtin_object(name).bounds
        plan += [(name, f"{slack * 100:g} cm", slack_region(bounds, slack), args.prior,
                  args.stop) for slack in SLACKS]
        plan.append((name, "workspace", WORKSPACE_REGION, args.prior, args.stop))
    rows = [None] * len(plan)  # the plan's order; the engine's pool (BLAS threads per worker)
    map_jobs(one, plan, args.jobs, rows.__setitem__, names=[f"{p[0]}/{p[1]}" for p in plan])
    print(f"prior {args.prior}, stop {args.stop}, seed 0")
    print("| object | region | F5 | Chamfer (mm) | wraps | stop | time (s) |")
    print("|---|---|---|---|---|---|---|")
    for name, label, f5, cd, wraps, stop, seconds in rows:
        print(f"| {name} | {label} | {f5:.3f} | {cd:.2f} | {wraps} | {stop} | {seconds:.1f} |")
    print()
    for label in [f"{s * 100:g} cm" for s in SLACKS] + ["workspace"]:
        f5 = np.array([r[2] for r in rows if r[1] == label])
        print(f"{label:>9}: median F5 {np.median(f5):.3f}, minimum {f5.min():.3f}")


if __name__ == "__main__":
    main()
