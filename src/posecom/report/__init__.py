"""Figures and files of an estimate: PLY export, 3-D views colored by posterior std, wraps.

Drawn on :class:`matplotlib.figure.Figure` objects, never through pyplot, so importing or
plotting leaves the caller's backend (a notebook's) as it was. The names are imported on first
use (PEP 562): matplotlib loads only when a figure is asked for.
"""

from .._lazy import lazy_exports

_EXPORTS = {
    "write_estimate_ply": ".estimate", "read_estimate_ply": ".estimate",
    "plot_estimate": ".estimate", "plot_estimate_series": ".estimate",
    "plot_elevation": ".estimate", "std_colors": ".estimate", "STD_CMAP": ".estimate",
    "plot_wrap": ".figures", "cross_section": ".figures",
}

__all__ = ["STD_CMAP", "cross_section", "plot_elevation", "plot_estimate",
           "plot_estimate_series", "plot_wrap", "read_estimate_ply", "std_colors",
           "write_estimate_ply"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
