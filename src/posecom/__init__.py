"""posecom: object shape estimation through touch-based continuum manipulation (POSE-CoM).

The simulator side (:mod:`posecom.robot`, :mod:`posecom.scene`, :mod:`posecom.wrapping`,
:mod:`posecom.sensing`) produces wraps; the estimator side (:mod:`posecom.gpis`) turns contacts
and arm points from any source into a shape estimate. SI units everywhere.
"""

__version__ = "0.1.0"
