"""Command-line interface: ``posecom`` and its commands (``bench`` in :mod:`posecom.cli.bench`)."""

import contextlib
import math
import sys
import warnings
from pathlib import Path

import click
import numpy as np

from ..errors import MissingDependencyError, PosecomError, PosecomWarning
from ..io.wraps import WRAP_DIRECTIONS
from .bench import bench
from .options import (
    load_scene_object,
    object_options,
    pop_session_options,
    session_options,
    session_setup,
    turntable_options,
)
from .sessions import drive_session, report_estimate, run_session, wraps, write_report

_TABLE = "{:>5} {:>6} {:>9} {:<8} {:>8} {:>5} {:>5} {:>8}"


def _fail(message, code=2):
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


def _one_line_warnings(shown):
    """A ``showwarning`` that prints posecom's warnings as one ``warning:`` line on stderr."""

    def show(message, category, *args, **kwargs):
        if issubclass(category, PosecomWarning):
            click.echo(f"warning: {message}", err=True)
        else:
            shown(message, category, *args, **kwargs)

    return show


class _Group(click.Group):
    """Turns the user-facing errors into one line and a non-zero exit, never a traceback;
    usage errors (a bad option value) too, and posecom's warnings into ``warning:`` lines."""

    def invoke(self, ctx):
        with warnings.catch_warnings():
            warnings.simplefilter("always", PosecomWarning)
            warnings.showwarning = _one_line_warnings(warnings.showwarning)
            try:
                return super().invoke(ctx)
            except click.UsageError as err:
                hint = f" (see `{err.ctx.command_path} --help`)" if err.ctx else ""
                if isinstance(err, click.NoSuchOption) and err.option_name[1:2].isdigit():
                    hint = (": a value starting with '-' reads as an option; join the values "
                            "to the option, e.g. --region=-0.5,0.5,-0.5,0.5,0,0.5")
                _fail(f"{err.format_message().rstrip('.')}{hint}")
            except MissingDependencyError as err:
                _fail(str(err), 3)
            except PosecomError as err:
                _fail(str(err))
            except BrokenPipeError as err:  # `posecom ... | head`: the reader left, say no more
                if _stdout_broken():
                    _quiet_exit()
                _fail(f"{err.strerror or err}")  # another pipe (a worker's): a real failure
            except OSError as err:
                _fail(f"{err.strerror or err}: {err.filename or ''}".rstrip(": "))
            except KeyboardInterrupt:  # `run` and `bench` keep their work and say so first
                _fail("interrupted", 130)


def _stdout_broken():
    """Whether our own stdout is a pipe whose reader has gone (poll says POLLERR on it)."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(event & select.POLLERR for _, event in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no file descriptor, or no poll
        return False


def _quiet_exit():
    """Exit as a program killed by SIGPIPE (141), with stdout pointed at /dev/null so that
    Python's own flush at exit does not raise again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    sys.exit(141)


@click.group(cls=_Group)
@click.version_option(package_name="posecom")
def main():
    """Shape estimation by touch-based continuum manipulation (POSE-CoM). SI units throughout."""


@main.command()
@click.option("--export", "export", nargs=2, metavar="NAME FILE",
              help="Write the placed (world-frame) mesh of built-in object NAME to FILE "
                   "(.stl, .obj, .ply, .off or .glb).")
def objects(export):
    """List the built-in objects with their sizes, or export one."""
    from ..errors import ConfigError
    from ..scene.objects import BUILTIN_OBJECTS, builtin_object, export_object, list_objects

    if export:
        name, path = export
        if name not in BUILTIN_OBJECTS:  # builtin_object's advice (a mesh file) is not for here
            raise ConfigError(f"unknown object {name!r}; --export takes a built-in object: "
                              f"{', '.join(BUILTIN_OBJECTS)}")
        export_object(builtin_object(name), path)
        click.echo(f"wrote {path}")
        return
    click.echo(f"{'name':<9} {'x (mm)':>7} {'y (mm)':>7} {'z (mm)':>7} {'faces':>6}  description")
    for row in list_objects():
        if row.extents is None:
            click.echo(f"{row.name:<9} {'-':>7} {'-':>7} {'-':>7} {'-':>6}  {row.description}")
            continue
        x, y, z = (1e3 * row.extents).tolist()
        click.echo(f"{row.name:<9} {x:7.1f} {y:7.1f} {z:7.1f} {row.n_faces:6d}  {row.description}")


