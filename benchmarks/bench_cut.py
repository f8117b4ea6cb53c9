"""The plane uncertainty u against the spacing of its samples along the cut.

    python benchmarks/bench_cut.py [--objects sphere,bottle,can,mug] [--wraps 12]

u is the mean posterior std along a plane's cut of the isosurface (paper 3.4), sampled in cubes
of side ``spacing`` (:func:`posecom.gpis.surface.plane_cut`: one sample per cube, the
length-weighted centroid of the cut's pieces in it). Per object: a session of ``--wraps`` wraps
(the defaults otherwise), then u of every candidate plane on its final estimate (the 4 mm
grid) at cube sides of 2, 4, 5 and 8 mm (at most l / 2), beside the u of 2 mm cubes: the
number of samples, the time of the std, and the largest and median |u - u_2mm| in units of
sigma_f (the stopping rule compares u / sigma_f with 0.15). Prints a Markdown table
(docs/estimation.md, "Speed").
"""

import argparse
import time

import numpy as np

SPACINGS = (0.002, 0.004, 0.005, 0.008)


def session(name, wraps):
    """(explorer) of a default session on a built-in or generality-set object."""
    from posecom.robot.spec import get_preset
    from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
    from posecom.scene.testset import testset_object
    from posecom.session.explore import SessionSettings
    from posecom.simulator.session import simulated_session

    obj = builtin_object(name) if name in BUILTIN_OBJECTS else testset_object(name)
    s, _ = simulated_session(obj, get_preset("default"), SessionSettings(seed=0,
                                                                         max_wraps=wraps))
    return s.explorer_


def rows(name, wraps):
    """Table rows of one object: one per spacing."""
    from posecom.gpis.surface import plane_uncertainties

    explorer = session(name, wraps)
    a = explorer.assessment_
    planes = [(p.point, p.normal) for p in explorer.candidates]
    sf = a.model.sigma_f_
    out, ref, done = [], None, set()
    for spacing in SPACINGS:
        spacing = min(spacing, 0.5 * a.model.length_scale_)  # plane_uncertainties' cap
        if round(spacing, 6) in done:
            continue
        done.add(round(spacing, 6))
        start = time.perf_counter()
        u, counts = plane_uncertainties(a.model, a.isosurface, planes, spacing=spacing)
        seconds = time.perf_counter() - start
        ref = u if ref is None else ref
        d = np.abs(u - ref)[np.isfinite(ref)] / sf
        out.append(f"| {name} | {len(a.training_set):,} | {1e3 * a.model.length_scale_:.1f} | "
                   f"{1e3 * spacing:.1f} | {int(counts.sum()):,} | {seconds:.2f} | "
                   f"{d.max():.4f} | {np.median(d):.5f} |")
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="sphere,bottle,can,mug")
    parser.add_argument("--wraps", type=int, default=12)
    args = parser.parse_args()
    print("| object | T rows | l (mm) | cube (mm) | samples | std s | max |du| / sigma_f | "
          "median |du| / sigma_f |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.objects.split(","):
        for line in rows(name, args.wraps):
            print(line, flush=True)


if __name__ == "__main__":
    main()
