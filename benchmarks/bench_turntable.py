"""Sessions with and without a turntable on a fixed subset of the generality set.

    python benchmarks/bench_turntable.py [--jobs 2] [--angles 0,90,180,270] [--every 3]
                                         [--objects NAME ...] [--seed 0] [--out table.md]

The subset is chosen by rule, not by score: every ``--every``-th member of
posecom.scene.testset.generality_set() from the first (8 of 24 with the default 3), unless
``--objects`` names them. Each object runs two sessions with the same seed and settings (the
workspace region, the default method): on the robot's wrap set alone, and with the turntable
at ``--angles`` (degrees) about the vertical through the object's footprint centre (the
``posecom run --turntable`` default), every (angle, plane) a candidate. Prints the Markdown
table (per object: wraps, stop reason, F-score@5 mm, Chamfer, session time, for both) and a
summary line per configuration: median and minimum F5, median wraps and time.
"""

import argparse
import math
import sys
import time

import numpy as np

from posecom.errors import PosecomError
from posecom.evaluation.bench import map_jobs


def score(name, angles_deg, seed, max_wraps):
    """One session on test-set member ``name`` (turntable at ``angles_deg``, or none)."""
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.session.explore import SessionSettings
    from posecom.simulator.session import planes_for, simulated_session
    from posecom.simulator.turntable import Turntable, TurntableScene, footprint_centre

    row = {"object": name, "turntable": angles_deg, "wraps": 0, "stop": "", "f5": 0.0,
           "chamfer_mm": math.nan, "time_s": 0.0, "candidates": 0}
    start = time.perf_counter()
    try:
        spec, obj = get_preset("default"), testset_object(name)
        settings = SessionSettings(seed=seed, max_wraps=max_wraps)
        planes = planes_for(spec, settings.region)
        table = None
        if angles_deg:
            table = Turntable(footprint_centre(obj), tuple(math.radians(a) for a in angles_deg))
            TurntableScene(obj, spec, planes, table).check(settings.region)
        row["candidates"] = len(planes) * (len(table.angles) if table else 1)
        session, _ = simulated_session(obj, spec, settings, planes=planes, turntable=table)
        row["time_s"] = time.perf_counter() - start
        row["wraps"], row["stop"] = len(session.iterations), session.stop_reason_
        s = surface_scores(session.isosurfaces_[-1], GroundTruth.of(obj, spec, 5000))
        row.update(f5=float(s["f5"]), chamfer_mm=float(s["chamfer_mm"]))
    except PosecomError as err:
        row.update(time_s=time.perf_counter() - start, stop=f"error: {err}")
    return row


def _summary(rows):
    """Median and minimum over the sessions that ran; the refused ones counted apart (their
    F5 of 0 is no score)."""
    ran = [r for r in rows if not r["stop"].startswith("error")]
    refused = f"; {len(rows) - len(ran)} refused" if len(ran) < len(rows) else ""
    if not ran:
        return f"no session ran{refused}"
    f5 = np.array([r["f5"] for r in ran])
    return (f"{len(ran)} sessions: median F5 {np.median(f5):.3f}, minimum {f5.min():.3f}; "
            f"median wraps {np.median([r['wraps'] for r in ran]):.1f}, median time "
            f"{np.median([r['time_s'] for r in ran]):.1f} s, total "
            f"{sum(r['time_s'] for r in ran):.0f} s{refused}")


def table(names, plain, turned, angles):
    head = ("| object | wraps | stop | F5 | Chamfer (mm) | time (s) | wraps, turntable | stop "
            "| F5 | Chamfer (mm) | time (s) |\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for name in names:
        a, b = plain[name], turned[name]
        lines.append(f"| {name} | " + " | ".join(
            f"{r['wraps']} | {r['stop']} | {r['f5']:.3f} | {r['chamfer_mm']:.1f} | "
            f"{r['time_s']:.1f}" for r in (a, b)) + " |")
    angle_text = ", ".join(f"{a:g}" for a in angles)
    lines += ["", f"- without the turntable ({plain[names[0]]['candidates']} candidates): "
              + _summary([plain[n] for n in names]),
              f"- turntable at {angle_text} deg ({turned[names[0]]['candidates']} candidates): "
              + _summary([turned[n] for n in names])]
    return "\n".join(lines)


def main(argv=None):
    from posecom.scene.testset import generality_set

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--angles", default="0,90,180,270", help="table angles (deg)")
    parser.add_argument("--every", type=int, default=3, help="every n-th member of the set")
    parser.add_argument("--objects", nargs="+", metavar="NAME")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-wraps", type=int, default=None)
    parser.add_argument("--out", help="also write the table to this file")
    args = parser.parse_args(argv)
    names = args.objects or generality_set()[::args.every]
    angles = [float(a) for a in args.angles.split(",")]
    jobs = [(n, (), args.seed, args.max_wraps) for n in names]
    jobs += [(n, tuple(angles), args.seed, args.max_wraps) for n in names]
    plain, turned = {}, {}

    def report(i, row):
        (turned if row["turntable"] else plain)[row["object"]] = row
        print(f"{row['object']:<14} turntable {bool(row['turntable'])!s:<5} {row['wraps']:>2} "
              f"wraps, {row['stop']:<16} F5 {row['f5']:.3f}, {row['time_s']:.1f} s",
              file=sys.stderr, flush=True)

    start = time.perf_counter()
    map_jobs(score, jobs, args.jobs, report)
    text = table(names, plain, turned, angles)
    text += f"\n\nWall time {time.perf_counter() - start:.0f} s with {args.jobs} job(s), " \
            f"seed {args.seed}."
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
