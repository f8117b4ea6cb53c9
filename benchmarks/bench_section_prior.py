"""A prior mean from the wraps' cross-sections against the hull of all contacts.

    python benchmarks/bench_section_prior.py [--jobs 2] [--windows 2,3,4] [--objects NAME ...]

The hull prior (posecom.gpis.prior.HullMean) is the convex hull of every contact, its foot
continued to the table: it fills every concavity between the wraps. The section prior
(posecom.gpis.prior.SectionHullMean, the default since 2026-12-21 with k = 3) is the union of
the hulls of the contacts of ``k`` adjacent wrapped tilts (a window sliding over the tilts that
touched the object, ordered from the table up), so a concavity that lies between sections is
left outside. The session runs with the hull prior; only its final fit changes here. Each
member of the generality set (posecom.scene.testset, all 24 unless ``--objects`` names some)
runs one session (seed 0, the workspace region, the hull prior); its final wraps are then
fitted cold (the session's final fit, posecom.session.explore.assess) once per prior, the
benchmark substituting the prior of that fit. Prints per object the F-score@5 mm of each prior
and, per prior, the median and the minimum over the set.
"""

import argparse
import sys

import numpy as np

from posecom.gpis.prior import SectionHullMean


def score(name, windows):
    """(name, wraps, {prior: F5}) of one member: a session, then one final fit per prior."""
    import posecom.session.explore as explore
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.simulator.session import simulated_session

    obj, spec = testset_object(name), get_preset("default")
    settings = explore.SessionSettings(prior="hull")
    session, _ = simulated_session(obj, spec, settings)
    obs = list(session.observations)
    truth = GroundTruth.of(obj, spec, 5000, region=settings.region)
    out, original = {}, explore.make_prior
    for label, window in [("hull", None)] + [(f"sections {k}", k) for k in windows]:
        if window is not None:
            # the wraps' planes come from assess, as in a session
            explore.make_prior = lambda prior, table=None, sections=(), k=window: \
                SectionHullMean(table=table, sections=sections, window=k)
        try:
            out[label] = surface_scores(explore.assess(obs, [], settings).isosurface,
                                        truth)["f5"]
        finally:
            explore.make_prior = original
    return name, len(obs), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--windows", default="2,3,4")
    parser.add_argument("--objects", nargs="*", default=None)
    args = parser.parse_args(argv)
    from posecom.evaluation.bench import map_jobs
    from posecom.scene.testset import generality_set

    names = args.objects or generality_set()
    windows = [int(k) for k in args.windows.split(",")]
    rows = [None] * len(names)

    def report(i, row):
        rows[i] = row
        print(f"  {row[0]} done", file=sys.stderr, flush=True)

    map_jobs(score, [(n, windows) for n in names], args.jobs, report, names=names)
    labels = list(rows[0][2])
    print("| object | wraps | " + " | ".join(f"F5, {lab}" for lab in labels) + " |")
    print("|---|---|" + "---|" * len(labels))
    for name, wraps, f5 in rows:
        print(f"| {name} | {wraps} | " + " | ".join(f"{f5[lab]:.3f}" for lab in labels) + " |")
    for lab in labels:
        v = np.array([r[2][lab] for r in rows])
        print(f"{lab}: median {np.median(v):.3f}, minimum {v.min():.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
