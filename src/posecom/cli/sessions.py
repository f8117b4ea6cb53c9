"""``posecom run`` and ``posecom estimate`` in their run folders: the progress rows, the
outputs as they are made (the figures by a renderer process beside the session), the end or
an interrupt, and the report page."""

import math
import shlex
import sys

import click

from ..errors import PosecomError


def wraps(n):
    """``n`` wraps in words: "1 wrap", "2 wraps"."""
    return f"{n} wrap{'' if n == 1 else 's'}"


def run_session(obj, spec, settings, planes, out, skin_noise, figures, save_iterations,
                plane_count, turntable=None):
    """``posecom run`` in its locked folder: a new session's writer, recorder and engine, and
    its ``session.json``, ``wraps.json`` (the header) and ``state.json`` before the first
    wrap, so that a run stopped at any time can be resumed."""
    from ..io.session import SessionWriter
    from ..report.figure_queue import renderer_queue
    from ..session.engine import Explorer
    from ..simulator.runs import WrapRecorder, run_header, save_state
    from ..simulator.session import run_candidates

    figures = renderer_queue(figures)  # drawn beside the session; one renderer for both
    writer = SessionWriter(out, run_header(obj, spec, settings, skin_noise, planes),
                           figures=figures, save_iterations=save_iterations)
    recorder = WrapRecorder(out, spec, obj, figures, skin_noise, settings.seed,
                            turntable=turntable, wrap_set=planes)
    explorer = Explorer(run_candidates(planes, turntable), settings)
    writer.write()
    recorder.write()
    save_state(out, explorer, recorder, plane_count, save_iterations)
    drive_session(obj, spec, settings, planes, out, writer, recorder, plane_count, explorer)


def _wait_for_figures(writer, complete):
    """Wait for the figures the renderer has still to draw, saying so if there are any; a
    Ctrl-C leaves them undrawn, and a ``complete`` run is said to be complete."""
    left = writer.drawings.queued() if writer.drawings is not None else 0
    if left:
        click.echo(f"drawing the last {left} figures (Ctrl-C leaves them undrawn)...")
    try:
        writer.close()
    except KeyboardInterrupt:
        click.echo("warning: the figures left were not drawn"
                   + ("; the run itself is complete" if complete else ""), err=True)


def _session_header(obj, spec, settings, n_candidates, out, relative):
    """The lines above a session's rows: what runs, the columns and their legend (u / sigma_f
    if ``relative``)."""
    click.echo(f"object {obj.name}, robot {spec.name}, strategy {settings.strategy}, seed "
               f"{settings.seed}, prior {settings.prior}, stop {settings.stop}, "
               f"{n_candidates} candidate wraps -> {out}/")
    u = "u/sf" if relative else "u"
    click.echo(f"{'wrap':>7} {'plane':>8} {'why':<10} {'status':<8} {'points':>5} "
               f"{'(by kind)':<31} {'max ' + u:>6} {'fit s':>6}")
    click.echo("  kinds: c contacts, a arm points, +/- points at +-d along the normals, r region "
               "walls, f free space")
    click.echo(f"  why: initial, the strategy's name, or search while nothing is touched; max "
               f"{u}: the largest of the planes left, on the scale of --threshold "
               f"{settings.threshold:g} (- none measured)")


