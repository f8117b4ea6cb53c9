"""Writing a session's outputs: ``session.json``, ``points.npz``, ``estimate.ply``, figures.

Everything is written as soon as it exists (``session.json`` and ``points.npz`` after every
iteration, atomically), so an error or an interrupt keeps what was already computed.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from .files import write_json, write_points_npz

SESSION_FORMAT = "posecom.session/1"

#: Top of the color scale of every estimate figure and PLY (posterior std): the labels are
#: +-1, so a std of 1 means the estimate knows nothing there; 0.15 is the stopping threshold.
STD_SCALE = 1.0


class SessionWriter:
    """Collects a session's records and writes them into ``out``.

    Parameters
    ----------
    out : Path
        Output folder.
    header : dict
        The settings block of ``session.json`` (object, robot, seed, region, ...).
    figures : bool or FigureQueue
        Write ``figures/``: True draws each figure when it is made, a
        :class:`~posecom.report.figure_queue.FigureQueue` hands it to its renderer process
        (:meth:`close` waits for it; the writer is a context manager that closes it).
    save_iterations : bool
        Write ``iterations/estimate_NN.ply`` after every iteration.
    report : bool
        Write ``iterations/mesh_NN.npz`` after every iteration: the estimate decimated for
        ``report.html`` (:func:`posecom.report.run_data.write_iteration_mesh`), which the
        report reads instead of re-fitting.
    """

    def __init__(self, out, header, figures=True, save_iterations=False, report=True):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        from ..report.figure_queue import as_queue

        self.drawings = as_queue(figures)
        self.header, self.save_iterations = header, save_iterations
        self.figures = self.drawings is not None
        self.report = report
        self.iterations, self.stop_reason, self.error = [], None, None
        self.confidence = {}
        self.vmax = STD_SCALE
        self.n_initial = 0

    def document(self):
        return {"format": SESSION_FORMAT, **self.header, "iterations": self.iterations,
                "stop_reason": self.stop_reason, **self.confidence, "error": self.error}

    def write(self):
        write_json(self.out / "session.json", self.document())

    def iteration(self, record, training_set, isosurface, n_initial, model=None):
        """Record one iteration and write what it produced.

        ``model`` gives the isosurface its vertex std when an output needs it and the
        session did not compute it (:meth:`posecom.gpis.surface.Isosurface.with_std`).
        """
        figure = self.figures and record.number >= n_initial
        if model is not None and (self.save_iterations or figure):
            isosurface = isosurface.with_std(model)
        self.iterations.append(record.to_dict())
        self.n_initial = n_initial
        self.write()
        write_points_npz(self.out / "points.npz", training_set)
        if self.report:
            from ..report.run_data import write_iteration_mesh

            (self.out / "iterations").mkdir(exist_ok=True)
            write_iteration_mesh(isosurface, self.out / "iterations" /
                                 f"mesh_{record.number:02d}.npz", model=model)
        if self.save_iterations:
            from ..report.estimate import write_estimate_ply

            (self.out / "iterations").mkdir(exist_ok=True)
            write_estimate_ply(isosurface, self.out / "iterations" /
                               f"estimate_{record.number:02d}.ply", vmax=self.vmax)
        if figure:
            self.vmax = STD_SCALE
            (self.out / "figures").mkdir(exist_ok=True)
            # The grid's mean is not drawn: a renderer process is sent the surface alone.
            surface = dataclasses.replace(isosurface, grid_mean=np.zeros((2, 2, 2)))
            self.drawings.draw("estimate", self.out / "figures" /
                               f"estimate_{record.number:02d}.png", isosurface=surface,
                               title=f"after {record.number} wraps", points=training_set.X,
                               point_kinds=training_set.kind, vmax=self.vmax)

    def finish(self, isosurface, stop_reason, unsupported_share=None, low_confidence=""):
        """Write the final estimate and close the session record (with its support: the share
        of its surface far from every contact, and why it is low-confidence, "" if not)."""
        from ..report.estimate import write_estimate_ply

        self.stop_reason = stop_reason
        if unsupported_share is not None:  # NaN (nothing to support) is written as null
            finite = bool(np.isfinite(unsupported_share))
            self.confidence = {"unsupported_share": unsupported_share if finite else None,
                               "low_confidence": low_confidence}
        write_estimate_ply(isosurface, self.out / "estimate.ply", vmax=self.vmax)
        self.write()
        if self.figures and self.report and len(self.iterations) > 1:
            self.drawings.draw("series", self.out, n_initial=self.n_initial, vmax=self.vmax)

    def fail(self, message):
        self.error = message
        self.write()

    def close(self):
        """Wait for the figures still being drawn (:meth:`FigureQueue.close`)."""
        if self.drawings is not None:
            self.drawings.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def points_by_kind(points):
    """``( 18 c,  11 a,  18 +,  18 -,   0 r,   7 f)``: rows of T by kind (a dict kind -> count)."""
    return ", ".join(f"{points.get(kind, 0):>3} {letter}" for kind, letter in
                     (("contact", "c"), ("arm", "a"), ("above", "+"), ("below", "-"),
                      ("region", "r"), ("free", "f"))).join("()")


def run_settings_beside(data):
    """The settings dict of the run whose ``wraps.json`` ``data`` is (its ``session.json``
    beside it), or None if it is no run's."""
    path = Path(data).parent / "session.json"
    if Path(data).name != "wraps.json" or not path.is_file():
        return None
    try:
        settings = json.loads(path.read_text()).get("settings")
    except (OSError, ValueError, AttributeError):
        return None
    return settings if isinstance(settings, dict) else None


def summary_line(record, total_wraps, relative=True):
    """The progress line printed per wrap; its u column is the largest u of the planes left,
    divided by the fit's sigma_f if ``relative`` (the coverage rule's scale, on which its
    threshold is; the paper's rule compares u itself)."""
    p = record.points
    u = record.chosen["max_u"] if record.chosen else None
    if u is None and record.uncertainties:
        finite = [v for v in record.uncertainties.values() if np.isfinite(v)]
        u = max(finite) if finite else None
    sigma_f = record.hyperparameters.get("sigma_f")
    if u is not None and relative:
        u = u / sigma_f if sigma_f else None
    u_text = "   -  " if u is None else f"{u:6.3f}"
    return (f"{record.number:>3}/{total_wraps:<3} {record.plane.key:>8} {record.why:<10} "
            f"{record.status:<8} {sum(p.values()):>5} {points_by_kind(p)}  {u_text}  "
            f"{record.fit_time_s:6.2f}")
