"""How T changes from one wrap to the next: could a fit extend the previous factor?

    python benchmarks/bench_increments.py [--object can] [--seed 0]

A Cholesky factor can be extended by new rows in O(m^2 k) only if the old rows stay, in their
order, and the hyperparameters stay. The second holds between re-optimisations (as
``posecom.gpis.local`` schedules them); this measures the first on a default session. Per wrap:
the rows of T before it, the rows it deleted (generated points that a new contact contradicts,
thinning voxels that a new point moved: :func:`posecom.gpis.data.training_set`), the position
of the first deleted row in the order the rows arrived (as a fraction of m: the factor of the
rows before it is kept, everything after it is refactorised) and the rows it added.
"""

import argparse

import numpy as np


def increments(observations, settings):
    """Per wrap from the second: (m before, deleted, first deleted / m, added)."""
    from posecom.session.explore import session_training_set

    out, history = [], None
    for k in range(1, len(observations) + 1):
        T = session_training_set(observations[:k], settings, require_contact=False)
        rows = [r.tobytes() for r in np.column_stack([T.X, T.y])]
        if history is not None:
            present, old = set(rows), set(history)
            gone = [i for i, r in enumerate(history) if r not in present]
            new = [r for r in rows if r not in old]
            first = gone[0] / len(history) if gone else 1.0
            out.append((len(history), len(gone), first, len(new)))
            history = [r for r in history if r in present] + new
        else:
            history = rows
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="can")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from posecom.robot.spec import get_preset
    from posecom.scene.objects import BUILTIN_OBJECTS, builtin_object
    from posecom.scene.testset import testset_object
    from posecom.session.explore import SessionSettings
    from posecom.simulator.session import simulated_session

    obj = (builtin_object(args.object) if args.object in BUILTIN_OBJECTS
           else testset_object(args.object))
    settings = SessionSettings(seed=args.seed)
    session, _ = simulated_session(obj, get_preset("default"), settings)
    rows = increments(session.explorer_.observations_, settings)
    print("| wrap | rows before | deleted | first deleted / m | added |")
    print("|---|---|---|---|---|")
    for k, (m, gone, first, new) in enumerate(rows, start=2):
        print(f"| {k} | {m:,} | {gone} | {first:.2f} | {new} |")
    late = [r for r in rows if r[0] >= 1000]
    kept = np.array([r[2] for r in late])
    print(f"\nWraps at m >= 1000: {len(late)}; with no deletion {np.sum(kept == 1.0)}; median "
          f"first deleted / m {np.median(kept):.2f}.")


if __name__ == "__main__":
    main()
