"""Drawing a run's figures in a second process, while the session goes on.

The PNGs of ``posecom run`` (an estimate per iteration, a picture per wrap) took about as long
as the session itself (matplotlib's Agg renderer, one core). A :class:`FigureQueue` hands each
figure to a renderer process (``python -m posecom.report.figure_queue``) and the session does
not wait for it; :meth:`FigureQueue.close` waits for the figures still queued at the end.

A figure is a picture of what the session already wrote, never part of its result: a figure
that cannot be drawn is a warning, never an error. A renderer that cannot start leaves every
figure to be drawn in this process, as without one; one that dies leaves the rest of its
queue, which :meth:`FigureQueue.close` draws here (with a warning), and the figures after it
are drawn here too. The renderer runs in its own process group (a Ctrl-C at the terminal
stops the session, not the pictures of the wraps it finished). When the session dies, the
renderer stops before its next figure (the run folder is no longer the session's: a new run
may take it) and removes its temporary folder.
"""

import contextlib
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import warnings
from importlib import import_module
from pathlib import Path

from ..errors import PosecomWarning

#: What the renderer may be asked to draw: name -> (module, function, the keyword of the
#: file it writes or of the run folder it reads).
DRAWERS = {"estimate": ("posecom.report.estimate", "plot_estimate", "path"),
           "wrap": ("posecom.report.figures", "draw_wrap", "path"),
           "series": ("posecom.report.paper_figure", "plot_run_series", "run_dir")}

#: The last line a session sends: input that ends without it means the session died.
END = b"end\n"

#: The renderer's niceness: the session's fits come first, the pictures take the core left.
RENDERER_NICE = 5


def draw(name, path, arguments):
    """Draw one figure here and now: ``DRAWERS[name]`` with ``path`` (the figure's file, or
    the run folder of the ``series`` figure) and ``arguments``."""
    module, function, keyword = DRAWERS[name]
    getattr(import_module(module), function)(**{keyword: path}, **arguments)


