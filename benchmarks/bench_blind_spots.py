"""Where no wrap touches: the blind spots of the wrap set, and the mug's ceiling.

    python benchmarks/bench_blind_spots.py [--jobs 2] [--objects NAME ...] [--out table.md]
                                           [--figure docs/img/blind-spot.png]
                                           [--directions ccw,cw]

Two measurements on the generality set (posecom.scene.testset, all 24 members unless
``--objects`` names some; the workspace region and its candidate wraps: 16 tilts in the
directions of ``--directions``, by default the three of the default wrap set):

1. **The untouched perimeter.** For every candidate plane that cuts the true mesh, the true
   cross-section is sampled every 1 mm (its outer surface only, as the F-scores: faces inside
   other parts of the same mesh are left out, docs/metrics.md) and a sample counts as touched
   when a contact of one of the plane's wraps (planned on the true mesh) lies within 5 mm of
   it. Of the untouched length, the *base-facing* part is where the mesh's outward normal
   points toward the robot's base point (n . (base - p) > 0). Per object: the untouched share
   of all cut length, and the base-facing share of the untouched length.
2. **The mug's ceiling.** A touch-only estimate is a closed surface; the best one can be is the
   exact outside of the object. For the generated mug (hollow, 5 mm wall) that is the solid
   cylinder to the rim with its handle. Its F-scores against the true outer surface (the metric
   of the generality table, docs/metrics.md) say what the table's F5 can mean for the mug.

Prints one Markdown table per measurement.
"""

import argparse
import sys
import types

import numpy as np

#: Distance (m) within which a contact touches a perimeter sample: the F-score threshold.
TOUCH = 0.005
#: Spacing (m) of the perimeter samples.
STEP = 0.001


def perimeter(mesh, plane):
    """Samples (k, 3) of the true cross-section on ``plane`` and the length (k,) each stands for.

    Each segment of the section gets ceil(length / STEP) evenly spaced samples that share its
    length, so a finely triangulated part weighs by its length, not by its triangles.
    """
    section = mesh.section(plane_origin=plane.origin, plane_normal=plane.normal)
    if section is None:
        return np.zeros((0, 3)), np.zeros(0)
    pieces, weights = [], []
    for line in section.discrete:
        seg = np.diff(line, axis=0)
        length = np.linalg.norm(seg, axis=1)
        for a, d, n, w in zip(line[:-1], seg, np.maximum(1, np.ceil(length / STEP)).astype(int),
                              length, strict=True):
            pieces.append(a + d * (np.arange(n)[:, None] / n))
            weights.append(np.full(n, w / n))
    if not pieces:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(pieces), np.concatenate(weights)


def untouched(name, directions=None):
    """(object, cut length m, untouched share, base-facing share of the untouched)."""
    import trimesh
    from scipy.spatial import cKDTree

    from posecom.evaluation.metrics import OUTER_FACE_OFFSET, inside
    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.session.settings import SessionSettings
    from posecom.simulator.session import planes_for
    from posecom.wrapping.planner import plan_wrap

    obj, spec = testset_object(name), get_preset("default")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    planes = planes_for(spec, np.asarray(SessionSettings().region), directions=directions)
    base = spec.base[:3, 3]
    total = free = facing = 0
    for index in sorted({p.index for p in planes}):
        pair = [p for p in planes if p.index == index]
        samples, weight = perimeter(mesh, pair[0])
        if len(samples):  # only the outer surface, as the F-scores (docs/metrics.md)
            _, _, face = obj.distance.query(samples)
            n = mesh.face_normals[face] * OUTER_FACE_OFFSET
            outer = ~(inside(obj.vertices, obj.faces, samples + n)
                      & inside(obj.vertices, obj.faces, samples - n))
            samples, weight = samples[outer], weight[outer]
        if len(samples) == 0:
            continue
        contacts = np.concatenate([plan_wrap(obj.distance, spec, p).contacts.point
                                   for p in pair] + [np.zeros((0, 3))])
        hit = (cKDTree(contacts).query(samples)[0] <= TOUCH if len(contacts)
               else np.zeros(len(samples), bool))
        _, _, face = obj.distance.query(samples[~hit])
        normal = mesh.face_normals[face]
        faces_base = np.sum(normal * (base - samples[~hit]), axis=1) > 0
        total, free = total + weight.sum(), free + weight[~hit].sum()
        facing += weight[~hit][faces_base].sum()
    return name, total, free / max(total, 1e-12), facing / max(free, 1e-12)


