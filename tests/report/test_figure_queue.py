"""The renderer process of a run's figures (posecom.report.figure_queue)."""

import os
import subprocess
import sys
import textwrap
import time
import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh

from posecom.errors import PosecomWarning
from posecom.gpis.surface import Isosurface
from posecom.report.estimate import plot_estimate
from posecom.report.figure_queue import FigureQueue, as_queue


def make_isosurface(subdivisions=2):
    """A 4 cm icosphere above the table, std linear in x."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.04)
    vertices = sphere.vertices + np.array([0.1, 0.05, 0.05])
    std = (vertices[:, 0] - vertices[:, 0].min()) / np.ptp(vertices[:, 0])
    region = np.array([[0.04, 0.16], [-0.01, 0.11], [0.0, 0.1]])
    return Isosurface(vertices, sphere.faces.astype(np.int64), std, np.zeros((2, 2, 2)),
                      region, 0.004, np.full(3, 0.004))


def pixels(path):
    return mpimg.imread(path)


def test_a_figure_drawn_by_the_renderer_is_the_figure_drawn_here(tmp_path):
    surface = make_isosurface()
    points = surface.vertices[::7]
    kinds = np.where(np.arange(len(points)) % 2, "contact", "arm")
    plot_estimate(surface, tmp_path / "here.png", title="t", points=points, point_kinds=kinds)
    with FigureQueue() as queue:
        queue.draw("estimate", tmp_path / "there.png", isosurface=surface, title="t",
                   points=points, point_kinds=kinds)
        assert queue._process is not None and queue._process.poll() is None
    assert queue.failures == []
    np.testing.assert_array_equal(pixels(tmp_path / "here.png"), pixels(tmp_path / "there.png"))
    assert not os.path.exists(queue._folder)  # its job files cleared


def test_the_renderer_is_not_in_the_sessions_process_group(tmp_path):
    """A Ctrl-C at the terminal goes to the session's process group, not to the renderer."""
    queue = FigureQueue()
    queue.draw("estimate", tmp_path / "a.png", isosurface=make_isosurface())
    try:
        assert os.getpgid(queue._process.pid) != os.getpgid(0)
    finally:
        queue.close()
    assert (tmp_path / "a.png").is_file()


def test_a_figure_that_cannot_be_drawn_is_one_warning_and_the_others_are_drawn(tmp_path):
    surface = make_isosurface()
    queue = FigureQueue()
    for name in ("bad1.png", "good.png", "bad2.png"):
        kinds = None if name == "good.png" else ["contact"]  # one kind for 162 points
        queue.draw("estimate", tmp_path / name, isosurface=surface, points=surface.vertices,
                   point_kinds=kinds)
    with pytest.warns(PosecomWarning, match=r"bad1.png: ValueError: Expected one kind per "
                                            r"point.*\(and 1 more figures\)") as caught:
        failures = queue.close()
    assert len([w for w in caught if issubclass(w.category, PosecomWarning)]) == 1
    assert [line.split(":")[0] for line in failures] == ["bad1.png", "bad2.png"]
    assert (tmp_path / "good.png").is_file()
    assert not (tmp_path / "bad1.png").exists()


def test_after_the_renderer_dies_its_figures_and_the_next_are_drawn_here(tmp_path):
    surface = make_isosurface(subdivisions=1)
    queue = FigureQueue()
    for name in ("first.png", "second.png"):  # killed before or while drawing them
        queue.draw("estimate", tmp_path / name, isosurface=surface)
    queue._process.kill()
    queue._process.wait()
    queue.draw("estimate", tmp_path / "third.png", isosurface=surface)
    assert not queue.background  # drawn here from now on
    assert (tmp_path / "third.png").is_file()
    with pytest.warns(PosecomWarning, match=r"renderer ended with status -9; its [12] figures "
                                            r"left are drawn here"):
        queue.close()
    assert (tmp_path / "first.png").is_file() and (tmp_path / "second.png").is_file()
    assert queue.failures == []


def test_a_renderer_that_cannot_start_leaves_every_figure_to_be_drawn_here(tmp_path,
                                                                          monkeypatch):
    import posecom.report.figure_queue as fq

    def no_process(*args, **kwargs):
        raise OSError("no such file")

    monkeypatch.setattr(fq.subprocess, "Popen", no_process)
    queue = FigureQueue()
    queue.draw("estimate", tmp_path / "a.png", isosurface=make_isosurface(subdivisions=1))
    assert (tmp_path / "a.png").is_file() and not queue.background
    assert queue._folder is not None and not os.path.exists(queue._folder)  # not left behind


def test_an_argument_that_cannot_be_sent_is_drawn_here(tmp_path):
    surface = make_isosurface(subdivisions=1)

    class Unpicklable(np.ndarray):
        def __reduce__(self):
            raise TypeError("not to be pickled")

    title = "here"
    queue = FigureQueue()
    queue.draw("estimate", tmp_path / "a.png", isosurface=surface,
               points=surface.vertices.view(Unpicklable), title=title)
    assert (tmp_path / "a.png").is_file()  # drawn here, before the call returned
    queue.draw("estimate", tmp_path / "b.png", isosurface=surface)
    assert queue._jobs == 1  # the next one goes to the renderer
    queue.close()
    assert (tmp_path / "b.png").is_file()


def test_a_ctrl_c_while_waiting_stops_the_renderer_and_is_raised(tmp_path, monkeypatch):
    queue = FigureQueue()
    queue.draw("estimate", tmp_path / "a.png", isosurface=make_isosurface())
    process = queue._process
    wait = process.wait

    def interrupted(*args, **kwargs):  # the first wait is interrupted, as by a Ctrl-C
        monkeypatch.setattr(process, "wait", wait)
        raise KeyboardInterrupt

    monkeypatch.setattr(process, "wait", interrupted)
    with pytest.raises(KeyboardInterrupt):
        queue.close()
    assert process.returncode == -9  # killed, not left behind
    assert not os.path.exists(queue._folder)


def test_when_the_session_dies_the_renderer_stops_and_clears_its_folder(tmp_path):
    """A killed ``posecom run`` leaves no renderer behind, nor its folder; the renderer stops
    before its next figure (the run folder may already be another run's)."""
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_figure_queue import make_isosurface
        from posecom.report.figure_queue import FigureQueue
        queue = FigureQueue()
        for i in range(20):
            queue.draw("estimate", {str(tmp_path)!r} + f"/{{i:02d}}.png",
                       isosurface=make_isosurface())
        print(queue._process.pid, queue._folder, flush=True)
        os._exit(0)  # as a SIGKILL: no close, no clean-up
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True)
    pid, folder = out.stdout.split()
    deadline = time.monotonic() + 120
    while _alive(int(pid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(int(pid))
    assert not os.path.exists(folder)
    assert len(list(tmp_path.glob("*.png"))) < 20  # it did not draw on to the end


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by init) counts as gone.
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_as_queue():
    assert as_queue(False) is None and as_queue(None) is None
    here = as_queue(True)
    assert isinstance(here, FigureQueue) and not here.background
    queue = FigureQueue()
    assert as_queue(queue) is queue


def test_drawing_here_warns_instead_of_raising(tmp_path):
    queue = FigureQueue(background=False)
    surface = make_isosurface(subdivisions=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        queue.draw("estimate", tmp_path / "bad.png", isosurface=surface,
                   points=surface.vertices, point_kinds=["arm"])
    assert any("bad.png: ValueError" in str(w.message) for w in caught)
    assert queue.failures and queue._process is None
