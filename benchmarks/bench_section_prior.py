"""A prior mean from the wraps' cross-sections against the hull of all contacts.

    python benchmarks/bench_section_prior.py [--jobs 2] [--windows 2,3,4] [--objects NAME ...]

The default prior (posecom.gpis.prior.HullMean) is the convex hull of every contact, its
foot continued to the table: it fills every concavity between the wraps. The alternative
measured here is the union of the hulls of the contacts of ``k`` adjacent wrapped tilts (a
window sliding over the tilts that touched the object, ordered from the table up), so a
concavity that lies between sections is left outside. Each member of the generality set
(posecom.scene.testset, all 24 unless ``--objects`` names some) runs one default session
(seed 0, the workspace region); its final wraps are then fitted cold (the session's final
fit, posecom.session.explore.assess) once per prior, the benchmark substituting the prior of
that fit. Prints per object the F-score@5 mm of each prior and, per prior, the median and the
minimum over the set.
"""

import argparse
import sys

import numpy as np

from posecom.gpis.prior import FOOT_BAND, MIN_HULL_VOLUME, HullMean

#: Largest distance (m) of a contact from its wrap's plane (contacts lie on it; thinning moves
#: a merged row by under a voxel of 1 mm).
ON_PLANE = 0.002


class SectionHullMean(HullMean):
    """clip(s / w, -1, 1), s the signed distance to a union of hulls of adjacent sections.

    ``sections`` is one (tilt, plane point, plane normal) per wrap; contacts are grouped by
    the plane they lie on, groups ordered by tilt, and every ``window`` consecutive groups
    give one hull (with the foot projected on the table, as HullMean's). s = min over the
    hulls of max over its facets: its sign is exact.
    """

    name = "sections"

    def __init__(self, width=0.005, table=None, sections=(), window=2):
        super().__init__(width, table)
        self.sections, self.window = sections, window

    def fit(self, X, y):
        from scipy.spatial import ConvexHull, QhullError

        super().fit(X, y)
        P = np.asarray(X, float)[np.asarray(y) == 0]
        self.hulls_ = [] if self.equations_ is None else [self.equations_]
        if self.equations_ is None or not len(self.sections):
            return self
        tilt = np.array([t for t, _, _ in self.sections])
        point = np.array([p for _, p, _ in self.sections])
        normal = np.array([n for _, _, n in self.sections])
        off = np.abs(P @ normal.T - np.sum(normal * point, axis=1))
        nearest = off.argmin(axis=1)
        on = off[np.arange(len(P)), nearest] < ON_PLANE
        groups = [P[on & np.isin(nearest, np.flatnonzero(np.isclose(tilt, t)))]
                  for t in np.unique(np.round(tilt, 9))]
        groups = [g for g in groups if len(g)]
        low, hulls = P[:, 2].min(), []
        for i in range(max(1, len(groups) - self.window + 1)):
            Q = np.vstack(groups[i:i + self.window])
            if self.table is not None:
                foot = Q[Q[:, 2] <= low + FOOT_BAND * self.width].copy()
                foot[:, 2] = self.table
                Q = np.vstack([Q, foot])
            try:
                hull = ConvexHull(Q)
            except QhullError:
                continue
            if hull.volume > MIN_HULL_VOLUME:
                hulls.append(hull.equations)
        self.hulls_ = hulls or self.hulls_
        return self

    def signed_distance(self, X):
        X = np.asarray(X, float)
        return np.min([(X @ E[:, :3].T + E[:, 3]).max(axis=1) for E in self.hulls_], axis=0)

    def __call__(self, X):
        return np.clip(self.signed_distance(np.asarray(X, float).reshape(-1, 3)) / self.width,
                       -1.0, 1.0)


def score(name, windows):
    """(name, wraps, {prior: F5}) of one member: a session, then one final fit per prior."""
    import posecom.session.explore as explore
    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.simulator.session import simulated_session

    obj, spec, settings = testset_object(name), get_preset("default"), explore.SessionSettings()
    session, _ = simulated_session(obj, spec, settings)
    obs = list(session.observations)
    truth = GroundTruth.of(obj, spec, 5000, region=settings.region)
    sections = [(o.tilt, np.asarray(o.plane_point), np.asarray(o.plane_normal)) for o in obs]
    out, original = {}, explore.make_prior
    for label, window in [("hull", None)] + [(f"sections {k}", k) for k in windows]:
        if window is not None:
            explore.make_prior = lambda prior, table=None, k=window: SectionHullMean(
                table=table, sections=sections, window=k)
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
