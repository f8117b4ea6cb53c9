"""Sessions on the generality test set (objects nobody tuned on), scored against the truth.

    python benchmarks/bench_generality.py [--jobs 2] [--objects can mug ...] [--out table.md]
                                          [--seed 0] [--max-wraps N] [--held-out DRAW]
                                          [--strategies active random sequential]

Runs one simulated session per member of posecom.scene.testset.generality_set() (or the
``--objects`` given, or the 12 meshes of held-out draw ``--held-out``: held_out_set) with
the query region set to the workspace box x, y in [0, 0.2] m, z in [0, 0.3] m, and prints
the Markdown table: object, extents, wraps, stop reason, F-score@5 mm, Chamfer distance,
session time, then the median / minimum F-score line. The table is also written to ``--out``
if given.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from posecom.errors import PosecomError
from posecom.evaluation.generality import format_table, run_set, write_table
from posecom.region import resolve_region
from posecom.scene.testset import generality_set, held_out_set
from posecom.session.settings import SessionSettings


def _setting_value(text):
    """A --setting value: true / false / none, an int, a float, else the string itself."""
    named = {"true": True, "false": False, "none": None}
    if text.lower() in named:
        return named[text.lower()]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--objects", nargs="+", metavar="NAME",
                        help="a subset of the set's members (default: all)")
    parser.add_argument("--held-out", type=int, metavar="DRAW",
                        help="12 pybullet meshes outside the set (held-out draw DRAW, 1-40)")
    parser.add_argument("--strategies", nargs="+", metavar="NAME",
                        help="compare these strategies (active, random, sequential): every "
                             "member once per strategy, and a table per strategy")
    parser.add_argument("--out", help="also write the Markdown table to this file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-wraps", type=int, default=None)
    parser.add_argument("--region", default="workspace",
                        help="query region: a name (workspace, paper) or six numbers")
    parser.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                        help="a SessionSettings field, e.g. prior=zero, stop=paper, "
                             "final_fit=warm, region_points=true (repeatable)")
    args = parser.parse_args(argv)
    if args.held_out is not None and args.objects:
        parser.error("--objects and --held-out both choose the members: give one")
    names = (held_out_set(args.held_out) if args.held_out is not None
             else args.objects or generality_set())
    kwargs = {"region": tuple(map(tuple, resolve_region(args.region).tolist()))}
    for item in args.setting:
        key, _, value = item.partition("=")
        kwargs[key] = _setting_value(value)
    if args.max_wraps is not None:
        kwargs["max_wraps"] = args.max_wraps
    try:  # a wrong key or value once, here, rather than in every row
        SessionSettings(**kwargs)
    except TypeError as err:
        parser.error(f"--setting: {err} (the fields: posecom.session.settings.SessionSettings)")
    start = time.perf_counter()
    rows = run_set(names, jobs=args.jobs, echo=lambda line: print(line, file=sys.stderr),
                   seed=args.seed, strategies=args.strategies, **kwargs)
    wall = time.perf_counter() - start
    text = write_table(rows, args.out) if args.out else format_table(rows)
    if args.out:  # every score of every row, for what the table leaves out
        Path(args.out).with_suffix(".json").write_text(json.dumps(rows, indent=1))
    extra = {k: v for k, v in kwargs.items() if k != "region"}
    print(text + f"\nWall time {wall:.0f} s with {args.jobs} job(s), region {args.region}, "
          f"settings {extra or 'default'}.")


if __name__ == "__main__":
    try:
        main()
    except PosecomError as err:  # a wrong member name or setting: one line, as the CLI's
        sys.exit(f"error: {err}")
