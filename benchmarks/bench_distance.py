"""Closest-point throughput: posecom's SurfaceDistance (libigl AABB) vs trimesh.proximity.

Run: ``python benchmarks/bench_distance.py`` (add ``--quick`` for fewer repetitions).

For each mesh (the built-in apple, the built-in sphere subdivided to ~80 k faces, and the
Stanford bunny of ``shared/meshes`` when present, fitted like the built-ins) it prints

* queries/s for 10 k points uniform in the query region, median of 5 runs, for both engines,
  and their ratio ours/trimesh; and ours for 10 k points near the surface (the planner's case:
  points far inside an object are the AABB tree's slowest queries);
* the wall time of one 50-point ``SurfaceDistance.query`` call (median over 1000 calls), and on a
  12-face box the fixed per-call cost split into the libigl call and the Python wrapper;
* the largest distance difference between the engines, as a sanity check (trimesh's candidate
  search is approximate; SurfaceDistance is exact, see tests/scene/test_geometry.py).

``trimesh.proximity`` needs the optional ``rtree`` package, which posecom does not require; without
it the trimesh columns read n/a.
"""

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from posecom.region import DEFAULT_REGION
from posecom.scene.geometry import SurfaceDistance
from posecom.scene.objects import builtin_object, load_mesh

STANFORD = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "stanford-bunny.obj"


def stanford_path():
    for p in (STANFORD, Path("/work/shared/meshes/stanford-bunny.obj")):
        if p.is_file():
            return p
    return None


def meshes():
    yield "apple (built-in)", builtin_object("apple").mesh
    yield "sphere, subdivided", builtin_object("sphere").mesh.subdivide(iterations=2)
    path = stanford_path()
    if path is not None:
        yield "stanford bunny", load_mesh(path, y_up=True, fit_region=True, recentre=True).mesh


def median_time(fn, runs, budget=float("inf")):
    """Median wall time (s) of ``runs`` runs, stopping early once ``budget`` seconds are spent."""
    times = []
    while len(times) < runs and (not times or sum(times) < budget):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), len(times)


def trimesh_closest(mesh, points, chunk=500):
    """trimesh.proximity.closest_point in chunks (it refuses large candidate sets at once)."""
    return np.concatenate([trimesh.proximity.closest_point(mesh, points[i:i + chunk])[1]
                           for i in range(0, len(points), chunk)])


def per_call_us(fn, calls):
    """Median wall time of one call (us), timing each call separately."""
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times)) * 1e6


def have_rtree():
    try:
        import rtree  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 run and 200 calls")
    args = parser.parse_args(argv)
    runs, calls = (1, 200) if args.quick else (5, 1000)
    budget = 30.0  # seconds of trimesh timing per mesh
    rng = np.random.default_rng(0)
    lo, hi = DEFAULT_REGION[:, 0], DEFAULT_REGION[:, 1]
    points = rng.uniform(lo, hi, (10_000, 3))
    small = rng.uniform(lo, hi, (50, 3))
    use_trimesh = have_rtree()

    print(f"posecom SurfaceDistance vs trimesh {trimesh.__version__} proximity.closest_point; "
          f"{len(points)} points uniform in the region; median of {runs} runs; "
          f"{os.cpu_count()} CPUs; python {sys.version.split()[0]}")
    header = (f"{'mesh':<20} {'faces':>7} {'ours q/s':>11} {'trimesh q/s':>12} "
              f"{'ours/trimesh':>13} {'ours near q/s':>13} {'50-pt call us':>14} "
              f"{'max |dd| m':>11}")
    print(header)
    print("-" * len(header))
    for name, mesh in meshes():
        sd = SurfaceDistance(mesh.vertices, mesh.faces)
        sd.query(points[:10])  # warm up
        t_ours, _ = median_time(lambda sd=sd: sd.query(points), runs)
        near = sd.query(points)[1] + rng.normal(0.0, 0.003, points.shape)  # as the planner asks
        t_near, _ = median_time(lambda sd=sd, near=near: sd.query(near), runs)
        call = per_call_us(lambda sd=sd: sd.query(small), calls)
        if use_trimesh:
            mesh.triangles_tree  # build the r-tree outside the timing  # noqa: B018
            out = {}

            def run(m=mesh, out=out):
                out["d"] = trimesh_closest(m, points)

            t_tm, n_tm = median_time(run, runs, budget)
            d_tm = out["d"]
            dd = float(np.max(np.abs(d_tm - sd.distance(points))))
            tm_cols = f"{len(points) / t_tm:>10,.0f}{'*' if n_tm < runs else ' ':<2}" \
                      f"{t_tm / t_ours:>12.1f}x"
            dd_col = f"{dd:>11.1e}"
        else:
            tm_cols = f"{'n/a':>12} {'n/a':>13}"
            dd_col = f"{'n/a':>11}"
        print(f"{name:<20} {len(mesh.faces):>7,} {len(points) / t_ours:>11,.0f} {tm_cols} "
              f"{len(points) / t_near:>13,.0f} {call:>14.1f} {dd_col}")
    box = trimesh.creation.box(extents=(0.02, 0.02, 0.02)).apply_translation([0.05, 0.05, 0.01])
    sd = SurfaceDistance(box.vertices, box.faces)
    call = per_call_us(lambda: sd.query(small), calls)
    bare = per_call_us(lambda: sd._sqd(sd.vertices, sd.faces, small), calls)
    print(f"per-call overhead, 50 points on a 12-face box (median of {calls} calls): "
          f"query {call:.1f} us = libigl call {bare:.1f} us + Python wrapper {call - bare:.1f} us")
    if not use_trimesh:
        print("trimesh.proximity needs rtree (pip install rtree) for the comparison")
    else:
        print(f"* fewer trimesh runs (time budget {budget:.0f} s per mesh); max |dd|: largest "
              f"difference of the distances (ours equals the brute-force reference)")
    print("ours/trimesh = speed-up of SurfaceDistance (trimesh time / our time); 50-pt call ="
          f" one query of 50 random points, median over {calls} calls; near = the same number of"
          " points within a few mm of the surface (N(0, 3 mm) about closest points)")


if __name__ == "__main__":
    main()