class FigureQueue:
    """Figures drawn by a renderer process, or in this process.

    Parameters
    ----------
    background : bool
        Draw in a renderer process (started at the first figure); False draws each figure
        when it is asked for, as before.
    """

    def __init__(self, background=True):
        self.background = background
        self._process = self._folder = None
        self._jobs = 0
        self.failures = []

    def draw(self, name, path, **arguments):
        """Draw one figure, in the renderer (the call returns at once) or here.

        Parameters
        ----------
        name : str
            A key of :data:`DRAWERS`.
        path : str or Path
            The PNG to write (the run folder for ``"series"``).
        **arguments
            The drawing function's other arguments; sent to the renderer pickled (a figure
            whose arguments cannot be pickled is drawn here).
        """
        if self.background and self._start():
            try:
                job = pickle.dumps((name, str(Path(path).resolve()), arguments),
                                   pickle.HIGHEST_PROTOCOL)
            except Exception:  # a figure that cannot be sent is drawn here
                job = None
            if job is not None and self._send(job):
                return
        self._draw_here(name, path, arguments)

    def _send(self, job):
        """Hand one pickled job to the renderer; False (and draw here from now on) if it died."""
        path = Path(self._folder) / f"job_{self._jobs:05d}.pkl"
        try:
            path.write_bytes(job)
            self._process.stdin.write(f"{path}\n".encode())
            self._process.stdin.flush()
        except OSError:
            path.unlink(missing_ok=True)
            self.background = False
            return False
        self._jobs += 1
        return True

    def _draw_here(self, name, path, arguments):
        try:
            draw(name, path, arguments)
        except Exception as err:  # a picture never fails the run it shows
            self._failed(f"{Path(path).name}: {type(err).__name__}: {err}")

    def _start(self):
        if self._process is not None:
            self.background = self._process.poll() is None  # a dead renderer: draw here
            return self.background
        try:
            self._folder = tempfile.mkdtemp(prefix="posecom-figures-")
            with open(Path(self._folder) / "stderr.txt", "wb") as said:
                self._process = subprocess.Popen(
                    [sys.executable, "-m", "posecom.report.figure_queue", self._folder,
                     str(os.getpid())],
                    stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=said,
                    env=_renderer_environment(), start_new_session=True)
        except OSError:  # no renderer: every figure is drawn here, as without one
            shutil.rmtree(self._folder, ignore_errors=True)
            self._process = None
            self.background = False
            return False
        return True

    def queued(self):
        """Figures sent to the renderer and not yet drawn, the one it draws now included (0
        when drawing here)."""
        if self._process is None:
            return 0
        return len(list(Path(self._folder).glob("job_*.pkl")))

    def close(self):
        """Wait for the queued figures; draw here those a renderer that died left; warn of
        any not drawn. A Ctrl-C while waiting stops the renderer, leaves its figures
        undrawn and is raised again.

        Returns
        -------
        list of str
            One line per figure that was not drawn.
        """
        if self._process is not None:
            with contextlib.suppress(OSError):  # a renderer that died is said by its status
                self._process.stdin.write(END)
            with contextlib.suppress(OSError):
                self._process.stdin.close()
            try:
                status = self._process.wait()
            except KeyboardInterrupt:
                self._process.kill()
                self._process.wait()
                self._cleanup()
                raise
            self._collect(status)
            self._cleanup()
        return self.failures

    def _collect(self, status):
        """The renderer's errors as one warning; the jobs it left (it died) drawn here."""
        folder = Path(self._folder)
        errors = folder / "errors.txt"
        lines = errors.read_text(errors="replace").splitlines() if errors.is_file() else []
        if lines:  # one warning: the first figure's error, and how many more
            more = f" (and {len(lines) - 1} more figures)" if len(lines) > 1 else ""
            self._failed(lines[0] + more)
            self.failures[-1:] = lines
        left = sorted(folder.glob("job_*.pkl"))
        if status != 0:
            said = (folder / "stderr.txt").read_text(errors="replace").split("\n")
            last = next((s.strip() for s in reversed(said) if s.strip()), "")
            warnings.warn(f"the figure renderer ended with status {status}"
                          f"{f' ({last})' if last else ''}; its {len(left)} figures left are "
                          f"drawn here", PosecomWarning, stacklevel=3)
        for job in left:
            try:
                with open(job, "rb") as f:
                    name, path, arguments = pickle.load(f)
            except (OSError, pickle.UnpicklingError, EOFError) as err:
                self._failed(f"{job.name}: {type(err).__name__}: {err}")
                continue
            self._draw_here(name, path, arguments)

    def _cleanup(self):
        shutil.rmtree(self._folder, ignore_errors=True)
        self._process = None

    def _failed(self, line):
        self.failures.append(line)
        warnings.warn(f"a figure was not drawn: {line}", PosecomWarning, stacklevel=3)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def renderer_queue(figures):
    """A :class:`FigureQueue` with a renderer process if ``figures``, else None (the
    command line's runs: one queue shared by the writer and the recorder)."""
    return FigureQueue() if figures else None


def as_queue(figures):
    """The queue of a writer's ``figures`` argument.

    Parameters
    ----------
    figures : bool, None or FigureQueue

    Returns
    -------
    FigureQueue or None
        None for False or None, a queue that draws here for True, the queue itself.
    """
    if isinstance(figures, FigureQueue):
        return figures
    return FigureQueue(background=False) if figures else None


def _renderer_environment():
    """This process's environment, with posecom importable and one BLAS thread."""
    env = dict(os.environ)
    package_root = Path(__file__).resolve().parents[2]
    if package_root not in {Path(p or ".").resolve() for p in sys.path}:  # not installed
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(package_root),
                                                        env.get("PYTHONPATH")) if p)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = "1"
    env["MPLBACKEND"] = "Agg"
    return env


def _serve(folder, parent):
    """The renderer: one job file per input line, drawn, deleted; errors to errors.txt."""
    with contextlib.suppress(AttributeError, OSError):  # not on every platform
        os.nice(RENDERER_NICE)
    # ``parent`` is the session's pid as it said it: if it has died before this process
    # started, os.getppid() here is already another's.
    errors, ended = Path(folder) / "errors.txt", False
    for line in sys.stdin.buffer:
        if line == END:
            ended = True
            break
        if os.getppid() != parent:  # the session died: its folder is no longer its own
            break
        job = Path(line.decode().strip())
        shown = job.name
        try:
            with open(job, "rb") as f:
                name, path, arguments = pickle.load(f)
            shown = Path(path).name
            draw(name, path, arguments)
        except Exception as err:  # said at the end; the session draws on
            with open(errors, "a") as f:
                f.write(" ".join(f"{shown}: {type(err).__name__}: {err}".split()) + "\n")
        finally:
            job.unlink(missing_ok=True)
    if not ended:  # the session died: no one is left to read or clear the folder
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    _serve(sys.argv[1], int(sys.argv[2]))
