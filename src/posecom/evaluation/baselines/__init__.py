"""Baselines the POSE-CoM session is compared with.

:mod:`posecom.evaluation.baselines.probe`: a conventional end-effector that touches one point
per motion, guided to the most uncertain point of its GPIS estimate (the paper's refs [5, 14,
17]).
"""

from .probe import (
    OUTCOMES,
    ProbeRecord,
    ProbeResult,
    ProbeSettings,
    SurfaceSnapshot,
    Touch,
    guarded_move,
    probe_training_set,
    run_probe_session,
    vertex_normals,
)

__all__ = ["OUTCOMES", "ProbeRecord", "ProbeResult", "ProbeSettings", "SurfaceSnapshot", "Touch",
           "guarded_move", "probe_training_set", "run_probe_session", "vertex_normals"]