@main.command()
@object_options
@click.option("--config", default="default", show_default=True,
              help="Robot preset (default, paper, dense) or a TOML file.")
@click.option("--all", "all_wraps", is_flag=True, help="Run every wrap of the plane set.")
@click.option("--plane", "plane_index", type=int, help="Index of the plane to wrap on.")
@click.option("--direction", type=click.Choice(list(WRAP_DIRECTIONS)),
              help="Only this direction (default: the paper's two, ccw and cw).")
@click.option("--planes", "plane_count", type=int, default=6, show_default=True,
              help="Number of wrapping planes (tilts) of the paper's wrap set; each is "
                   "wrapped ccw and cw (--direction cw-low for the third direction of "
                   "`posecom run`'s set).")
@click.option("--tilt-min", type=float, default=10.0, show_default=True,
              help="Smallest tilt from the table (degrees).")
@click.option("--tilt-max", type=float, default=50.0, show_default=True,
              help="Largest tilt from the table (degrees).")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Folder for wraps.json and the wrap pictures; default out/<object>.")
@click.option("--overwrite", is_flag=True,
              help="Replace the run the --out folder holds (only the files posecom wrote).")
@click.option("--no-figures", is_flag=True, help="Skip the pictures (faster).")
def wrap(object_name, mesh, scale, fit_region, recentre, y_up, config, all_wraps, plane_index,
         direction, plane_count, tilt_min, tilt_max, out, overwrite, no_figures):
    """Wrap the arm around an object by touch on one or every wrapping plane.

    Prints one row per wrap and writes OUT/wraps.json (rewritten after every wrap, so an
    interrupted run keeps what it did) and OUT/wrap_<plane>_<direction>.png. The planes are
    the paper's set (--planes 6 tilts over 10-50 deg), not `posecom run`'s default (16 tilts
    from its region): plane 3 here is another plane than plane 3 of a run.
    """
    from ..budget import check_taxels
    from ..io.rundir import RunFolder
    from ..limits import check_tilts_degrees, check_wrap_choice
    from ..robot.spec import load_spec
    from ..scene.placement import check_placement
    from ..wrapping.clearance import check_initial_clearance
    from ..wrapping.planes import ALL_DIRECTIONS, DIRECTIONS, wrapping_planes

    spec = load_spec(config)
    check_taxels(spec)
    check_wrap_choice(all_wraps, plane_index, direction, plane_count)
    check_tilts_degrees(tilt_min, tilt_max, plane_count)
    obj = load_scene_object(object_name, mesh, scale, fit_region, recentre, y_up)
    check_placement(obj, spec.base[:3, 3], reach=spec.reach, clearance=2 * spec.radius)
    wrap_set = wrapping_planes(spec, plane_count, (math.radians(tilt_min), math.radians(tilt_max)),
                               ALL_DIRECTIONS if direction == "cw-low" else DIRECTIONS)
    planes = [p for p in wrap_set if plane_index in (None, p.index)
              and direction in (None, p.direction)]
    check_initial_clearance(obj, spec, planes)  # a start inside the object senses nothing true
    with RunFolder(out or Path("out") / obj.name, overwrite, "wrap") as out:
        _wrap_planes(obj, spec, planes, out, no_figures, wrap_set)


