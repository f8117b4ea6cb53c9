"""The stepwise engine of a POSE-CoM session (paper Fig. 3): ask for a plane, tell its wrap.

:class:`Explorer` holds every rule of the session, in the manner of the ask/tell interface of
Bayesian-optimisation libraries: :meth:`Explorer.ask` says which candidate plane to wrap next
(and why: ``initial`` or the strategy's name) or that the session has stopped (a :class:`Stop`
with its reason and the final estimate); :meth:`Explorer.tell` adds the wrap made, rebuilds T,
refits the GPIS (warm-started from the previous fit), measures the uncertainty u of every plane
left and decides the next step. The rules, in the order they are applied after each wrap:

1. the first ``n_initial`` planes are drawn at random (``numpy.random.default_rng(seed)``);
   while no wrap has touched the object there is nothing to fit, and after the initial planes
   the plane left of least tilt is wrapped (``search``) until one does;
2. a wrap of the paper's two directions that touched nothing swept its plane to the arm's
   bounds: the plane's other candidates are dropped, unless wraps on planes either side
   touched the object (:mod:`posecom.gpis.empty`); no plane left: ``planes exhausted``;
3. ``max_wraps`` made: stop, ``max wraps``;
4. the stopping rule (:mod:`posecom.session.stopping`) holds: stop, ``threshold``;
5. else the strategy (:mod:`posecom.session.strategies`) picks the next plane.

A stop is made on the steering fit and confirmed on the final one (a cold fit on the final T):
a ``threshold`` stop the final estimate does not pass is withdrawn, and the session goes on
from the estimate that withdrew it (:meth:`Explorer._claim`; docs/estimation.md, "Stopping").
The steering fits optimise the final fit's objective, once T has grown by ``REOPTIMISE_GROWTH``
since the last optimisation and before a claim on kept hyperparameters is confirmed
(docs/estimation.md, "One objective for the steering and the final fits").

The state serialises to JSON (:meth:`Explorer.state_dict`) and loads back
(:meth:`Explorer.from_state`): the same seed and wraps continue exactly as an uninterrupted
session would, which ``posecom run --resume`` builds on.
"""

import dataclasses

import numpy as np

from ..errors import ConfigError, DataError
from ..gpis.checks import check_observation, check_outward_normals, warn_other_plane
from ..gpis.empty import contradicted, empty_sweeps, warn_contradicted
from ..gpis.schedule import REOPTIMISE_GROWTH
from .explore import (
    Assessment,
    assess,
    blind_assessment,
    hyperparameters,
    iteration_record,
    measure,
    same_training_set,
    session_training_set,
)
from .settings import CandidatePlane, SessionSettings
from .strategies import make_strategy

ENGINE_FORMAT = "posecom.explorer/1"


@dataclasses.dataclass(frozen=True)
class Step:
    """The next plane to wrap and why (``initial`` or the strategy's name)."""

    plane: CandidatePlane
    why: str
    done = False


@dataclasses.dataclass(frozen=True)
class Stop:
    """The end of a session: why, and the final estimate's :class:`Assessment`.

    ``continue_reason`` says why the final estimate is not known to be complete ("" if it is,
    or was never checked).
    """

    stop_reason: str
    assessment: Assessment | None
    continue_reason: str = ""
    done = True


