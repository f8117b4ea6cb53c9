"""Dense sessions end to end: the ``dense`` robot (1 mm taxels) and 20 k recorded contacts.

Run ``python benchmarks/bench_dense.py`` (``--objects bottle`` for one object, ``--skip-session``
or ``--skip-recorded`` for one half, ``--seeds N`` for the sessions with seeds 0..N-1 and
``--jobs 2`` to run two at a time). Two tables (docs/scale.md):

1. **Dense session** per object: ``posecom run --object NAME --config dense --planes 12`` (24
   candidate wraps) beside the same with ``--config default``: wraps, T rows, session seconds,
   F-score@5 mm and Chamfer of ``posecom evaluate``. Goal: the dense session within 2 minutes
   and at least as accurate as the default one. With ``--seeds N`` (N > 1) a row per seed,
   then per object and preset the median wraps, T rows, seconds, F5 and Chamfer over the
   seeds and the least F5, and per object the paired difference dense - default of F5 seed
   by seed: its median and on how many seeds the dense session is at least as accurate.
2. **Recorded high-rate data**: the bottle wrapped on the 24 wraps of 12 planes by a skin of
   ``--taxel`` spacing (0.03 mm: about 20 k contacts), written as ``wraps.json``, then
   ``posecom estimate --data wraps.json --planes 12``: contacts, seconds, peak memory of the
   process (``ru_maxrss`` of the child) and the estimate's F-score@5 mm and Chamfer against
   the whole true mesh. Goal: within 3 minutes and 4 GB.

Every command runs as a user would run it (a fresh ``posecom`` process).
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from statistics import median

from posecom.evaluation.engines import worker_blas_threads

POSECOM = [sys.executable, "-c", "from posecom.cli import main; main()"]
SESSION_GOAL_S = 120.0
RECORDED_GOAL_S, RECORDED_GOAL_GB = 180.0, 4.0


def _thread_env(threads):
    """This process's environment with BLAS on ``threads`` threads (None: as it is)."""
    if threads is None:
        return None
    return {**os.environ, "OPENBLAS_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}


def posecom(*args, threads=None):
    """Run ``posecom ARGS`` in a fresh process: (seconds, peak bytes of that process); its BLAS
    on ``threads`` threads if given (one process of several at a time: their share of the
    cores, posecom.evaluation.engines.worker_blas_threads)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    subprocess.run([*POSECOM, *map(str, args)], check=True, stdout=subprocess.DEVNULL,
                   env=_thread_env(threads))
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return seconds, max(peak, before) * 1024  # ru_maxrss of the largest child so far


def scores(out, threads=None):
    """F5 and Chamfer (mm) of ``posecom evaluate OUT`` (its BLAS as in :func:`posecom`)."""
    subprocess.run([*POSECOM, "evaluate", str(out)], check=True, stdout=subprocess.DEVNULL,
                   env=_thread_env(threads))
    final = json.loads((Path(out) / "metrics.json").read_text())
    final = final.get("final", final)
    return final["f5"], final["chamfer_mm"]


def mesh_scores(ply, mesh):
    """F5 and Chamfer (mm) of an estimate's mesh against the true one (``posecom evaluate``
    would replan every wrap with the recorded 0.03 mm skin to find the reachable part)."""
    import numpy as np
    import trimesh

    from posecom.evaluation import metrics

    est = trimesh.load(ply, process=False)
    args = (np.asarray(est.vertices), np.asarray(est.faces), np.asarray(mesh.vertices),
            np.asarray(mesh.faces))
    return (float(metrics.mesh_f_score(*args, thresholds=0.005).f[0]),
            1e3 * float(metrics.mesh_chamfer(*args)))


def session(name, config, seed, work, threads=None):
    """``posecom run`` of one object, preset and seed, then ``posecom evaluate``: a row."""
    out = work / f"{name}-{config}-{seed}"
    seconds, _ = posecom("run", "--object", name, "--config", config, "--planes", 12,
                         "--seed", seed, "--no-figures", "--out", out, threads=threads)
    iterations = json.loads((out / "session.json").read_text())["iterations"]
    f5, chamfer = scores(out, threads)
    return {"object": name, "robot": config, "seed": seed, "wraps": len(iterations),
            "rows": sum(iterations[-1]["points"].values()), "seconds": seconds, "f5": f5,
            "chamfer": chamfer}


def session_rows(objects, work, seeds=1, jobs=1):
    """One row per object, preset and seed (a ``seed`` column with more than one seed), in
    that order; ``jobs`` sessions at a time (their seconds then share the cores)."""
    runs = [(name, config, seed) for name in objects for seed in range(seeds)
            for config in ("default", "dense")]
    seed_col = ("| seed ", "|---") if seeds > 1 else ("", "")
    print(f"| object | robot {seed_col[0]}| wraps | T rows | session s | F5 | Chamfer mm |")
    print(f"|---|---{seed_col[1]}|---|---|---|---|---|")
    rows = []
    threads = worker_blas_threads(jobs) if jobs > 1 else None
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for r in pool.map(lambda run: session(*run, work, threads), runs):
            seed = f"| {r['seed']} " if seeds > 1 else ""
            print(f"| {r['object']} | {r['robot']} {seed}| {r['wraps']} | {r['rows']:,} | "
                  f"{r['seconds']:.1f} | {r['f5']:.3f} | {r['chamfer']:.2f} |", flush=True)
            rows.append(r)
    return rows


def seed_summary(rows):
    """Over the seeds: per object and preset the medians (and the least F5), then per object
    the paired difference dense - default of F5, seed by seed."""
    objects = list(dict.fromkeys(r["object"] for r in rows))
    runs = {(r["object"], r["robot"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    print(f"\nOver seeds {seeds[0]}..{seeds[-1]} (medians):\n")
    print("| object | robot | wraps | T rows | session s | F5 | min F5 | Chamfer mm |")
    print("|---|---|---|---|---|---|---|---|")
    for name in objects:
        for config in ("default", "dense"):
            of = [runs[name, config, s] for s in seeds]
            med = {k: median(r[k] for r in of) for k in ("wraps", "rows", "seconds", "f5",
                                                          "chamfer")}
            print(f"| {name} | {config} | {med['wraps']:g} | {med['rows']:,.0f} | "
                  f"{med['seconds']:.1f} | {med['f5']:.3f} | {min(r['f5'] for r in of):.3f} "
                  f"| {med['chamfer']:.2f} |")
    print("\n| object | F5 dense - default, seed by seed | median | dense >= default |")
    print("|---|---|---|---|")
    for name in objects:
        diff = [runs[name, "dense", s]["f5"] - runs[name, "default", s]["f5"] for s in seeds]
        print(f"| {name} | {', '.join(f'{d:+.3f}' for d in diff)} | {median(diff):+.3f} | "
              f"{sum(d >= 0 for d in diff)} of {len(diff)} |")


def recorded_row(taxel, work):
    from posecom.io import wraps_document, write_json
    from posecom.robot.spec import get_preset
    from posecom.scene.objects import builtin_object
    from posecom.session.settings import SessionSettings
    from posecom.simulator.session import plan_wrap, planes_for

    obj = builtin_object("bottle")
    spec = get_preset("default").replace(taxel_spacing=taxel, name="custom")
    start = time.perf_counter()
    results = [plan_wrap(obj.distance, spec, p)
               for p in planes_for(spec, SessionSettings().region, 12)]
    contacts = sum(len(r.contacts) for r in results)
    path = work / "wraps.json"
    write_json(path, wraps_document(spec, obj, results))
    made = time.perf_counter() - start
    out = work / "recorded"
    seconds, peak = posecom("estimate", "--data", path, "--planes", 12, "--out", out)
    f5, chamfer = mesh_scores(out / "estimate.ply", obj.mesh)
    print("| contacts | taxel mm | wraps.json MB | made in s | estimate s | peak GB | F5 | "
          "Chamfer mm |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {contacts:,} | {taxel * 1e3:g} | {path.stat().st_size / 1e6:.0f} | {made:.0f} | "
          f"{seconds:.1f} | {peak / 1e9:.2f} | {f5:.3f} | {chamfer:.2f} |")
    print(f"goal: within {RECORDED_GOAL_S:.0f} s and {RECORDED_GOAL_GB:g} GB")


def thinning_rows():
    """The bottle's 24 wraps by a 2 mm and a 0.2 mm skin: one cold fit, with and without
    thinning (docs/scale.md, "Thinning")."""
    import dataclasses

    import numpy as np

    from posecom.evaluation import metrics
    from posecom.evaluation.evaluate import surface_scores
    from posecom.io import observation_from_record
    from posecom.robot.spec import get_preset
    from posecom.scene.objects import builtin_object
    from posecom.session.explore import assess, session_training_set
    from posecom.session.settings import SessionSettings
    from posecom.simulator.session import plan_wrap, planes_for

    obj = builtin_object("bottle")
    print("| taxel mm | thin | rows of T | sigma_f | l mm | sigma_n | F5 |")
    print("|---|---|---|---|---|---|---|")
    for taxel in (0.002, 0.0002):
        spec = get_preset("default").replace(taxel_spacing=taxel, name="custom")
        base = SessionSettings()
        wraps = [observation_from_record(plan_wrap(obj.distance, spec, p).to_dict())
                 for p in planes_for(spec, base.region, 12)]
        truth = _Truth(obj, np.concatenate([w.contact_points for w in wraps]), metrics)
        for thin in (None, base.thin):
            s = dataclasses.replace(base, thin=thin, gpis="exact")
            a = assess(wraps, [], s, vertex_std=False)
            m = a.model
            print(f"| {taxel * 1e3:g} | {'none' if thin is None else f'{thin * 1e3:g} mm'} | "
                  f"{len(session_training_set(wraps, s)):,} | {m.sigma_f_:.3f} | "
                  f"{m.length_scale_ * 1e3:.1f} | {m.sigma_n_:.4f} | "
                  f"{surface_scores(a.isosurface, truth)['f5']:.3f} |", flush=True)


class _Truth:
    """What :func:`posecom.evaluation.evaluate.surface_scores` needs of a truth: the outer
    surface."""

    def __init__(self, obj, contacts, metrics):
        import numpy as np

        self.obj, self.contacts = obj, contacts
        self.samples = metrics.outer_surface_samples(obj.vertices, obj.faces, 5000,
                                                     np.random.default_rng(0))
        self.samples_reachable = metrics.reachable_mask(self.samples, contacts)
        self._metrics = metrics

    def reachable(self, points):
        return self._metrics.reachable_mask(points, self.contacts)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="bottle,apple,sphere,bunny,pentagon,vase")
    parser.add_argument("--taxel", type=float, default=3e-5,
                        help="taxel spacing (m) of the recorded skin")
    parser.add_argument("--seeds", type=int, default=1,
                        help="sessions with seeds 0..N-1 (posecom run --seed); N > 1 adds "
                        "the medians over the seeds and the paired dense - default F5")
    parser.add_argument("--jobs", type=int, default=1,
                        help="sessions at a time (their seconds then share the cores)")
    parser.add_argument("--skip-session", action="store_true")
    parser.add_argument("--skip-recorded", action="store_true")
    parser.add_argument("--thinning", action="store_true",
                        help="only the thinning table (docs/scale.md)")
    args = parser.parse_args(argv)
    if args.thinning:
        thinning_rows()
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if not args.skip_session:
            objects = [o for o in args.objects.split(",") if o]
            rows = session_rows(objects, work, args.seeds, args.jobs)
            if args.seeds > 1:
                seed_summary(rows)
            print(f"goal: the dense session within {SESSION_GOAL_S:.0f} s, F5 >= the default's")
        if not args.skip_recorded:
            recorded_row(args.taxel, work)


if __name__ == "__main__":
    main()