def drive_session(obj, spec, settings, planes, out, writer, recorder, plane_count,
                  explorer=None):
    """The session in its folder: progress lines, outputs, state, the end or an interrupt."""
    import time

    from ..io.session import summary_line
    from ..progress import Progress
    from ..simulator.runs import INTERRUPTED_EXIT, finish, finish_interrupted, save_state
    from ..simulator.session import run_candidates, simulated_session

    n_candidates = len(run_candidates(planes, recorder.turntable))
    bar = Progress("wraps", total=n_candidates, echo=click.echo)
    relative = settings.stop == "coverage"  # its threshold is on u / sigma_f, the paper's on u

    def progress(record, session):
        bar.step(summary_line(record, len(session.candidates), relative))
        writer.iteration(record, session.training_set_, session.isosurfaces_[-1],
                         settings.n_initial, model=session.model_)
        save_state(out, session.explorer_, recorder, plane_count, writer.save_iterations)

    _session_header(obj, spec, settings, n_candidates, out, relative)
    start = time.perf_counter()
    try:
        with bar:
            session, _ = simulated_session(obj, spec, settings, planes=planes,
                                           on_iteration=progress, on_wrap=recorder.on_wrap,
                                           observe=recorder.observe, explorer=explorer,
                                           turntable=recorder.turntable)
    except KeyboardInterrupt:
        click.echo(finish_interrupted(writer, recorder, planes, settings), err=True)
        _wait_for_figures(writer, complete=False)
        sys.exit(INTERRUPTED_EXIT)
    except BaseException as err:
        if isinstance(err, BrokenPipeError):  # `posecom run | head`: keep the run, as Ctrl-C
            finish_interrupted(writer, recorder, planes, settings)
        elif isinstance(err, PosecomError):
            writer.fail(str(err))
        writer.close()
        raise
    low = finish(writer, session.explorer_.assessment_, session.stop_reason_, out, settings)
    click.echo(f"stopped: {session.stop_reason_} after {wraps(len(session.iterations))}, "
               f"{len(session.training_set_)} points, {time.perf_counter() - start:.1f} s")
    if session.stop_reason_ != "threshold":
        _say_known(session.continue_reason_)
    if low:
        click.echo(f"warning: low confidence: {low}", err=True)
    write_report(out)
    _wait_for_figures(writer, complete=True)
    click.echo(f"score it against the true object: posecom evaluate {shlex.quote(str(out))}")


def _say_known(why_not):
    """At a stop other than the threshold: whether the final estimate meets the stop rule on
    every candidate plane (``why_not`` empty), or why not."""
    if why_not:
        click.echo(f"warning: the estimate is not known to be complete: {why_not}", err=True)
    else:
        click.echo("the estimate is known: the stop rule holds on every candidate plane")


def report_estimate(r, writer, observations, settings, out):
    """Write and print the estimate of recorded wraps and its recommendation."""
    from ..io.recorded import outside_region
    from ..io.session import points_by_kind
    from ..simulator.runs import finish

    outside = outside_region(observations, settings.region)
    if outside:
        click.echo(f"warning: {outside}", err=True)
    writer.iteration(r.record, r.assessment.training_set, r.assessment.isosurface, n_initial=0)
    low = finish(writer, r.assessment, r.stop, out, settings)
    write_report(out)
    a = r.assessment
    click.echo(f"{wraps(len(observations))}, {len(a.training_set)} points "
               f"{points_by_kind(a.training_set.counts())}; {a.model.summary()}; fit "
               f"{a.fit_time_s:.2f} s; wrote {out}/")
    if r.next_plane is None:
        click.echo(f"no recommendation: {r.stop}")
        if r.stop != "threshold":  # as `posecom run` at such a stop
            _say_known(r.why_not_done)
    else:
        p = r.next_plane
        u = r.record.chosen["u"]
        click.echo(f"next plane: {p.key} (plane {p.index}, tilt {math.degrees(p.tilt):.1f} "
                   f"deg, {p.direction}), u = {'-' if u is None else f'{u:.3f}'}; not known "
                   f"yet: {r.why_not_done}")
    if r.stop == "threshold":
        click.echo("the estimate is known: every plane is below the threshold")
    if low:
        click.echo(f"warning: low confidence: {low}", err=True)


def write_report(run_dir, path=None):
    """Write the run folder's report.html and say where (posecom.report.run_page)."""
    from ..progress import Progress
    from ..report.run_page import write_run_report

    with Progress("report", echo=click.echo) as bar:
        path, size = write_run_report(run_dir, path, step=bar.status)
    click.echo(f"wrote {path} ({size / 2**20:.1f} MB)")
