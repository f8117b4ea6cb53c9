"""Where the runs of a sweep execute: ``local`` worker processes, or ``ray`` tasks on a cluster.

``posecom bench`` (both ``--set paper`` and ``--set generality``) hands its runs to
:func:`map_jobs`, which calls a module-level function once per run and reports each result as
it finishes. The engine decides only where the calls happen, never what they compute: a run
is the same function on the same arguments (its seed among them) on either engine, so the
tables are the same, timing aside (``docs/cluster.md``).

- ``local`` (the default, nothing to install): a process pool of ``jobs`` workers on this
  machine, or this process for ``jobs`` <= 1. Each worker's BLAS runs on its share of the
  cores (:func:`worker_blas_threads`; why: docs/cluster.md, "Threads").
- ``ray`` (``pip install "posecom[ray]"``): each run a Ray task. With an ``address`` the runs
  go to that running cluster; without one, to a Ray instance already started in this process
  (``ray.init``), else to a local instance of ``jobs`` CPUs started for the sweep. Only what
  :func:`map_jobs` started is shut down.

A run that raises stops the sweep with a :class:`~posecom.errors.RunError` naming the run
(object, method, seed) and the error's one line, not a worker's traceback.
"""

import os

from ..errors import ConfigError, MissingDependencyError, RunError

__all__ = ["ENGINES", "check_engine", "map_jobs", "worker_blas_threads"]

#: The engines :func:`map_jobs` knows.
ENGINES = ("local", "ray")

_RAY_FIX = 'pip install "posecom[ray]"'
_START_HINT = "start its head with `ray start --head` (docs/cluster.md), or check the address"


def check_engine(engine, address=None):
    """Refuse an unknown engine, an ``address`` without ``ray``, ``ray`` not installed, or an
    address nothing answers at.

    Raises
    ------
    ConfigError
        For an engine not in :data:`ENGINES`, an address given to the local engine, or one
        where no Ray cluster answers.
    MissingDependencyError
        For ``engine="ray"`` where Ray is not installed; the message names the extra.
    """
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    if address is not None and engine != "ray":
        raise ConfigError("--address is the address of a Ray cluster: give it with "
                          "--engine ray, or drop it")
    if engine == "ray":
        _import_ray()
        if address is not None:  # before a bench opens its folder: a refusal leaves nothing
            _check_reachable(address)


def _import_ray():
    try:
        import ray
    except ImportError:
        ray = None
    if not hasattr(ray, "remote"):  # not installed; or a folder named ray (Ray's /tmp/ray seen
        # as a namespace package from /tmp) where Ray is not
        raise MissingDependencyError(f"the ray engine needs Ray: {_RAY_FIX}")
    return ray


def map_jobs(fn, args, jobs, report, engine="local", address=None, names=None):
    """Call ``fn(*a)`` for each ``a`` of ``args`` and ``report(i, result)`` as each finishes.

    Parameters
    ----------
    fn : callable
        A module-level function (worker processes and Ray workers import it by name).
    args : sequence of tuple
        The arguments of each call; picklable.
    jobs : int
        Local worker processes (this process if <= 1); with ``engine="ray"`` and no running
        instance nor ``address``, the CPUs of the local Ray instance started for the sweep.
    report : callable
        ``report(i, result)`` with ``i`` the index into ``args``, in the order calls finish.
    engine : {"local", "ray"}
        Where the calls run (the module docstring).
    address : str, optional
        A running Ray cluster's address (``HEAD:6379``, or ``"auto"``); ``engine="ray"`` only.
    names : sequence of str, optional
        What each call is (``"sphere/active/seed 0"``), for the error of one that raises.

    Raises
    ------
    RunError
        When a call raises: the first that does, named, with its error's type and message
        (the original is chained as ``__cause__``); the calls not started are cancelled.
    MissingDependencyError
        When a call raises one (a worker without an optional extra), named the same way.
    """
    check_engine(engine, address)
    names = list(names) if names is not None else [f"job {i}" for i in range(len(args))]
    if engine == "ray":
        _map_ray(fn, args, max(jobs, 1), report, address, names)
    elif jobs > 1:
        _map_pool(fn, args, jobs, report, names)
    else:
        for i, a in enumerate(args):
            try:
                result, caught = _named_call(fn, a)
            except Exception as err:
                raise _run_error(names[i], err) from err
            _say(names[i], caught)
            report(i, result)