def _wrap_planes(obj, spec, planes, out, no_figures, wrap_set=None):
    """``posecom wrap``'s loop: one row per wrap, wraps.json after every one."""
    from ..io.files import write_json
    from ..io.wraps import wraps_document
    from ..report.figure_queue import renderer_queue
    from ..report.figures import wrap_drawing
    from ..wrapping.planner import plan_wrap

    click.echo(f"object {obj.name} ({obj.source}), robot {spec.name}: {spec.n_sections} sections,"
               f" kappa <= {spec.kappa_max:g} 1/m; {wraps(len(planes))} -> {out}/")
    click.echo(_TABLE.format("plane", "dir", "tilt(deg)", "status", "contacts", "arm", "steps",
                             "time(ms)"))
    results = []
    with renderer_queue(not no_figures) or contextlib.nullcontext() as drawings:
        for plane in planes:
            result = plan_wrap(obj.distance, spec, plane)
            results.append(result)
            click.echo(_TABLE.format(plane.index, plane.direction,
                                     f"{math.degrees(plane.tilt):.1f}", result.status,
                                     len(result.contacts), len(result.arm_points),
                                     result.enclosing_steps + result.advancing_steps,
                                     f"{result.time_ms:.1f}"))
            write_json(out / "wraps.json", wraps_document(spec, obj, results, wrap_set=wrap_set),
                       indent=None)
            if drawings is not None:
                drawings.draw("wrap", out / f"wrap_{plane.index}_{plane.direction}.png",
                              drawing=wrap_drawing(result, obj.mesh, spec))
    done = sum(r.complete for r in results)
    times = [r.time_ms for r in results]
    click.echo(f"{done}/{len(results)} complete; median T_wrap {np.median(times):.1f} ms; "
               f"wrote {out / 'wraps.json'}")
    for r in results:
        if not r.complete:
            click.echo(f"  plane {r.plane.index} {r.plane.direction}: {r.reason}")
    if not any(len(r.contacts) for r in results):
        click.echo(f"warning: no wrap touched the object (robot {spec.name}, kappa <= "
                   f"{spec.kappa_max:g} 1/m): the data hold nothing to estimate from; see "
                   f"docs/robot.md", err=True)


@main.command()
@object_options
@click.option("--config", default="default", show_default=True,
              help="Robot preset (default, paper, dense) or a TOML file.")
@click.option("--strategy", type=click.Choice(["active", "random", "sequential"]),
              default="active", show_default=True, help="How the next plane is chosen.")
@click.option("--initial", "n_initial", type=int, default=4, show_default=True,
              help="Random initial planes.")
@click.option("--max-wraps", type=int, default=None,
              help="Stop after this many wraps (default: no bound; the stop rule or the "
                   "planes end the run).")
@click.option("--skin-noise", nargs=2, type=float, default=(0.0, 0.0), show_default=True,
              metavar="POS NORMAL",
              help="Tactile skin noise: contact position std (m) and normal std (rad).")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Output folder; default runs/<object>.")
@click.option("--resume", is_flag=True,
              help="Continue the interrupted or killed run in --out (its own object, robot "
                   "and settings), plane for plane as if it had not stopped.")
@turntable_options
@session_options
def run(object_name, mesh, scale, fit_region, recentre, y_up, config, strategy, n_initial,
        max_wraps, skin_noise, out, resume, no_figures, save_iterations, overwrite, **options):
    """The POSE-CoM session on a simulated robot: wrap, estimate, choose the next plane.

    Writes session.json, points.npz, state.json and estimate.ply into OUT (after every wrap,
    so an error keeps what was done), figures/ and wraps.json. OUT must not hold another run
    (unless --overwrite or --resume) nor be in use by another posecom. Ctrl-C ends the run
    with the estimate of the wraps finished (stop_reason "interrupted", exit status 130);
    `posecom run --resume --out OUT` continues it, or a killed run, from state.json.
    """
    from ..io.rundir import RunFolder
    from ..robot.spec import load_spec
    from ..simulator.runs import check_run, turntable_placement

    if resume:
        _resume(out, overwrite, not no_figures, save_iterations)
        return
    spec = load_spec(config)
    table_options = options.pop("turntable_angles"), options.pop("turntable_axis")
    obj = turntable_placement(load_scene_object(object_name, mesh, scale, fit_region, recentre,
                                                y_up), recentre, *table_options)
    options = pop_session_options(options)
    plane_count = options["plane_count"]
    settings, planes = session_setup(spec, options, strategy=strategy, n_initial=n_initial,
                                      max_wraps=max_wraps)
    turntable = check_run(obj, spec, settings, planes, skin_noise, *table_options)
    if mesh is not None:  # what was read and where it stands, before minutes of work on it
        size = " x ".join(f"{100 * e:.1f}" for e in obj.extents)
        click.echo(f"mesh {obj.description}, {size} cm, on the table at x, y = "
                   f"{obj.bounds[0, 0]:.3f}..{obj.bounds[1, 0]:.3f}, "
                   f"{obj.bounds[0, 1]:.3f}..{obj.bounds[1, 1]:.3f} m")
    with RunFolder(out or Path("runs") / obj.name, overwrite, "run") as out:
        run_session(obj, spec, settings, planes, out, skin_noise, not no_figures,
                    save_iterations, plane_count, turntable)


