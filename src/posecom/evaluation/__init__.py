"""Evaluation against ground truth: it may look at the true mesh, it never steers a session.

:class:`GroundTruth` is an object's true mesh and what the default wraps do on it;
:func:`evaluate_run` runs a session (or the point-probe baseline, :mod:`~posecom.evaluation.
baselines`) and scores it after every wrap (:func:`surface_scores`: Chamfer and F-scores;
volumetric IoU; the wrap-configuration distance of the paper's Table 2), with the metrics of
:mod:`~posecom.evaluation.metrics` (arrays in metres, docs/metrics.md). :func:`run_grid` is
``posecom bench``'s grid (Tables 1-2, ablations; :func:`write_reports`), :func:`run_set` the
generality set's, both on :func:`map_jobs`: local processes or Ray tasks (docs/cluster.md).

The names are imported on first use (PEP 562): ``posecom bench``'s options need
:data:`ENGINES` only, not the meshes and the simulator behind the rest.
"""

from .._lazy import lazy_exports

_METRICS = ("DEFAULT_REACH_RADIUS", "DEFAULT_THRESHOLDS", "FScore", "chamfer_distance",
            "config_distance", "f_score", "inside", "iou_of_masks", "mean_config_distance",
            "mesh_chamfer", "mesh_f_score", "nearest_distance", "normalized_config",
            "reachable_mask", "sample_surface", "scores_from_distances", "surface_distances",
            "volumetric_iou", "voxel_centres")

_EXPORTS = {
    # ground truth and a scored session
    "GroundTruth": ".evaluate", "RunScore": ".evaluate", "evaluate_run": ".evaluate",
    "evaluate_directory": ".evaluate", "evaluate_probe": ".evaluate",
    "surface_scores": ".evaluate",
    # the metrics
    **dict.fromkeys(_METRICS, ".metrics"),
    # posecom bench: the paper's grid, and the generality set
    "run_grid": ".bench", "write_reports": ".bench", "load_scores": ".bench",
    "PAPER_TABLE1": ".bench", "PAPER_TABLE2": ".bench", "run_set": ".generality",
    "score_object": ".generality", "strategy_table": ".generality",
    # where a sweep's runs execute, and its finished runs kept (posecom bench --resume)
    "ENGINES": ".engines", "check_engine": ".engines", "map_jobs": ".engines",
    "worker_blas_threads": ".engines",
    "RunLog": ".runlog", "open_run_log": ".runlog",
    # subpackages
    "baselines": None,
}

__all__ = ["DEFAULT_REACH_RADIUS", "DEFAULT_THRESHOLDS", "ENGINES", "FScore",
           "GroundTruth", "PAPER_TABLE1", "PAPER_TABLE2", "RunLog", "RunScore",
           "baselines", "chamfer_distance", "check_engine", "config_distance",
           "evaluate_directory", "evaluate_probe", "evaluate_run", "f_score", "inside",
           "iou_of_masks", "load_scores", "map_jobs", "mean_config_distance",
           "mesh_chamfer", "mesh_f_score", "nearest_distance", "normalized_config",
           "open_run_log", "reachable_mask", "run_grid", "run_set", "sample_surface",
           "score_object", "scores_from_distances", "strategy_table", "surface_distances",
           "surface_scores", "volumetric_iou", "voxel_centres", "worker_blas_threads",
           "write_reports"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
