"""The session of the paper's Fig. 3 (section 3.4): the estimator's active guidance and its loop.

:class:`Explorer` is the stepwise engine (ask/tell) that holds every rule of the session:
``ask()`` gives the next plane to wrap (the initial random ones, then the one a
:class:`Strategy` chooses) or a :class:`Stop` once :func:`check_stop` says the shape is known;
``tell(observation)`` adds a wrap, refits the GPIS on T and measures u on every plane left
(:func:`assess`, an :class:`Assessment`). :class:`Session` drives it with a wrap callable,
:func:`estimate_recorded` on recorded wraps; :class:`SessionSettings` holds what it runs with.
Estimator side: wraps arrive as observations only, never from the simulator's modules.
"""

from .engine import Explorer, Step, Stop
from .explore import Assessment, Iteration, RecordedEstimate, Session, assess, estimate_recorded
from .settings import (
    PAPER_METHOD,
    STRATEGIES,
    CandidatePlane,
    SessionSettings,
    settings_from_options,
)
from .stopping import STOP_RULES, check_stop
from .strategies import BUILTIN_STRATEGIES, Strategy, make_strategy
from .support import (
    UNSUPPORTED_DISTANCE,
    UNSUPPORTED_SHARE,
    low_confidence_reason,
    unsupported_share,
)

__all__ = ["Assessment", "BUILTIN_STRATEGIES", "CandidatePlane", "Explorer", "Iteration",
           "PAPER_METHOD", "RecordedEstimate", "STOP_RULES", "STRATEGIES", "Session",
           "SessionSettings", "Step", "Stop", "Strategy", "UNSUPPORTED_DISTANCE",
           "UNSUPPORTED_SHARE", "assess", "check_stop", "estimate_recorded",
           "low_confidence_reason", "make_strategy", "settings_from_options",
           "unsupported_share"]
