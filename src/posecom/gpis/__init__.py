"""The estimator: training set, Gaussian process implicit surface, isosurface and plane
uncertainty (paper sections 3.2-3.4).

It knows nothing of the simulator: wraps arrive as :class:`WrapObservation` (from the simulated
robot or a real one's ``wraps.json``), :func:`training_set` builds T (:func:`thin` merges dense
rows), :class:`GPIS` fits it in the scikit-learn manner (``fit`` returns self, fitted state ends
in ``_``; :class:`LocalGPIS`, local experts, above a few thousand rows, and
:class:`SparseGPIS`, inducing points, above tens of thousands),
:func:`extract_isosurface` gives the estimated shape and :func:`plane_uncertainties` the
uncertainty measure u of each candidate plane. Metres in the world frame.
"""

from .checks import check_observation, check_outward_normals
from .data import (
    DEFAULT_OFFSET,
    KINDS,
    THIN_SPACING,
    TrainingSet,
    WrapObservation,
    free_points,
    region_points,
    thin,
    training_set,
)
from .likelihood import LogMarginalLikelihood
from .local import LocalGPIS
from .model import DEFAULT_BOUNDS, GPIS, NotFittedError
from .optimize import maximize_lbfgsb, maximize_newton
from .prior import (
    PRIORS,
    EllipsoidMean,
    HullMean,
    SectionHullMean,
    SphereMean,
    ZeroMean,
    make_prior,
)
from .sparse import SparseGPIS
from .surface import (
    DEFAULT_GRID_STEP,
    Isosurface,
    extract_isosurface,
    grid_points,
    plane_cut,
    plane_uncertainties,
    plane_uncertainty,
)

__all__ = ["DEFAULT_BOUNDS", "DEFAULT_GRID_STEP", "DEFAULT_OFFSET", "GPIS", "KINDS", "PRIORS",
           "THIN_SPACING", "EllipsoidMean", "HullMean", "Isosurface", "LocalGPIS",
           "LogMarginalLikelihood", "NotFittedError", "SectionHullMean", "SparseGPIS",
           "SphereMean", "TrainingSet",
           "WrapObservation", "ZeroMean", "check_observation", "check_outward_normals",
           "extract_isosurface", "free_points", "grid_points",
           "make_prior",
           "maximize_lbfgsb", "maximize_newton", "plane_cut", "plane_uncertainties",
           "plane_uncertainty", "region_points", "thin", "training_set"]
