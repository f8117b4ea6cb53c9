"""T_wrap (planning + collision detection) per object, beside the paper's Table 1.

    python benchmarks/bench_wrap.py [--config default|paper|file.toml] [--repeats 3]

Each of the 12 default wraps runs ``--repeats`` times; a wrap's time is the median of its runs
and an object's T_wrap the median over its wraps (the machine is shared and noisy).
"""

import argparse
import time

import numpy as np

from posecom.robot.spec import load_spec
from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
from posecom.wrapping.planes import wrapping_planes
from posecom.wrapping.planner import plan_wrap

# Paper Table 1: contact points, arm points, wraps, T_wrap (ms).
PAPER = {"bottle": (143, 150, 12, 135), "apple": (259, 172, 12, 425),
         "sphere": (267, 113, 7, 246), "bunny": (264, 172, 12, 432),
         "pentagon": (141, 167, 12, 132), "vase": (153, 160, 12, 278)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="default")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--objects", default=",".join(BUILTIN_OBJECTS))
    args = parser.parse_args()
    spec = load_spec(args.config)
    planes = wrapping_planes(spec)
    print(f"robot {spec.name}: {spec.n_sections} sections, s {spec.s_min}-{spec.s_max} m, "
          f"kappa <= {spec.kappa_max} 1/m, taxels every {spec.taxel_spacing} m; "
          f"{len(planes)} wraps x {args.repeats} runs")
    header = (f"{'object':<9} {'complete':>8} {'contacts/wrap':>13} {'arm/wrap':>8} "
              f"{'T_wrap ms':>9} {'paper ms':>8} {'paper/ours':>10} {'paper c/w':>9} "
              f"{'paper a/w':>9}")
    print(header)
    print("-" * len(header))
    start = time.perf_counter()
    for name in args.objects.split(","):
        obj = builtin_object(name)
        _ = obj.distance  # build the engine outside the timing
        times, results = [], []
        for plane in planes:
            runs = [plan_wrap(obj.distance, spec, plane) for _ in range(args.repeats)]
            times.append(np.median([r.time_ms for r in runs]))
            results.append(runs[0])
        t = float(np.median(times))
        contacts = np.mean([len(r.contacts) for r in results])
        arm = np.mean([len(r.arm_points) for r in results])
        pc, pa, pw, pt = PAPER[name]
        print(f"{name:<9} {sum(r.complete for r in results):>5}/{len(results):<2} "
              f"{contacts:>13.1f} {arm:>8.1f} {t:>9.1f} {pt:>8d} {pt / t:>10.1f} "
              f"{pc / pw:>9.1f} {pa / pw:>9.1f}")
    print(f"total {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