def _resume(out, overwrite, figures, save_iterations):
    """``posecom run --resume``: the run in OUT continued with its own options."""
    from ..io.rundir import RunFolder
    from ..simulator.runs import resume_run

    ctx = click.get_current_context()
    given = [p.opts[0] for p in ctx.command.params
             if p.name not in ("out", "resume", "no_figures", "save_iterations", "overwrite")
             and ctx.get_parameter_source(p.name) is not click.core.ParameterSource.DEFAULT]
    if out is None:
        raise PosecomError("--resume needs --out: the folder of the run to continue")
    if given:
        raise PosecomError(f"--resume continues the run with the options it was started with;"
                           f" drop {', '.join(given)}")
    with RunFolder(out, overwrite, "run", resume=True) as out:
        r = resume_run(out, figures, save_iterations)
        done = len(r.explorer.observations_)
        again = (f" (wrap {done + 1}, made but not yet estimated when the run stopped, is made "
                 f"again: the same wrap)" if r.made_again else "")
        click.echo(f"resuming the run in {out}/ after {wraps(done)}{again}")
        drive_session(r.obj, r.spec, r.settings, r.planes, out, r.writer, r.recorder,
                      r.plane_count, r.explorer)


@main.command()
@click.option("--data", required=True, type=click.Path(dir_okay=False),
              help="Recorded wraps (the wraps.json schema, docs/wraps-json.md).")
@click.option("--out", type=click.Path(file_okay=False), default="runs/estimate",
              show_default=True, help="Output folder.")
@session_options
def estimate(data, out, no_figures, save_iterations, overwrite, **options):
    """Estimate the shape from recorded wraps (a real robot's or `posecom wrap`'s) and print the
    recommended next plane.

    The data are checked first (docs/wraps-json.md: the schema, finite numbers, unit normals,
    the wrap set's planes, points in the region) and so is the size of the work
    (docs/reliability.md). OUT must not hold another run, unless --overwrite.
    """
    from ..budget import check_recorded, fit_seconds, human_seconds
    from ..io.recorded import check_in_region, check_planes, warn_dense_arm_points
    from ..io.rundir import RunFolder, check_data_outside
    from ..io.session import SessionWriter
    from ..io.wraps import read_wraps
    from ..report.figure_queue import renderer_queue
    from ..robot.spec import get_preset, spec_from_dict
    from ..session.explore import estimate_recorded
    from ..simulator.session import uses_recorded_wrap_set, wrap_set_candidates

    document, observations = read_wraps(data)
    robot = document.get("robot")
    spec = (spec_from_dict(robot, source=f"{data}: robot", extra_keys="warn") if robot
            else get_preset("default"))
    if not robot:
        click.echo(f"warning: {data} names no robot (no 'robot' block): the default preset's "
                   f"arm is assumed (its reach and wrap set); record the robot's in the file "
                   f"(docs/wraps-json.md)", err=True)
    chosen = options["plane_count"] is not None or options["directions"] is not None
    settings, planes = session_setup(spec, pop_session_options(options))
    candidates = wrap_set_candidates(document, planes, str(data), recorded=not chosen,
                                     region=settings.region)
    check_in_region(observations, settings.region, str(data), reach=spec.reach)
    warn_dense_arm_points(observations, spec.arm_point_spacing, str(data))
    check_planes(observations, candidates, str(data),
                 recorded_set=uses_recorded_wrap_set(document, recorded=not chosen),
                 turntable=bool(document.get("turntable")))
    m = check_recorded(observations, settings)
    check_data_outside(data, out, overwrite)
    _warn_other_settings(data, settings)
    source = str(Path(data).resolve())  # evaluate and report find it from any folder
    with RunFolder(out, overwrite, "estimate") as out, SessionWriter(
            out, {"object": document.get("object", {"name": "recorded", "source": source}),
                  "robot": spec.to_dict(), "settings": settings.to_dict(), "data": source},
            figures=renderer_queue(not no_figures),
            save_iterations=save_iterations) as writer:
        click.echo(f"{wraps(len(observations))}, {m:,} training points: fitting the GPIS "
                   f"(about {human_seconds(fit_seconds(m, settings.gpis))})...")
        try:
            r = estimate_recorded(observations, candidates, settings, source=str(data))
        except PosecomError as err:
            writer.fail(str(err))
            raise
        report_estimate(r, writer, observations, settings, out)


