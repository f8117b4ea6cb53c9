"""How the next plane is chosen once the initial planes are wrapped (paper section 3.4).

A strategy is any object with a ``name`` (str, recorded as the ``why`` of the wraps it
chooses) and a method ``choose(assessment, available, settings, rng) -> int``: the index in
``available`` (the candidate planes not yet wrapped, a non-empty list of
:class:`~posecom.session.settings.CandidatePlane`) of the plane to wrap next. ``assessment`` is
the :class:`~posecom.session.explore.Assessment` of the wraps so far (``uncertainties``: u of
each plane of ``available``, in its order, NaN where the plane does not cut the estimate);
``rng`` is the session's seeded ``numpy.random.Generator`` (the only randomness a strategy may
use, so that the same seed gives the same session and a resumed session continues it). The
stopping rule is the same for every strategy (:mod:`posecom.session.stopping`); a strategy is
asked only when the session goes on. Built in: :class:`Active` (the paper's), :class:`Random`,
:class:`Sequential`.
"""

from typing import Protocol, runtime_checkable

from ..errors import ConfigError


@runtime_checkable
class Strategy(Protocol):
    """The protocol of a strategy: a ``name`` (the ``why`` of its steps) and ``choose``.

    ``choose(assessment, available, settings, rng)`` returns the index in ``available`` (the
    candidate planes not yet wrapped, a list of CandidatePlane) of the plane to wrap next.
    ``assessment.uncertainties`` is lined up with ``available`` (u of each plane, NaN where it
    does not cut the estimate); ``assessment.model`` and ``assessment.isosurface`` are the
    estimate; ``rng`` is the session's seeded generator, the only randomness allowed. A
    strategy given to the engine as an object takes the place of ``settings.strategy``, which
    then names only the default; the engine's ``strategy.name`` and its state say which ran.
    """

    name: str

    def choose(self, assessment, available, settings, rng):
        """Index in ``available`` of the plane to wrap next."""


class Active:
    """The paper's: the plane of largest u
    (:meth:`posecom.session.explore.Assessment.active_choice`)."""

    name = "active"

    def choose(self, assessment, available, settings, rng):
        return assessment.active_choice(settings)


class Random:
    """A uniformly random plane among those left, drawn from the session's generator."""

    name = "random"

    def choose(self, assessment, available, settings, rng):
        return int(rng.integers(len(available)))


class Sequential:
    """The plane of lowest index (in the order of the candidates) among those left."""

    name = "sequential"

    def choose(self, assessment, available, settings, rng):
        return 0


#: The built-in strategies by name (``SessionSettings.strategy``, ``--strategy``).
BUILTIN_STRATEGIES = {s.name: s for s in (Active, Random, Sequential)}


def make_strategy(strategy):
    """A strategy object from a built-in name, or ``strategy`` itself if it is one.

    Raises
    ------
    ConfigError
        For an unknown name, or an object without ``name`` and ``choose``.
    """
    if isinstance(strategy, str):
        if strategy not in BUILTIN_STRATEGIES:
            raise ConfigError(f"strategy must be one of {', '.join(BUILTIN_STRATEGIES)} or a "
                              f"Strategy object, got {strategy!r}")
        return BUILTIN_STRATEGIES[strategy]()
    if not (isinstance(strategy, Strategy) and isinstance(strategy.name, str)):
        raise ConfigError(f"a strategy needs a str `name` and a method `choose(assessment, "
                          f"available, settings, rng)`, got {strategy!r}")
    return strategy
