"""Errors a user can act on.

Everything raised here carries a one-line message that names the problem and the fix; the CLI
prints it without a traceback and exits non-zero.
"""


class PosecomError(ValueError):
    """Base class of the user-facing errors of posecom."""


class MeshError(PosecomError):
    """A mesh that cannot be used: empty, NaN, no faces, out of reach, intersecting the base."""


class ConfigError(PosecomError):
    """A configuration value (robot spec, plane set, CLI option) that is out of range."""


class DataError(PosecomError):
    """A data file (recorded wraps, session) that is malformed."""


class MissingDependencyError(PosecomError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class ResourceError(ConfigError):
    """Work too large for this machine's memory or the time budget (:mod:`posecom.budget`)."""


class FolderError(PosecomError):
    """An output folder that holds another run or is in use (:mod:`posecom.io.rundir`)."""


class RunError(PosecomError):
    """A run of a sweep (``posecom bench``) raised; the message names the run and the error
    (:mod:`posecom.evaluation.engines`), the original error is its ``__cause__``."""


class PosecomWarning(UserWarning):
    """Something posecom accepted but the user should know; the CLI prints one line."""


class DataWarning(PosecomWarning):
    """Recorded data that is usable but suspicious (a wrap repeated, a plane off the set)."""


class MeshWarning(PosecomWarning):
    """A mesh that was repaired on loading (inside-out faces turned outward)."""
