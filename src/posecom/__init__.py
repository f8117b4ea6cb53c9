"""posecom: object shape estimation through touch-based continuum manipulation (POSE-CoM).

The subpackages are the paper's Fig. 3. The simulator side (:mod:`posecom.robot`,
:mod:`posecom.scene`, :mod:`posecom.wrapping`, :mod:`posecom.sensing`,
:mod:`posecom.simulator`) produces wraps; the estimator side (:mod:`posecom.gpis`,
:mod:`posecom.session`) turns contacts and arm points from any source into a shape estimate:
:class:`Explorer` (ask/tell) runs the loop (wrap, fit, measure every plane, choose the next),
driven by :class:`Session` on the simulator (:func:`simulated_session`) or on recorded wraps
(:func:`estimate_recorded`). Beside them: :mod:`posecom.io` (``wraps.json``, where the halves
meet, and a run's files), :mod:`posecom.report`, :mod:`posecom.evaluation` (never steers a
session) and :mod:`posecom.cli`. SI units everywhere; ``docs/api.md`` lists the public names
with an example each.

The names below are imported on first use (PEP 562), so ``import posecom`` stays fast.
"""

from ._lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    # the session (paper Fig. 3, section 3.4)
    "SessionSettings": ".session.settings", "CandidatePlane": ".session.settings",
    "settings_from_options": ".session.settings", "PAPER_METHOD": ".session.settings",
    "STRATEGIES": ".session.settings", "Session": ".session.explore",
    "Iteration": ".session.explore", "Assessment": ".session.explore",
    "assess": ".session.explore", "estimate_recorded": ".session.explore",
    "RecordedEstimate": ".session.explore", "check_stop": ".session.stopping",
    "STOP_RULES": ".session.stopping", "unsupported_share": ".session.support",
    "low_confidence_reason": ".session.support", "UNSUPPORTED_DISTANCE": ".session.support",
    "UNSUPPORTED_SHARE": ".session.support",
    # the stepwise engine (ask/tell) and its strategies
    "Explorer": ".session.engine", "Step": ".session.engine", "Stop": ".session.engine",
    "Strategy": ".session.strategies", "make_strategy": ".session.strategies",
    "BUILTIN_STRATEGIES": ".session.strategies",
    # the query region
    "resolve_region": ".region", "PAPER_REGION": ".region", "WORKSPACE_REGION": ".region",
    "NAMED_REGIONS": ".region",
    # the simulated robot behind a session
    "simulated_session": ".simulator.session", "planes_for": ".simulator.session",
    "candidate_planes": ".simulator.session", "check_object_in_region": ".simulator.session",
    "Contacts": ".sensing.skin", "perturb_observation": ".sensing.noise",
    "perturb_contacts": ".sensing.noise",
    # files
    "read_wraps": ".io.wraps", "wraps_document": ".io.wraps", "write_json": ".io.files",
    "observation_from_record": ".io.wraps", "SessionWriter": ".io.session",
    # evaluation against ground truth
    "GroundTruth": ".evaluation.evaluate", "evaluate_run": ".evaluation.evaluate",
    "evaluate_directory": ".evaluation.evaluate", "surface_scores": ".evaluation.evaluate",
    "chamfer_distance": ".evaluation.metrics", "f_score": ".evaluation.metrics",
    "mesh_f_score": ".evaluation.metrics", "volumetric_iou": ".evaluation.metrics",
    "config_distance": ".evaluation.metrics",
    # errors a user can act on
    "PosecomError": ".errors", "ConfigError": ".errors", "DataError": ".errors",
    "MeshError": ".errors", "MissingDependencyError": ".errors",
    # subpackages, as the paper's Fig. 3 (docs/architecture.md); the baselines sit in evaluation
    "robot": None, "scene": None, "wrapping": None, "sensing": None, "simulator": None,
    "gpis": None, "session": None, "io": None, "report": None, "evaluation": None,
    "baselines": ".evaluation", "cli": None,
}

__all__ = ["Assessment", "BUILTIN_STRATEGIES", "CandidatePlane", "ConfigError", "Contacts",
           "DataError", "Explorer", "GroundTruth", "Iteration", "MeshError",
           "MissingDependencyError", "NAMED_REGIONS", "PAPER_METHOD", "PAPER_REGION",
           "PosecomError", "RecordedEstimate", "STOP_RULES", "STRATEGIES", "Session",
           "SessionSettings", "SessionWriter", "Step", "Stop", "Strategy",
           "UNSUPPORTED_DISTANCE", "UNSUPPORTED_SHARE", "WORKSPACE_REGION",
           "assess", "baselines", "candidate_planes", "chamfer_distance", "check_object_in_region",
           "check_stop", "cli", "config_distance", "estimate_recorded", "evaluate_directory",
           "evaluate_run", "evaluation", "f_score", "gpis", "io", "low_confidence_reason",
           "make_strategy", "mesh_f_score",
           "observation_from_record", "perturb_contacts", "perturb_observation", "planes_for",
           "read_wraps", "report", "resolve_region", "robot", "scene", "sensing", "session",
           "settings_from_options", "simulated_session", "simulator", "surface_scores",
           "unsupported_share",
           "volumetric_iou", "wrapping", "wraps_document", "write_json"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