def _named_call(fn, args):
    """(``fn(*args)``, the warnings it gave: (text, category) each, once), so that the sweep's
    process says them with the run's name (runs end in any order, in other processes: a
    warning alone does not say whose it is)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*args)
    return result, list(dict.fromkeys((str(w.message), w.category) for w in caught))


def _say(name, caught):
    """The warnings of run ``name`` (:func:`_named_call`), each with its name in front."""
    import warnings

    for text, category in caught:
        warnings.warn(f"{name}: {text}", category, stacklevel=2)


def _run_error(name, err):
    """The one-line error of a run that raised ``err``."""
    kind = MissingDependencyError if isinstance(err, MissingDependencyError) else RunError
    message = str(err).strip().splitlines()
    return kind(f"run {name} failed: {type(err).__name__}: {message[0] if message else ''}"
                .rstrip(": "))


#: The variables BLAS libraries read their thread count from when they load.
_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def worker_blas_threads(jobs):
    """BLAS threads of each of ``jobs`` workers on this machine: its share of the cores.

    OpenBLAS starts one thread per core in every process; ``jobs`` processes doing linear
    algebra at once would hold ``jobs`` times more threads than cores, each waiting on the
    others' (a Ray worker gets ``OMP_NUM_THREADS=1`` from Ray itself).

    Parameters
    ----------
    jobs : int
        Worker processes running at once.

    Returns
    -------
    int
        ``cores // jobs``, at least 1, and no more than an ``OPENBLAS_NUM_THREADS`` or
        ``OMP_NUM_THREADS`` the user set.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover  (not on Linux)
        cores = os.cpu_count() or 1
    threads = max(1, cores // max(int(jobs), 1))
    for name in _THREAD_VARIABLES:
        given = os.environ.get(name, "")
        if given.isdigit() and int(given) >= 1:
            threads = min(threads, int(given))
    return threads


def _limit_blas(threads):
    """A pool worker's initializer: BLAS on ``threads`` threads for the worker's life.

    The variables reach the BLAS libraries the worker loads later (a spawned worker has none
    yet); threadpoolctl limits those already loaded (a forked worker inherits its parent's).
    """
    for name in _THREAD_VARIABLES:
        os.environ[name] = str(threads)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=threads)


def _map_pool(fn, args, jobs, report, names):
    import multiprocessing
    import sys
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # A process that has run Ray holds its threads and sockets, which a forked worker inherits
    # broken (it dies): after Ray, the workers are started fresh.
    context = multiprocessing.get_context("spawn") if "ray" in sys.modules else None
    pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_limit_blas,
                               initargs=(worker_blas_threads(min(jobs, len(args))),))
    try:
        futures = {pool.submit(_named_call, fn, a): i for i, a in enumerate(args)}
        for future in as_completed(futures):
            i = futures[future]
            try:
                result, caught = future.result()
            except Exception as err:
                raise _run_error(names[i], err) from err
            _say(names[i], caught)
            report(i, result)
    except KeyboardInterrupt:  # the calls in flight are lost either way: stop them now
        _stop_workers(pool)
        raise
    finally:  # on an error (or Ctrl-C) the calls not started are dropped, not run
        pool.shutdown(cancel_futures=True)


def _stop_workers(pool):
    """Terminate a process pool's workers (a Ctrl-C sent to this process alone would else
    wait for the runs in flight to finish, minutes of silence)."""
    stop = getattr(pool, "terminate_workers", None)  # Python 3.14
    if stop is not None:
        stop()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.terminate()


def _map_ray(fn, args, jobs, report, address, names):
    """The ray engine: one task per call, results as they complete (``ray.wait``)."""
    import logging

    ray = _import_ray()
    started = not ray.is_initialized()
    if started and address is None:
        ray.init(address="local", num_cpus=jobs, include_dashboard=False,
                 logging_level=logging.WARNING)  # "local": new, not a `ray start` one
    elif started:
        _check_reachable(address)
        try:
            ray.init(address=address, logging_level=logging.WARNING)
        except ConnectionError as err:
            first = str(err).splitlines()[0].rstrip(".")
            raise ConfigError(f"no Ray cluster at {address}: {first}; {_START_HINT}") from None
    try:
        task = ray.remote(fn)
        refs = {task.remote(*a): i for i, a in enumerate(args)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    report(refs[ref], _ray_result(ray, ref, names[refs[ref]]))
        finally:
            for ref in pending:  # an error or Ctrl-C: the sweep's other tasks are not wanted
                ray.cancel(ref)
    finally:
        if started:
            ray.shutdown()


def _check_reachable(address, timeout=10.0):
    """Refuse a ``HOST:PORT`` nothing answers at (Ray itself would retry it for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if "://" in address or not sep or not port.isdigit():
        return  # "auto", a ray:// client address: Ray's own checks
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        raise ConfigError(f"no Ray cluster answers at {address} ({err.strerror or err}); "
                          f"{_START_HINT}") from None


def _ray_result(ray, ref, name):
    """``ray.get(ref)``, a task's error turned into the run's one-line error."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:
        cause = getattr(err, "cause", None)
        cause = cause if isinstance(cause, BaseException) else err
        raise _run_error(name, cause) from cause
    except ray.exceptions.RayError as err:  # a worker or node lost, an object lost...
        raise _run_error(name, err) from err
