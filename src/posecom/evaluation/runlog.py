"""The finished runs of a sweep, kept as they finish, so an interrupted sweep loses none.

``posecom bench`` runs tens of sessions over minutes to hours. Each run is appended to the
output folder's :data:`LOG_NAME` (JSON lines) the moment it finishes; a Ctrl-C, a kill or a
lost machine loses at most the runs in flight, and ``posecom bench ... --resume`` runs only
the ones the log does not hold. The first line names the sweep (its set, objects, seeds, the
posecom version), so a resume with other options is refused rather than mixed into one
table. When the sweep's tables are written the log is removed: ``runs.json`` (the paper's
set) or ``generality.json`` then hold every run.
"""

import json
from pathlib import Path

from .. import __version__
from ..errors import FolderError
from ..io.rundir import remove_run

__all__ = ["BENCH_OUTPUTS", "LOG_NAME", "RunLog", "open_run_log"]

#: The log's file name in the sweep's output folder.
LOG_NAME = "runs.log.jsonl"
_FORMAT = "posecom-runlog-1"
#: What a finished bench leaves in its folder: the runs (the first two mark it finished),
#: the tables and plots of the paper's set, the generality table, the report.
BENCH_OUTPUTS = ("runs.json", "generality.json", "generality.md", "report.html",
                 *(f"{t}.{e}" for t in ("table1", "table2", "accuracy", "noise")
                   for e in ("md", "csv", "png")))


class RunLog:
    """An append-only record of a sweep's finished runs (:func:`open_run_log` opens one).

    Parameters
    ----------
    path : Path
        The log file.
    done : dict
        Run name (``"sphere/active/seed 0"``) -> its result as a JSON-able dict, the runs
        the log held when it was opened.
    """

    def __init__(self, path, done):
        self.path, self.done = Path(path), dict(done)

    def add(self, name, payload):
        """Record run ``name``'s result (a JSON-able dict): one line, flushed at once."""
        self.done[name] = payload
        with self.path.open("a") as fh:
            fh.write(json.dumps({"run": name, "result": payload}) + "\n")

    def remove(self):
        """Delete the log: the sweep's outputs now hold every run."""
        self.path.unlink(missing_ok=True)


def open_run_log(folder, sweep, resume=False, overwrite=False):
    """The run log of a sweep in ``folder``: a new one, or the one ``resume`` continues.

    Parameters
    ----------
    folder : path-like
        The sweep's output folder (made if missing).
    sweep : dict
        JSON-able description of what the sweep runs (set, objects, methods, seeds, options);
        a resumed log must have been written by the same sweep and the same posecom version.
    resume : bool
        Continue the log in ``folder``.
    overwrite : bool
        Start afresh even if ``folder`` holds an unfinished sweep's log.

    Returns
    -------
    RunLog

    Raises
    ------
    FolderError
        If ``folder`` holds an unfinished sweep and neither ``resume`` nor ``overwrite`` is
        given, or a finished one (:data:`BENCH_OUTPUTS`) without ``overwrite``, which removes
        its outputs; if ``resume`` finds no log, or one of another sweep or posecom version.
    """
    path = Path(folder) / LOG_NAME
    header = {"format": _FORMAT, "posecom": __version__, "sweep": sweep}
    if resume:
        return RunLog(path, _read(path, header))
    if path.exists() and not overwrite:
        raise FolderError(f"{folder} holds an unfinished bench ({_count(path)} runs done, "
                          f"{path.name}): give --resume to continue it, or --overwrite to "
                          "start afresh")
    finished = [n for n in BENCH_OUTPUTS[:2] if (Path(folder) / n).exists()]
    if finished and not overwrite:
        raise FolderError(f"{folder} holds a finished bench ({finished[0]}): give another "
                          f"--out, or --overwrite to replace it")
    if overwrite and (finished or path.exists()):  # a bench's folder: none of its old tables
        remove_run(folder, BENCH_OUTPUTS, (), ())  # may outlive their runs; others' files stay
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(header) + "\n")
    return RunLog(path, {})


def _options(sweep):
    """A sweep's options as one short line: ``key value`` pairs, long lists cut to their first
    three names and their count (a held-out draw's 12 members would fill the screen)."""
    if not isinstance(sweep, dict):
        return json.dumps(sweep)

    def value(v):
        if isinstance(v, list):
            names = ",".join(map(str, v[:3]))
            return names + (f",... ({len(v)} in all)" if len(v) > 3 else "")
        return json.dumps(v) if not isinstance(v, str) else v

    return ", ".join(f"{k} {value(v)}" for k, v in sweep.items())


def _read(path, header):
    """The runs of the log at ``path``, checked to be ``header``'s sweep."""
    if not path.exists():
        raise FolderError(f"--resume: {path.parent} holds no unfinished bench ({path.name} is "
                          "missing); run without --resume")
    lines = path.read_text().splitlines()
    try:
        first = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        first = None
    if not isinstance(first, dict) or first.get("format") != _FORMAT:
        raise FolderError(f"--resume: {path} is not a posecom bench log; remove it, or give "
                          "another --out")
    if first != header:
        what = ("posecom " + str(first.get("posecom"))
                if first.get("posecom") != __version__ else _options(first.get("sweep")))
        raise FolderError(f"--resume: {path} was written by another sweep ({what}); give its "
                          "options again, or --overwrite to start afresh")
    done = {}
    for line in lines[1:]:
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:  # the line a kill cut short: that run is run again
            continue
        done[entry["run"]] = entry["result"]
    return done


def _count(path):
    """Runs recorded in the log at ``path`` (its lines after the header)."""
    return max(len(path.read_text().splitlines()) - 1, 0)
