"""The paper's progress figure (Figs 12-17): the estimate after the initial wraps, after the
middle wrap and at the end, side by side on one colour scale (``figures/estimate_series.png``).
"""

import json
from pathlib import Path

import numpy as np

from .run_data import read_iteration_mesh

SERIES_FILE = "estimate_series.png"


def series_numbers(n_initial, last):
    """The iterations of the figure: after the initial wraps, the middle one, the last."""
    first = min(max(int(n_initial), 1), last)
    return sorted({first, (first + last + 1) // 2, last})


def plot_run_series(run_dir, n_initial, vmax=None):
    """Write ``run_dir/figures/estimate_series.png`` from the iterations' report meshes.

    Parameters
    ----------
    run_dir : str or Path
        A run folder with ``session.json`` and ``iterations/mesh_NN.npz``.
    n_initial : int
        Initial (random) wraps of the session.
    vmax : float, optional
        Top of the std colour scale (default: the largest std shown).

    Returns
    -------
    Path or None
        The figure, or None when an iteration's mesh is missing.
    """
    from ..gpis.surface import Isosurface
    from .estimate import plot_estimate_series

    run_dir = Path(run_dir)
    session = json.loads((run_dir / "session.json").read_text())
    region = np.asarray(session["settings"]["region"], float)
    last = session["iterations"][-1]["iteration"]
    surfaces, labels = [], []
    for number in series_numbers(n_initial, last):
        path = run_dir / "iterations" / f"mesh_{number:02d}.npz"
        if not path.is_file():
            return None
        v, f, std, _ = read_iteration_mesh(path)
        surfaces.append(Isosurface(v, f, std, np.zeros((2, 2, 2)), region, 0.0, np.zeros(3)))
        what = ("initial" if number == min(max(n_initial, 1), last) else
                "final" if number == last else "middle")
        labels.append(f"after {number} wraps ({what})")
    (run_dir / "figures").mkdir(exist_ok=True)
    out = run_dir / "figures" / SERIES_FILE
    plot_estimate_series(surfaces, labels, out, vmax=vmax)
    return out
