"""Whole POSE-CoM session per object (wraps, fits, isosurfaces, plane uncertainties).

    python benchmarks/bench_session.py [--repeats 3] [--strategy active] [--seed 0]
                                       [--length-scale-min 0.02] [--offset 0.005]
                                       [--region-points | --no-region-points]
                                       [--threshold 0.15] [--region workspace|paper|6 numbers]
                                       [--method default|paper]
                                       [--prior sphere|zero] [--stop coverage|paper]
                                       [--final-fit cold|warm] [--objects a,b]

Prints the wraps made, the stop reason, the points in T, the final hyperparameters, the
distance of the final estimate's vertices to the true mesh (median and 90th percentile, mm),
and the median wall time over repeats (no figures, no files), beside the goal of 10 s.
"""

import argparse
import dataclasses
import time

import numpy as np

from posecom.evaluation.evaluate import GroundTruth, surface_scores
from posecom.gpis.data import DEFAULT_OFFSET
from posecom.robot.spec import get_preset
from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
from posecom.session.settings import session_bounds, settings_from_options
from posecom.simulator.session import planes_for, simulated_session


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--strategy", default="active")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--length-scale-min", type=float, default=None,
                        help="lower bound of l (m); default the session's (posecom.session.explore."
                             "session_bounds)")
    parser.add_argument("--offset", type=float, default=DEFAULT_OFFSET)
    parser.add_argument("--region-points", action=argparse.BooleanOptionalAction, default=None,
                        help="y = +1 points on the region's walls (default: with the zero prior)")
    parser.add_argument("--region", default="workspace")
    parser.add_argument("--method", default="default", choices=["default", "paper"],
                        help="the estimator (posecom.session.settings.METHODS); the three below "
                             "override it")
    parser.add_argument("--prior", default=None)
    parser.add_argument("--stop", default=None)
    parser.add_argument("--final-fit", default=None)
    parser.add_argument("--objects", default=",".join(BUILTIN_OBJECTS))
    parser.add_argument("--config", default="default",
                        help="robot preset (posecom.robot.spec.PRESETS), e.g. dense")
    parser.add_argument("--planes", type=int, default=None,
                        help="wrapping planes (tilts); default from the region")
    parser.add_argument("--threshold", type=float, default=0.15,
                        help="stop rule; a tiny value such as 1e-9 makes every session use "
                             "all 12 planes")
    parser.add_argument("--single-steering", action=argparse.BooleanOptionalAction,
                        default=True, help="steering factors in single precision above "
                        "FIT_ROWS rows (default); --no-single-steering: double throughout")
    args = parser.parse_args()
    settings = settings_from_options(
        method=args.method, strategy=args.strategy, seed=args.seed, offset=args.offset,
        region_points=args.region_points, threshold=args.threshold, region=args.region,
        prior=args.prior, stop_rule=args.stop, final_fit=args.final_fit)
    settings = dataclasses.replace(settings, single_steering=args.single_steering)
    if args.length_scale_min is not None:
        f, (_, l_hi), n = session_bounds(settings.prior, args.offset)
        settings = dataclasses.replace(settings, bounds=(f, (args.length_scale_min, l_hi), n))
    args.prior, args.stop, args.final_fit = settings.prior, settings.stop, settings.final_fit
    spec = get_preset(args.config)
    planes = None if args.planes is None else planes_for(spec, settings.region, args.planes)
    print(f"robot {args.config}, planes {args.planes or 'default'}, strategy {args.strategy}, "
          f"seed {args.seed}, length scale >= "
          f"{settings.bounds[1][0]} m, offset {args.offset} m, region {args.region}, prior "
          f"{args.prior}, stop {args.stop}, final fit {args.final_fit}, region points "
          f"{'on' if settings.region_points else 'off'}, threshold {args.threshold}, "
          f"single-precision steering {'on' if settings.single_steering else 'off'}, "
          f"{args.repeats} runs")
    header = (f"{'object':<9} {'wraps':>5} {'stop':<17} {'points':>6} {'l (m)':>7} "
              f"{'sigma_f':>7} {'sigma_n':>7} {'err50 mm':>8} {'err90 mm':>8} "
              f"{'F5':>5} {'fit s':>6} {'session s':>9} {'goal s':>6}")
    print(header)
    print("-" * len(header))
    for name in args.objects.split(","):
        obj = builtin_object(name)
        _ = obj.distance
        times, s = [], None
        for _ in range(args.repeats):
            start = time.perf_counter()
            s, _ = simulated_session(obj, spec, settings, planes)
            times.append(time.perf_counter() - start)
        iso, m = s.isosurfaces_[-1], s.model_
        err = obj.distance.distance(iso.vertices) * 1e3 if len(iso.vertices) else [np.nan]
        f5 = surface_scores(iso, GroundTruth.of(obj, spec, 5000, region=args.region))["f5"]
        fit = sum(it.fit_time_s for it in s.iterations)
        print(f"{name:<9} {len(s.iterations):>5} {s.stop_reason_:<17} "
              f"{len(s.training_set_):>6} {m.length_scale_:>7.4f} {m.sigma_f_:>7.2f} "
              f"{m.sigma_n_:>7.3f} {np.median(err):>8.1f} {np.percentile(err, 90):>8.1f} "
              f"{f5:>5.3f} {fit:>6.2f} {np.median(times):>9.2f} {10:>6}")


if __name__ == "__main__":
    main()