class Explorer:
    """A POSE-CoM session, one wrap at a time (ask/tell).

    Parameters
    ----------
    candidates : sequence of CandidatePlane
        The wraps the robot can make (unique keys).
    settings : SessionSettings, optional
    strategy : str or Strategy, optional
        How the next plane is chosen after the initial ones; the settings' strategy if omitted
        (:mod:`posecom.session.strategies`: any object with ``name`` and ``choose``).

    Attributes
    ----------
    iterations_ : list of Iteration
        One per :meth:`tell` (:meth:`tell_recorded` adds one for all its wraps).
    observations_ : list of WrapObservation
        The wraps told, in order.
    available_ : list of CandidatePlane
        The candidates not yet wrapped, in their order.
    initial_ : list of CandidatePlane
        The seeded random initial planes.
    assessment_ : Assessment or None
        The last assessment (at a stop, the final estimate's).
    model_ : GPIS or None
        Its model; the next fit starts from its hyperparameters (``warm_start_``).
    training_set_ : TrainingSet or None
    isosurfaces_ : list of Isosurface
        One per iteration (None for those made before :meth:`from_state`, which are not kept).
    warm_start_ : tuple of 3 floats or None
        (sigma_f, length_scale m, sigma_n) of ``model_``: the start of the next fit.
    optimised_at_ : int or None
        Rows of T when the hyperparameters were last optimised (the schedule of the steering
        fits, :meth:`_steering_assessment`).
    rng_ : numpy.random.Generator
        Seeded with ``settings.seed``: the initial planes, then the strategy's draws.
    stop_reason_ : str or None
    continue_reason_ : str
        Why the last stopping check did not stop ("" if it did, or was never made).
    unsupported_share_ : float or None
        The last estimate's share of surface far from every contact (low-confidence above
        ``UNSUPPORTED_SHARE``, :mod:`posecom.session.support`); None before a fit.

    Raises
    ------
    ConfigError
        If there are fewer candidates than initial planes.

    Examples
    --------
    >>> explorer = Explorer(candidates, SessionSettings(seed=0))  # doctest: +SKIP
    >>> while not (step := explorer.ask()).done:  # doctest: +SKIP
    ...     explorer.tell(robot.wrap(step.plane))
    >>> step.stop_reason, step.assessment.isosurface  # doctest: +SKIP
    """

    def __init__(self, candidates, settings=None, strategy=None, _draw_initial=True):
        s = self.settings = SessionSettings() if settings is None else settings
        self.candidates = list(candidates)
        keys = [c.key for c in self.candidates]
        if len(set(keys)) != len(keys):
            raise ConfigError("the candidate planes must have unique keys (index, direction)")
        self.strategy = make_strategy(s.strategy if strategy is None else strategy)
        self.rng_ = np.random.default_rng(s.seed)
        self.initial_ = []
        if _draw_initial:
            if len(self.candidates) < s.n_initial:
                raise ConfigError(f"{s.n_initial} initial planes requested but only "
                                  f"{len(self.candidates)} planes are available")
            self.initial_ = [self.candidates[i] for i in
                             self.rng_.choice(len(self.candidates), s.n_initial, replace=False)]
        self.available_ = list(self.candidates)
        self.iterations_, self.observations_, self.isosurfaces_ = [], [], []
        self.assessment_ = self.model_ = self.training_set_ = self.warm_start_ = None
        self.optimised_at_ = None
        self.stop_reason_, self.continue_reason_ = None, ""
        self._next = Step(self.initial_[0], "initial") if self.initial_ else None

    @classmethod
    def from_recorded(cls, observations, candidates, settings=None, strategy=None,
                      source="the recorded wraps"):
        """An explorer that has been told recorded wraps (:meth:`tell_recorded`)."""
        explorer = cls(candidates, settings, strategy, _draw_initial=False)
        explorer.tell_recorded(observations, source)
        return explorer

    @property
    def unsupported_share_(self):
        a = self.assessment_
        return None if a is None or a.model is None else a.unsupported_share(self.settings)

    def ask(self):
        """The next step: a :class:`Step` (plane, why) or, once stopped, a :class:`Stop`."""
        if self.stop_reason_ is not None:
            return Stop(self.stop_reason_, self.assessment_, self.continue_reason_)
        if self._next is None:
            raise ConfigError("nothing to ask yet: tell the engine its recorded wraps first")
        return self._next

    def tell(self, observation, wrap_time_ms=0.0, plane=None):
        """Add a wrap, refit, measure every plane left and decide the next step.

        Parameters
        ----------
        observation : WrapObservation
            The wrap made (on the plane :meth:`ask` gave, or any plane still available).
        wrap_time_ms : float
            Time the wrap took (ms), for the record.
        plane : CandidatePlane, optional
            The candidate wrapped; the one of ``observation.key`` if omitted.

        Returns
        -------
        Iteration
            The record of this wrap (also appended to ``iterations_``).

        Raises
        ------
        DataError
            If the wrap is not physical (:func:`posecom.gpis.checks.check_observation`; the
            third in a row with its normals inward too) or its plane not available, or nothing
            touched and no plane is left (:meth:`_search`; that wrap kept). Any other failure,
            or a Ctrl-C, leaves the engine as it was.
        ConfigError
            If the session has stopped.
        """
        if self.stop_reason_ is not None:
            raise ConfigError(f"the session has stopped ({self.stop_reason_}); start a new "
                              f"Explorer to wrap more")
        check_observation(observation, told=self.observations_)
        if not (isinstance(wrap_time_ms, int | float) and np.isfinite(wrap_time_ms)
                and wrap_time_ms >= 0):
            raise DataError(f"wrap_time_ms must be a finite time >= 0 (ms), got "
                            f"{wrap_time_ms!r}")
        kept = (list(self.available_), list(self.observations_), list(self.initial_),
                self.continue_reason_)
        try:
            return self._tell(observation, wrap_time_ms, plane)
        except BaseException as err:  # a failed tell (or a Ctrl-C in its fit) leaves no trace
            if not getattr(err, "wrap_kept", False):
                (self.available_, self.observations_, self.initial_,
                 self.continue_reason_) = kept
            raise

    def _tell(self, observation, wrap_time_ms, plane):
        """:meth:`tell` after its checks (the state restored by the caller if this raises)."""
        plane = self._take(observation.key if plane is None else plane.key)
        warn_other_plane(plane, observation)
        told = [*self.observations_, observation]
        said = warn_contradicted(told, "the wraps told", contradicted(self.observations_))
        self._drop_if_swept(observation, plane, len(told) - 1 in said)
        nxt = self._next
        why = nxt.why if nxt is not None and nxt.plane.key == plane.key else "told"
        self.observations_.append(observation)
        s = self.settings
        if not any(len(o.contact_points) for o in self.observations_):
            a = blind_assessment(self.observations_, self.available_, s)
            return self._record(plane, why, observation, a, self._search(), None, None,
                                wrap_time_ms)
        forced = self._forced_stop()
        if forced is not None and s.final_fit == "cold":  # a steering fit would go unused
            a, stop = self._final(None, forced)
            return self._record(plane, why, observation, a, None, None, stop, wrap_time_ms)
        a = self._steering_assessment()
        nxt, chosen, stop = self._decide(a)
        if stop == "threshold":
            a, nxt, chosen, stop = self._claim(a)
        elif stop is not None:
            a, stop = self._final(a, stop)
        return self._record(plane, why, observation, a, nxt, chosen, stop, wrap_time_ms)

    def _claim(self, a):
        """(assessment, next step, chosen record, stop) after the steering assessment ``a``
        claimed a "threshold" stop.

        The claim stands only on the final estimate (:meth:`_final`). Before its cold fit is
        paid for, the claim is checked on the final grid at the steering fit, and one made on
        kept hyperparameters again after they are re-optimised (on the same rows, the cold fit
        mostly finds them again). A withdrawn claim: the session goes on from the estimate
        that withdrew it.
        """
        s = self.settings
        withdrawn = self._withdrawn_on_final_grid(a)
        if withdrawn is None and not self._optimised_on(a):
            a = self._steering_assessment(reoptimise=True)
            withdrawn = self._withdrawn_on_final_grid(a) if a.check_stop(s)[0] else a
        if withdrawn is None:
            a, stop = self._final(a, "threshold")
            if stop is not None:
                return a, None, None, stop
            withdrawn = a
        nxt, chosen, _ = self._decide(withdrawn)
        return withdrawn, nxt, chosen, None

    def _withdrawn_on_final_grid(self, a):
        """Assessment ``a``'s fit measured on the final grid if the stop check fails there,
        else None (None too if the final estimate is measured on the steering grid or is the
        steering fit itself: the check is then the one made)."""
        s = self.settings
        if s.final_fit != "cold" or s.steering_grid_factor == 1:
            return None
        on_final = measure(a.training_set, a.model, self.available_, s, a.fit_time_s,
                           vertex_std=False)
        return None if on_final.check_stop(s)[0] else on_final

    def _steering_assessment(self, reoptimise=False):
        """The assessment after a wrap: the warm fit, or the estimate as it was if the wrap
        added no row to T (:meth:`Assessment.restricted`).

        The hyperparameters are re-optimised (warm, on the final fit's rows) once T has grown
        by ``REOPTIMISE_GROWTH`` since they last were, if sigma_f is at its upper bound (an
        overfit, which the coverage rule does not stop on), or if ``reoptimise``; else kept,
        and T factorised at them. The paper's method (``subsample_fits=False``) re-optimises
        on all of T after every wrap.
        """
        s = self.settings
        T = session_training_set(self.observations_, s)
        if (not reoptimise and same_training_set(T, self.training_set_)
                and self.assessment_ is not None  # on the steering grid, as a resumed one is
                and self.assessment_.isosurface.step == s.steering_step):
            kept = self.assessment_.restricted(self.available_)
            if kept is not None:
                return kept
        # A scalable model goes on from the previous one (its experts or inducing points, its
        # schedule of re-optimisations); the exact GPIS from the hyperparameters.
        scalable = getattr(self.model_, "optimised_at_", None) is not None and not reoptimise
        keep = (not scalable and not reoptimise and s.subsample_fits
                and self.optimised_at_ is not None
                and len(T) < REOPTIMISE_GROWTH * self.optimised_at_
                and self.warm_start_[0] < s.sigma_f_max)  # a fit at the bound blocks a stop
        return assess(self.observations_, self.available_, s,
                      self.model_ if scalable else self.warm_start_, vertex_std=False,
                      step=s.steering_step, training=T, optimize=not keep,
                      precision=s.steering_precision(len(T)))

    @staticmethod
    def _optimised_on(a):
        """Whether the hyperparameters of assessment ``a`` were optimised on its own T."""
        at = getattr(a.model, "optimised_at_", None)
        return a.model.optimize if at is None else at == len(a.training_set)

    def tell_recorded(self, observations, source="the recorded wraps"):
        """Add wraps made before (recorded data) and assess them with one cold fit.

        The estimate is the one a session on these wraps ends with (a fit on T alone,
        :func:`posecom.session.explore.assess`); the initial phase is over (the recorded wraps were
        chosen by whoever made them), so the next plane is the strategy's. Wraps of planes that
        are not available candidates are kept in T; they just remove no candidate.

        Returns
        -------
        Iteration
            One record, of the last wrap, ``why`` ``recorded``.
        """
        observations = list(observations)
        if not observations:
            raise DataError("the recorded data hold no wraps")
        check_outward_normals(((o.contact_points, o.contact_normals) for o in observations),
                              source)
        for i, o in enumerate(observations):  # then each wrap: all flipped is said as such
            check_observation(o, f"{source}: wraps[{i}]")
        keys, told = {c.key for c in self.available_}, [*self.observations_, *observations]
        said = set(warn_contradicted(told, source, contradicted(self.observations_)))
        for i, o in enumerate(observations, start=len(self.observations_)):
            if o.key in keys:
                self._drop_if_swept(o, self._take(o.key), i in said)
                keys = {c.key for c in self.available_}
        self.observations_.extend(observations)
        self.initial_ = []
        a = assess(self.observations_, self.available_, self.settings)
        nxt, chosen, stop = self._decide(a)
        if stop not in (None, "threshold"):  # as a session's end: why it is not known
            self.continue_reason_ = a.why_not_known(self.candidates, self.settings)
        last = observations[-1]
        plane = CandidatePlane(last.plane_index, last.direction, last.plane_point,
                               last.plane_normal, last.tilt)
        return self._record(plane, "recorded", last, a, nxt, chosen, stop, 0.0)

    def _drop_if_swept(self, observation, plane, contradicted_):
        """Drop the other candidates of ``plane`` if its wrap swept it and touched nothing,
        unless the other wraps contradict that (``contradicted_``; module docstring, 2)."""
        if empty_sweeps([observation]) and not contradicted_:
            self.available_ = [c for c in self.available_ if c.index != plane.index]

    def _take(self, key):
        """Remove the available candidate of ``key`` and return it."""
        for i, c in enumerate(self.available_):
            if c.key == key:
                return self.available_.pop(i)
        done = any(o.key == key for o in self.observations_)
        raise DataError(f"plane {key} is {'wrapped already' if done else 'not a candidate'}; "
                        f"tell a wrap of one of the {len(self.available_)} planes left")

    def _pending_initial(self):
        """The first initial plane not yet wrapped, as a Step, or None."""
        keys = {c.key for c in self.available_}
        pending = [p for p in self.initial_ if p.key in keys]
        return Step(pending[0], "initial") if pending else None

    def _search(self):
        """The next step while no wrap has touched the object: the initial planes not yet
        wrapped, then the plane left of least tilt (the object rests on the table, so the
        planes nearest to it meet it first), why ``search``.

        Raises
        ------
        DataError
            If no plane is left, or ``max_wraps`` are made, and none has touched anything.
        """
        pending = self._pending_initial()
        if pending is not None:
            return pending
        done, limit = len(self.observations_), self.settings.max_wraps
        if not self.available_ or (limit is not None and done >= limit):
            err = DataError(f"no contact in any of the {done} wraps: the robot never touched "
                            f"the object (is it within reach of the wrapping planes?)")
            err.wrap_kept = True  # the end of the session, not a bad wrap: tell keeps it
            raise err
        tilt = np.array([c.tilt for c in self.available_], dtype=float)
        return Step(self.available_[int(np.argmin(np.nan_to_num(tilt, nan=np.inf)))], "search")

    def _forced_stop(self):
        """The stop :meth:`_decide` makes whatever the assessment ("planes exhausted", "max
        wraps"), or None; with a cold final fit, the steering fit after the last wrap is then
        not made (the final estimate is a fit on T alone)."""
        s, done = self.settings, len(self.observations_)
        if done < len(self.initial_) and self._pending_initial() is not None:
            return None
        if not self.available_:
            return "planes exhausted"
        if s.max_wraps is not None and done >= s.max_wraps:
            return "max wraps"
        return None

    def _decide(self, a):
        """(next step, chosen record, stop reason) after an assessment (the module's rules)."""
        s, done, available = self.settings, len(self.observations_), self.available_
        if done < len(self.initial_) and (pending := self._pending_initial()) is not None:
            return pending, None, None
        if (forced := self._forced_stop()) is not None:
            return None, None, forced
        stop, self.continue_reason_ = a.check_stop(s)
        if stop:
            return None, None, "threshold"
        i = self.strategy.choose(a, available, s, self.rng_)
        if not (isinstance(i, int | np.integer) and 0 <= i < len(available)):
            raise ConfigError(f"strategy {self.strategy.name!r} chose {i!r}, not an index of "
                              f"the {len(available)} planes left")
        plane = available[int(i)]
        return Step(plane, self.strategy.name), a.chosen(plane, available), None

    def _final(self, a, stop):
        """The final assessment at a stop, and the stop (None if it does not confirm it).

        The final estimate is a cold fit on the final T (``final_fit="cold"``) or the last
        steering fit, on the final grid either way. A "threshold" stop made on the steering
        assessment stands only if the final estimate passes the same check: "threshold" says
        the estimate the session returns is known, not one it had before.
        """
        s, available = self.settings, self.available_
        if s.final_fit == "cold":  # a function of the final T alone
            final = assess(self.observations_, available, s)
        elif s.steering_grid_factor == 1:
            final = dataclasses.replace(a, isosurface=a.isosurface.with_std(a.model))
        else:
            final = measure(a.training_set, a.model, available, s, a.fit_time_s)
        if stop == "threshold":
            return final, ("threshold" if final.check_stop(s)[0] else None)
        self.continue_reason_ = final.why_not_known(self.candidates, s)
        return final, stop

    def _record(self, plane, why, observation, a, nxt, chosen, stop, wrap_ms):
        """Keep an assessment as the fitted state and record its iteration."""
        self.assessment_, self.model_, self.training_set_ = a, a.model, a.training_set
        if a.model is not None:  # wraps that touched nothing leave no fit to start from
            self.warm_start_ = tuple(hyperparameters(a.model).values())
            self.optimised_at_ = (getattr(a.model, "optimised_at_", None)
                                  or (len(a.training_set) if a.model.optimize
                                      else self.optimised_at_))
        self.isosurfaces_.append(a.isosurface)
        record = iteration_record(len(self.observations_), plane, why, observation, a,
                                  self.available_, chosen, wrap_ms)
        record.continue_reason = "" if stop == "threshold" else self.continue_reason_
        self.iterations_.append(record)
        self.stop_reason_, self._next = stop, nxt
        return record

    def state_dict(self):
        """The engine's state as a JSON-able dict (:meth:`from_state` loads it back;
        :func:`posecom.session.state.state_record`)."""
        from .state import state_record

        return state_record(self)

    @classmethod
    def from_state(cls, state, strategy=None, candidates=None):
        """The engine of :meth:`state_dict`, ready to continue as if never stopped.

        T and the model are rebuilt by a fit at the saved hyperparameters (not optimised), and
        the next fit starts from those same values, so the continuation is that of the
        uninterrupted session. At a stop, the final estimate is measured again on its model.

        Parameters
        ----------
        state : dict
        strategy : Strategy, optional
            Needed when the state's strategy is not a built-in one (a user's object).
        candidates : sequence of CandidatePlane, optional
            The wrap set's own candidates (e.g. a turntable's, with their table angles), in
            the state's order and with its keys; the state's records of them if omitted.

        Raises
        ------
        DataError
            If ``state`` is not an engine state.
        """
        from .state import rebuild, restore

        explorer = restore(cls, state, strategy, candidates)
        rebuild(explorer, explorer.optimised_at_)
        return explorer
