"""Output folders: one run per folder, a lock while it runs, ``--overwrite``.

A folder holds a run if it has one of :data:`RUN_MARKERS`. A command that writes a run
(``posecom run``, ``estimate``, ``wrap``) refuses such a folder unless ``overwrite``; then the
files posecom writes there (:data:`OUTPUT_FILES`, :data:`OUTPUT_PATTERNS`, :data:`OUTPUT_DIRS`)
are removed first and nothing else is touched; or unless ``resume`` (``posecom run --resume``),
which keeps them to continue the run.

While a command runs, ``OUT/.posecom.lock`` holds its process id and host: a second command
into the same folder refuses while that process is alive; a lock whose process has died
(killed, crashed) is stale and taken over. The lock is removed when the command ends, whatever
the way (error, interrupt).
"""

import json
import os
import shutil
import socket
import time
from pathlib import Path

from ..errors import FolderError

#: Files whose presence means the folder holds a run.
RUN_MARKERS = ("session.json", "wraps.json")
#: Files posecom writes into a run folder (removed by ``--overwrite``).
OUTPUT_FILES = ("session.json", "wraps.json", "points.npz", "estimate.ply", "metrics.json",
                "report.html", "state.json")
#: File patterns posecom writes (``posecom wrap``'s pictures, temporary files of atomic writes).
OUTPUT_PATTERNS = ("wrap_*.png", ".session.json.*.tmp", ".wraps.json.*.tmp", ".state.json.*.tmp",
                   "points.npz.tmp")
#: Folders posecom writes (removed whole by ``--overwrite``).
OUTPUT_DIRS = ("figures", "iterations")
LOCK_NAME = ".posecom.lock"


def holds_run(out):
    """The marker files of a run found in ``out`` (empty if none)."""
    out = Path(out)
    return [name for name in RUN_MARKERS if (out / name).exists()]


def remove_run(out, files=OUTPUT_FILES, patterns=OUTPUT_PATTERNS, dirs=OUTPUT_DIRS):
    """Remove the files posecom wrote into ``out`` (a run's by default: the names ``files``,
    the globs ``patterns``, the folders ``dirs``); return how many entries were removed."""
    out = Path(out)
    removed = 0
    paths = [out / n for n in files] + [p for pat in patterns for p in out.glob(pat)]
    for path in paths:
        if path.is_file() or path.is_symlink():
            path.unlink()
            removed += 1
    for name in dirs:
        if (out / name).is_dir() and not (out / name).is_symlink():
            shutil.rmtree(out / name)
            removed += 1
    return removed


def pid_alive(pid):
    """Whether process ``pid`` exists on this host and has not ended (a zombie, killed but not
    yet reaped by its parent, holds nothing: it is not alive)."""
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return not _zombie(pid)


def _zombie(pid):
    """Whether ``pid`` is a zombie (state Z in /proc; False where /proc is not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2:].startswith("Z")  # the name in (...) may hold spaces


def _read_lock(path):
    try:
        info = json.loads(path.read_text())
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


def _refuse_live(path, info):
    """Raise if the lock at ``path`` belongs to a live process (or one we cannot check)."""
    pid, host = info.get("pid"), info.get("host")
    if host not in (None, socket.gethostname()):
        raise FolderError(f"{path.parent} is locked by a posecom {info.get('command', 'run')} "
                          f"on host {host} (pid {pid}); if none runs there, remove {path}")
    if pid_alive(pid):
        since = time.strftime("%H:%M:%S", time.localtime(info.get("started", 0)))
        raise FolderError(f"{path.parent} is in use by posecom {info.get('command', 'run')} "
                          f"(pid {pid}, since {since}); wait for it to end, or choose another "
                          f"--out")


def acquire_lock(out, command="run"):
    """Create ``out/.posecom.lock`` for this process; take over a stale one.

    Returns
    -------
    Path
        The lock file.

    Raises
    ------
    FolderError
        If a live process holds the lock.
    """
    path = Path(out) / LOCK_NAME
    info = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
            "started": time.time()}
    for _ in range(5):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            held = _read_lock(path)
            if not held and time.time() - _mtime(path) < 2.0:
                time.sleep(0.2)  # being written by its owner
                continue
            _refuse_live(path, held)
            path.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(info, f)
        return path
    raise FolderError(f"cannot lock {out}: another posecom keeps taking it; try again")


def _mtime(path):
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def release_lock(path):
    """Remove the lock if it is this process's."""
    if _read_lock(path).get("pid") == os.getpid():
        Path(path).unlink(missing_ok=True)


class RunFolder:
    """Context manager of a command's output folder: locked, checked, cleared on request.

    Parameters
    ----------
    out : str or Path
    overwrite : bool
        Remove another run's files (:func:`remove_run`) instead of refusing the folder.
    command : str
        The command, for the lock and the messages.
    resume : bool
        Keep the run the folder holds, to continue it (``posecom run --resume``): the folder
        must hold a run; its lock is taken if stale, refused if its process is alive.

    Examples
    --------
    >>> with RunFolder("runs/apple", overwrite=True) as out:  # doctest: +SKIP
    ...     (out / "session.json").write_text("{}")
    """

    def __init__(self, out, overwrite=False, command="run", resume=False):
        self.out, self.overwrite, self.command = Path(out), overwrite, command
        self.resume, self.lock = resume, None
        if resume and overwrite:
            raise FolderError("give either --resume (continue the run in --out) or --overwrite "
                              "(replace it), not both")

    def __enter__(self):
        if self.out.exists() and not self.out.is_dir():
            raise FolderError(f"--out {self.out} is a file, not a folder; choose a folder")
        if self.resume and not holds_run(self.out):
            raise FolderError(f"{self.out} holds no run to resume; run without --resume")
        self.out.mkdir(parents=True, exist_ok=True)
        self.lock = acquire_lock(self.out, self.command)
        try:
            found = [] if self.resume else holds_run(self.out)
            if found and not self.overwrite:
                raise FolderError(f"{self.out} already holds a run ({', '.join(found)}); add "
                                  f"--overwrite to replace it, or choose another --out")
            if found:
                remove_run(self.out)
        except BaseException:
            release_lock(self.lock)
            raise
        return self.out

    def __exit__(self, *exc):
        release_lock(self.lock)
        return False


def check_data_outside(data, out, overwrite):
    """Refuse ``--overwrite`` of the folder the data are read from (it would delete them)."""
    data, out = Path(data).resolve(), Path(out).resolve()
    if overwrite and data.parent == out and data.name in OUTPUT_FILES:
        raise FolderError(f"--data {data} is in the --out folder that --overwrite would clear; "
                          f"choose another --out")