def mug_ceiling():
    """F-scores of the mug's exact outside against its true outer surface."""
    import trimesh

    from posecom.evaluation.evaluate import GroundTruth, surface_scores
    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.session.settings import SessionSettings

    obj, spec = testset_object("mug"), get_preset("default")
    truth = GroundTruth.of(obj, spec, 5000, region=SessionSettings().region)
    parts = trimesh.Trimesh(obj.vertices, obj.faces).split(only_watertight=False)
    cup, handle = sorted(parts, key=lambda p: p.bounds[1, 0])  # the handle reaches farthest in x
    (x0, y0, z0), (x1, y1, z1) = cup.bounds
    solid = trimesh.creation.cylinder(radius=0.5 * (x1 - x0), height=z1 - z0, sections=256)
    solid.apply_translation([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1)])
    rows = []
    for label, mesh in (("solid cup to the rim, with the handle", trimesh.util.concatenate(
            [solid, handle])), ("solid cup to the rim, no handle", solid)):
        iso = types.SimpleNamespace(vertices=mesh.vertices, faces=mesh.faces, empty=False)
        s = surface_scores(iso, truth)
        rows.append((label, s["f2"], s["f5"], s["f10"], s["chamfer_mm"]))
    return rows


def figure(path, name="cone", indices=(0, 2, 5)):
    """The true cross-section, every direction's wrap and its contacts on a few planes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import trimesh

    from posecom.robot.spec import get_preset
    from posecom.scene.testset import testset_object
    from posecom.session.settings import SessionSettings
    from posecom.simulator.session import planes_for
    from posecom.wrapping.planner import plan_wrap

    obj, spec = testset_object(name), get_preset("default")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    planes = planes_for(spec, np.asarray(SessionSettings().region))
    fig, axes = plt.subplots(1, len(indices), figsize=(4.2 * len(indices), 4.4))
    for ax, index in zip(np.atleast_1d(axes), indices, strict=True):
        for plane, colour in zip([p for p in planes if p.index == index], "rbg", strict=False):
            if colour == "r":
                for line in mesh.section(plane_origin=plane.origin,
                                         plane_normal=plane.normal).discrete:
                    ax.plot(*plane.to_plane(line).T, "k", lw=1.2)
            wrap = plan_wrap(obj.distance, spec, plane)
            ax.plot(*plane.to_plane(wrap.arm_points).T, colour, lw=0.8,
                    label=f"{plane.direction} arm")
            ax.plot(*plane.to_plane(wrap.contacts.point).T, colour + ".", ms=4)
        ax.plot(0, 0, "k^", label="base")
        ax.set_title(f"{name}, plane {index} (tilt {np.degrees(plane.tilt):.1f} deg)")
        ax.set_xlabel("u along the base tangent (m)")
        ax.set_ylabel("w in the plane (m)")
        ax.set_aspect("equal")
        ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--objects", nargs="*", default=None)
    parser.add_argument("--out", default=None, help="also write the tables to this file")
    parser.add_argument("--figure", default=None,
                        help="also draw the cone's wraps on three planes into this PNG")
    parser.add_argument("--directions", default=None,
                        help="wrap directions, e.g. ccw,cw (the paper's two); default the "
                             "default wrap set's")
    args = parser.parse_args(argv)
    directions = None if args.directions is None else args.directions.split(",")
    if args.figure:
        figure(args.figure)
    from posecom.evaluation.bench import map_jobs
    from posecom.scene.testset import generality_set

    names = args.objects or generality_set()
    rows = [None] * len(names)

    def report(i, row):
        rows[i] = row
        print(f"  {row[0]}: {row[2]:.1%} of the cut untouched", file=sys.stderr, flush=True)

    map_jobs(untouched, [(n, directions) for n in names], args.jobs, report, names=names)
    lines = ["| object | cut length (m) | untouched | of it, base-facing |", "|---|---|---|---|"]
    lines += [f"| {n} | {length:.2f} | {u:.1%} | {f:.1%} |" for n, length, u, f in rows]
    share = np.array([r[2] for r in rows])
    facing = np.array([r[3] for r in rows])
    lines += ["", f"{len(rows)} objects: untouched median {np.median(share):.1%} (max "
              f"{share.max():.1%}); base-facing share of it median {np.median(facing):.1%} "
              f"(min {facing.min():.1%}).", ""]
    lines += ["| mug, an exact outside | F-score@2 mm | F-score@5 mm | F-score@10 mm "
              "| Chamfer (mm) |", "|---|---|---|---|---|"]
    lines += [f"| {a} | {b:.3f} | {c:.3f} | {d:.3f} | {e:.2f} |" for a, b, c, d, e in mug_ceiling()]
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