def _warn_other_settings(data, settings):
    """A warning when ``data`` is a run's wraps.json and this estimate's settings differ from
    the run's in what shapes the estimate (then it is not the run's)."""
    from ..io.session import run_settings_beside
    from ..session.settings import differing_estimate_fields

    recorded = run_settings_beside(data)
    differ = differing_estimate_fields(settings, recorded) if recorded else []
    if differ:
        click.echo(f"warning: {data} is a run's, made with other {', '.join(differ)} (its "
                   f"session.json): this estimate is not the run's; give the run's options "
                   f"(e.g. --region, --method, --prior) to get it", err=True)


@main.command()
@click.argument("run_dir", type=click.Path(file_okay=False))
def evaluate(run_dir):
    """Metrics of a finished run against its ground truth (writes RUN_DIR/metrics.json and
    remakes RUN_DIR/report.html with them).

    RUN_DIR is a `posecom run` folder, or a `posecom estimate` folder of simulated wraps (its
    object known); recorded data of a real robot have no ground truth. The metrics
    (docs/metrics.md): Chamfer distance (mm, symmetric mean of the closest-point distances
    between the estimate and the true surface; lower is better); F-score at 2, 5 and 10 mm
    (the harmonic mean of precision, the share of the estimate within that distance of the
    truth, and recall, the share of the truth within it of the estimate; 1 is perfect); the
    same over the reachable part (the true surface within 5 mm of a contact any wrap of the
    set makes); IoU (volume of intersection over union, 4 mm voxels); and the
    wrap-configuration distance of the paper's Table 2 (every wrap replanned on the estimate
    against the same wrap on the true object, normalised; 0 is identical).
    """
    from ..evaluation.evaluate import evaluate_directory
    from ..progress import Progress

    with Progress("evaluate", echo=click.echo) as bar:
        r = evaluate_directory(run_dir, step=bar.status)
    click.echo(f"{r['object']}: {wraps(r['wraps'])}")
    click.echo(f"  Chamfer {r['chamfer_mm']:.2f} mm, F-score @2/5/10 mm {r['f2']:.3f} / "
               f"{r['f5']:.3f} / {r['f10']:.3f}, IoU {r['iou']:.3f}")
    click.echo(f"  reachable part: Chamfer {r['reach_chamfer_mm']:.2f} mm, F-score @2/5/10 mm "
               f"{r['reach_f2']:.3f} / {r['reach_f5']:.3f} / {r['reach_f10']:.3f}")
    click.echo(f"  wrap-configuration distance (Table 2) {r['wrap_distance']:.3f}")
    click.echo(f"wrote {Path(run_dir) / 'metrics.json'}")
    write_report(run_dir)


@main.command()
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--out", "path", type=click.Path(dir_okay=False), default=None,
              help="The page to write; default RUN_DIR/report.html.")
def report(run_dir, path):
    """Re-make RUN_DIR/report.html: the session in 3-D, one self-contained offline page."""
    write_report(run_dir, path)


main.add_command(bench)
