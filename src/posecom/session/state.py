"""The state of an :class:`~posecom.session.engine.Explorer` as JSON, and back.

The record holds the settings, the candidates, the wraps told (``wraps.json`` records,
:func:`posecom.io.observation_record`), the generator's state, the hyperparameters the next fit
starts from and the size of T they were last optimised on (the schedule of the steering fits),
the iteration records and the next step or the stop. Loading it rebuilds the engine's fields;
the engine refits its model (:meth:`~posecom.session.engine.Explorer.from_state`).
"""

import numpy as np

from ..errors import ConfigError, DataError
from .engine import ENGINE_FORMAT, Step
from .explore import Iteration
from .settings import CandidatePlane, SessionSettings
from .strategies import BUILTIN_STRATEGIES


def state_record(explorer):
    """The JSON-able dict of ``explorer``'s state (:func:`restore` loads it back)."""
    from ..io.wraps import observation_record

    e, nxt = explorer, explorer._next
    return {"format": ENGINE_FORMAT, "settings": e.settings.to_dict(),
            "strategy": e.strategy.name,
            "candidates": [_candidate_record(c) for c in e.candidates],
            "initial": [p.key for p in e.initial_],
            "available": [c.key for c in e.available_],
            "observations": [observation_record(o) for o in e.observations_],
            "rng": e.rng_.bit_generator.state,
            "warm_start": None if e.warm_start_ is None else list(e.warm_start_),
            "iterations": [it.to_dict() for it in e.iterations_],
            "next": None if nxt is None else {"plane": nxt.plane.key, "why": nxt.why},
            "stop_reason": e.stop_reason_, "continue_reason": e.continue_reason_,
            "optimised_at": e.optimised_at_}


def restore(cls, state, strategy=None, candidates=None):
    """An explorer of class ``cls`` with the fields of ``state``, its model not yet rebuilt.

    Raises
    ------
    DataError
        If ``state`` is not an engine state, or is malformed.
    ConfigError
        If its strategy is not built in and ``strategy`` is not given.
    """
    from ..io.wraps import observation_from_record

    if not isinstance(state, dict) or state.get("format") != ENGINE_FORMAT:
        inner = isinstance(state, dict) and isinstance(state.get("explorer"), dict)
        raise DataError(f"not a posecom engine state (format {ENGINE_FORMAT!r})" + (
            f"; this is a run's state.json ({state.get('format')!r}): its engine state is "
            f"state['explorer'] (or resume the run: posecom run --resume --out RUN)"
            if inner else ""))
    name = state.get("strategy")
    if strategy is None and name not in BUILTIN_STRATEGIES:
        raise ConfigError(f"the state's strategy {name!r} is not built in: pass it again, "
                          f"Explorer.from_state(state, strategy)")
    try:
        saved = [_candidate(r) for r in state["candidates"]]
        if candidates is not None and [c.key for c in candidates] != [c.key for c in saved]:
            raise DataError("the candidates given are not the state's wrap set")
        candidates = saved if candidates is None else list(candidates)
        by_key = {c.key: c for c in candidates}
        e = cls(candidates, SessionSettings.from_dict(state["settings"]),
                name if strategy is None else strategy, _draw_initial=False)
        e.rng_.bit_generator.state = state["rng"]
        e.initial_ = [by_key[k] for k in state["initial"]]
        e.available_ = [by_key[k] for k in state["available"]]
        e.observations_ = [observation_from_record(r, f"state: wraps[{i}]")
                           for i, r in enumerate(state["observations"])]
        e.iterations_ = [Iteration.from_dict(d, _plane_of(d["plane"], by_key))
                         for d in state["iterations"]]
        nxt, warm, at = state["next"], state["warm_start"], state.get("optimised_at")
        e._next = None if nxt is None else Step(by_key[nxt["plane"]], nxt["why"])
        e.warm_start_ = None if warm is None else tuple(float(v) for v in warm)
        e.stop_reason_ = state["stop_reason"]
        e.continue_reason_ = state["continue_reason"]
        e.optimised_at_ = None if at is None else int(at)
    except (KeyError, TypeError, ValueError) as err:
        raise DataError(f"a malformed engine state ({type(err).__name__}: {err})") from None
    return e


def _candidate_record(c):
    return {"index": int(c.index), "direction": c.direction, "tilt": float(c.tilt),
            "point": [float(v) for v in c.point], "normal": [float(v) for v in c.normal]}


def _candidate(r):
    return CandidatePlane(int(r["index"]), str(r["direction"]), np.array(r["point"], float),
                          np.array(r["normal"], float), float(r["tilt"]))


def _plane_of(record, by_key):
    """The candidate of an iteration's plane record, or (a recorded wrap's) the plane itself."""
    key = f"{record['index']}{record['direction']}"
    if key in by_key:
        return by_key[key]
    return CandidatePlane(int(record["index"]), record["direction"], np.zeros(3),
                          np.array(record["normal"], float), float(record["tilt"]))


def rebuild(explorer, optimised_at=None):
    """T and the model of a restored state, refitted at its hyperparameters (a scalable
    model with the size of T its hyperparameters were last optimised on, so its schedule
    goes on as before); the assessment the engine continues from."""
    from .explore import measure, refit

    e = explorer
    e.isosurfaces_ = [None] * len(e.iterations_)
    if e.warm_start_ is None:
        return
    T, model = refit(e.observations_, e.settings, e.warm_start_,
                     steering=e.stop_reason_ is None)
    if optimised_at is not None and hasattr(model, "optimised_at_"):
        model.optimised_at_ = int(optimised_at)
    e.training_set_, e.model_ = T, model
    if e.stop_reason_ is not None:  # the final estimate, for the Stop
        e.assessment_ = measure(T, model, e.available_, e.settings)
        e.isosurfaces_[-1] = e.assessment_.isosurface
    else:  # the steering estimate, which a wrap that touches nothing keeps
        e.assessment_ = measure(T, model, e.available_, e.settings, vertex_std=False,
                                step=e.settings.steering_step)
