"""Command-line interface: ``posecom objects`` and ``posecom wrap``."""

import math
import sys
from pathlib import Path

import click
import numpy as np

from .errors import ConfigError, MissingDependencyError, PosecomError

_TABLE = "{:>5} {:>5} {:>9} {:<8} {:>8} {:>5} {:>5} {:>8}"


def _fail(message, code=2):
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


class _Group(click.Group):
    """Turns the user-facing errors into one line and a non-zero exit, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except MissingDependencyError as err:
            _fail(str(err), 3)
        except PosecomError as err:
            _fail(str(err))
        except OSError as err:
            _fail(f"{err.strerror or err}: {err.filename or ''}".rstrip(": "))


@click.group(cls=_Group)
@click.version_option(package_name="posecom")
def main():
    """Shape estimation by touch-based continuum manipulation (POSE-CoM). SI units throughout."""


@main.command()
@click.option("--export", "export", nargs=2, metavar="NAME FILE",
              help="Write the placed (world-frame) mesh of object NAME to FILE (.stl/.obj/.ply).")
def objects(export):
    """List the built-in objects with their sizes, or export one."""
    from .scene.objects import builtin_object, export_object, list_objects

    if export:
        name, path = export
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


def load_scene_object(object_name, mesh, scale, fit_region, recentre, y_up):
    """The object a command works on: a built-in by name, or a mesh file with placement."""
    from .scene.objects import DEFAULT_OBJECT, builtin_object, load_mesh

    if mesh is not None:
        if object_name is not None:
            raise PosecomError("give either --object or --mesh, not both")
        return load_mesh(mesh, scale=scale, fit_region=fit_region, recentre=recentre, y_up=y_up)
    return builtin_object(object_name or DEFAULT_OBJECT)


def object_options(f):
    """The options that choose and place the object, shared by the commands."""
    f = click.option("--y-up", is_flag=True, help="The mesh is y-up: turn it z-up.")(f)
    f = click.option("--recentre/--keep-position", default=True, show_default=True,
                     help="Place a --mesh on the table beside the arm, 2 cm clear of the base "
                          "axis (docs/conventions.md), or keep the file's coordinates.")(f)
    f = click.option("--fit-region", is_flag=True,
                     help="Scale the mesh uniformly to fit the paper's 10 x 10 x 8 cm box.")(f)
    f = click.option("--scale", type=float, default=1.0, show_default=True,
                     help="Multiply the mesh coordinates (e.g. 0.001 for millimetres).")(f)
    f = click.option("--mesh", type=click.Path(dir_okay=False),
                     help="A mesh file trimesh reads, in metres.")(f)
    f = click.option("--object", "object_name", metavar="NAME",
                     help="A built-in object (see `posecom objects`); default apple.")(f)
    return f


@main.command()
@object_options
@click.option("--config", default="default", show_default=True,
              help="Robot preset (default, paper) or a TOML file.")
@click.option("--all", "all_wraps", is_flag=True, help="Run every wrap of the plane set.")
@click.option("--plane", "plane_index", type=int, help="Index of the plane to wrap on.")
@click.option("--direction", type=click.Choice(["ccw", "cw"]), help="Only this direction.")
@click.option("--planes", "plane_count", type=int, default=6, show_default=True,
              help="Number of wrapping planes (tilts); each is wrapped cw and ccw.")
@click.option("--tilt-min", type=float, default=10.0, show_default=True,
              help="Smallest tilt from the table (degrees).")
@click.option("--tilt-max", type=float, default=50.0, show_default=True,
              help="Largest tilt from the table (degrees).")
@click.option("--out", type=click.Path(file_okay=False), default="out", show_default=True,
              help="Folder for wraps.json and the wrap pictures.")
@click.option("--no-figures", is_flag=True, help="Skip the pictures (faster).")
def wrap(object_name, mesh, scale, fit_region, recentre, y_up, config, all_wraps, plane_index,
         direction, plane_count, tilt_min, tilt_max, out, no_figures):
    """Wrap the arm around an object by touch on one or every wrapping plane.

    Prints one row per wrap and writes OUT/wraps.json (rewritten after every wrap, so an
    interrupted run keeps what it did) and OUT/wrap_<plane>_<direction>.png.
    """
    from .io import wraps_document, write_json
    from .robot.spec import load_spec
    from .scene.objects import check_placement
    from .wrapping.planes import wrapping_planes
    from .wrapping.planner import plan_wrap

    spec = load_spec(config)
    obj = load_scene_object(object_name, mesh, scale, fit_region, recentre, y_up)
    check_placement(obj, spec.base[:3, 3], reach=spec.reach, clearance=2 * spec.radius)
    planes = wrapping_planes(spec, plane_count, (math.radians(tilt_min), math.radians(tilt_max)))
    if plane_index is not None:
        if not 0 <= plane_index < plane_count:
            raise PosecomError(f"--plane must be in 0..{plane_count - 1}, got {plane_index}")
        planes = [p for p in planes if p.index == plane_index]
    elif not all_wraps and direction is None:
        raise PosecomError("choose the wraps: --all, or --plane I (and --direction ccw|cw)")
    if direction is not None:
        planes = [p for p in planes if p.direction == direction]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    click.echo(f"object {obj.name} ({obj.source}), robot {spec.name}: {spec.n_sections} sections,"
               f" kappa <= {spec.kappa_max:g} 1/m; {len(planes)} wraps -> {out}/")
    click.echo(_TABLE.format("plane", "dir", "tilt(deg)", "status", "contacts", "arm", "steps",
                             "time(ms)"))
    results = []
    for plane in planes:
        result = plan_wrap(obj.distance, spec, plane)
        results.append(result)
        click.echo(_TABLE.format(plane.index, plane.direction, f"{math.degrees(plane.tilt):.1f}",
                                 result.status, len(result.contacts), len(result.arm_points),
                                 result.enclosing_steps + result.advancing_steps,
                                 f"{result.time_ms:.1f}"))
        write_json(out / "wraps.json", wraps_document(spec, obj, results))
        if not no_figures:
            from .report.figures import plot_wrap

            plot_wrap(result, obj.mesh, spec, out / f"wrap_{plane.index}_{plane.direction}.png")
    done = sum(r.complete for r in results)
    times = [r.time_ms for r in results]
    click.echo(f"{done}/{len(results)} complete; median T_wrap {np.median(times):.1f} ms; "
               f"wrote {out / 'wraps.json'}")
    for r in results:
        if not r.complete:
            click.echo(f"  plane {r.plane.index} {r.plane.direction}: {r.reason}")


def session_options(f):
    """Options of the estimation side, shared by ``run`` and ``estimate``."""
    f = click.option("--no-arm-points", is_flag=True,
                     help="Contacts only (the paper's section 4.2 ablation).")(f)
    f = click.option("--region", default="workspace", show_default=True,
                     metavar="NAME|XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX",
                     help="Query region known to contain the object (m), its floor on the "
                          "table: 'workspace' (0.2 x 0.2 x 0.3 m beside the arm), 'paper' "
                          "(the paper's 0.1 x 0.1 x 0.08 m) or six numbers.")(f)
    f = click.option("--planes", "plane_count", type=int, default=None,
                     help="Number of wrapping planes (tilts); default from the region "
                          "(docs/conventions.md).")(f)
    f = click.option("--prior", type=click.Choice(["hull", "sphere", "ellipsoid", "zero"]),
                     default="hull", show_default=True,
                     help="GPIS prior mean: the convex hull of the contacts, a sphere or an "
                          "ellipsoid fitted to them, or the paper's zero mean "
                          "(docs/estimation.md).")(f)
    f = click.option("--stop", "stop_rule", type=click.Choice(["coverage", "paper"]),
                     default="coverage", show_default=True,
                     help="Stopping rule: 'coverage' needs a closed estimate and a measured "
                          "u on every plane; 'paper' is the paper's (docs/estimation.md).")(f)
    f = click.option("--final-fit", type=click.Choice(["cold", "warm"]), default="cold",
                     show_default=True,
                     help="The final estimate: a fit on the final data alone ('cold', what "
                          "`posecom estimate` reproduces) or the last warm-started fit.")(f)
    f = click.option("--region-points/--no-region-points", default=None,
                     help="y = +1 points on the region's walls (docs/estimation.md); default "
                          "on with the zero prior only.")(f)
    f = click.option("--offset", type=float, default=None,
                     help="d of the generated points along the contact normal (m); "
                          "default 0.005.")(f)
    f = click.option("--grid-step", type=float, default=None,
                     help="Grid step of the isosurface (m); default 0.004.")(f)
    f = click.option("--threshold", type=float, default=0.15, show_default=True,
                     help="Stop when the largest plane uncertainty is below it.")(f)
    f = click.option("--seed", type=int, default=0, show_default=True)(f)
    f = click.option("--no-figures", is_flag=True, help="Skip the pictures (faster).")(f)
    f = click.option("--save-iterations", is_flag=True,
                     help="Also write iterations/estimate_NN.ply after every wrap.")(f)
    return f


def _settings(options, **extra):
    """SessionSettings from the session options (the rules live in posecom.explore)."""
    from .explore import settings_from_options

    try:
        return settings_from_options(**options, **extra)
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _session_setup(spec, options, **extra):
    """(settings, candidate planes) of a session from its options."""
    from .simulate import planes_for

    plane_count = options.pop("plane_count")
    settings = _settings(options, **extra)
    return settings, planes_for(spec, settings.region, plane_count)


_SESSION_KEYS = ("no_arm_points", "region", "plane_count", "prior", "stop_rule",
                 "region_points", "offset", "grid_step", "threshold", "seed", "final_fit")


def _pop_session_options(kwargs):
    return {k: kwargs.pop(k) for k in _SESSION_KEYS}


@main.command()
@object_options
@click.option("--config", default="default", show_default=True,
              help="Robot preset (default, paper) or a TOML file.")
@click.option("--strategy", type=click.Choice(["active", "random", "sequential"]),
              default="active", show_default=True, help="How the next plane is chosen.")
@click.option("--initial", "n_initial", type=int, default=4, show_default=True,
              help="Random initial planes.")
@click.option("--max-wraps", type=int, default=None, help="Stop after this many wraps.")
@click.option("--skin-noise", nargs=2, type=float, default=(0.0, 0.0), show_default=True,
              metavar="POS NORMAL",
              help="Tactile skin noise: contact position std (m) and normal std (rad).")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Output folder; default runs/<object>.")
@session_options
def run(object_name, mesh, scale, fit_region, recentre, y_up, config, strategy, n_initial,
        max_wraps, skin_noise, out, no_figures, save_iterations, **options):
    """The POSE-CoM session on a simulated robot: wrap, estimate, choose the next plane.

    Writes session.json, points.npz and estimate.ply into OUT (after every wrap, so an error
    keeps what was done), figures/ and wraps.json.
    """
    import time

    from .progress import Progress
    from .robot.spec import load_spec
    from .session_io import SessionWriter, summary_line
    from .simulate import simulated_session

    spec = load_spec(config)
    obj = load_scene_object(object_name, mesh, scale, fit_region, recentre, y_up)
    if min(skin_noise) < 0:
        raise PosecomError(f"--skin-noise stds must be >= 0, got {skin_noise}")
    settings, planes = _session_setup(spec, _pop_session_options(options), strategy=strategy,
                                      n_initial=n_initial, max_wraps=max_wraps)
    _check_scene(obj, spec, settings.region, planes)
    out = Path(out or Path("runs") / obj.name)
    header = {"object": {"name": obj.name, "source": obj.source,
                         "transform": obj.transform.tolist()},
              "robot": spec.to_dict(), "settings": settings.to_dict(),
              "skin_noise": {"position_std": skin_noise[0], "normal_std": skin_noise[1]}}
    writer = SessionWriter(out, header, figures=not no_figures, save_iterations=save_iterations)
    bar = Progress("wraps", total=len(planes), echo=click.echo)

    def progress(record, session):
        bar.step(summary_line(record, len(session.candidates)))
        writer.iteration(record, session.training_set_, session.isosurfaces_[-1],
                         settings.n_initial, model=session.model_)

    click.echo(f"object {obj.name}, robot {spec.name}, strategy {strategy}, seed "
               f"{settings.seed}, prior {settings.prior}, stop {settings.stop}, "
               f"{len(planes)} candidate wraps -> {out}/")
    click.echo(f"{'wrap':>7} {'plane':>5} {'why':<10} {'status':<8} {'points':>5} "
               f"{'(by kind)':<31} {'max u':>6} {'fit s':>6}")
    start = time.perf_counter()
    try:
        with bar:
            session, _ = simulated_session(
                obj, spec, settings, planes=planes, on_iteration=progress,
                on_wrap=_wrap_saver(out, spec, obj, no_figures),
                observe=_skin(skin_noise, settings.seed))
    except PosecomError as err:
        writer.fail(str(err))
        raise
    _finish(writer, session.isosurfaces_[-1], session.stop_reason_, out)
    click.echo(f"stopped: {session.stop_reason_} after {len(session.iterations)} wraps, "
               f"{len(session.training_set_)} points, {time.perf_counter() - start:.1f} s")
    if session.stop_reason_ != "threshold" and session.continue_reason_:
        click.echo(f"warning: the estimate is not known to be complete: "
                   f"{session.continue_reason_}", err=True)
    _write_report(out)


def _check_scene(obj, spec, region, planes):
    """The simulator's checks of the scene: reach, base, region, the arm's initial poses."""
    from .scene.objects import check_placement
    from .simulate import check_object_in_region
    from .wrapping.clearance import check_initial_clearance

    check_placement(obj, spec.base[:3, 3], reach=spec.reach, clearance=2 * spec.radius)
    check_initial_clearance(obj, spec, planes)
    check_object_in_region(obj, region)


def _skin(skin_noise, seed):
    """The observe hook of a noisy tactile skin, or None."""
    if not any(skin_noise):
        return None
    from .noise import noise_rng, perturb_observation

    rng = noise_rng(seed)
    return lambda obs: perturb_observation(obs, skin_noise[0], skin_noise[1], rng)


def _wrap_saver(out, spec, obj, no_figures):
    """on_wrap hook: rewrite wraps.json after every wrap and draw the wrap."""
    from .io import wraps_document, write_json

    done = []

    def wrapped(result, index):
        done.append(result)
        write_json(out / "wraps.json", wraps_document(spec, obj, done))
        if not no_figures:
            from .report.figures import plot_wrap

            (out / "figures").mkdir(exist_ok=True)
            key = f"{result.plane.index}{result.plane.direction}"
            plot_wrap(result, obj.mesh, spec, out / "figures" / f"wrap_{index:02d}_{key}.png")

    return wrapped


def _finish(writer, isosurface, stop_reason, out):
    writer.finish(isosurface, stop_reason)
    if isosurface.empty:
        writer.fail("the region holds no surface: the estimate's mean has no zero crossing "
                    "near the contacts")
        raise PosecomError(f"the region holds no surface of the estimate (wrote {out}/); widen "
                           "the region or check the data")


@main.command()
@click.option("--data", required=True, type=click.Path(dir_okay=False),
              help="Recorded wraps (the wraps.json schema, docs/wraps-json.md).")
@click.option("--out", type=click.Path(file_okay=False), default="runs/estimate",
              show_default=True, help="Output folder.")
@session_options
def estimate(data, out, no_figures, save_iterations, **options):
    """Estimate the shape from recorded wraps (a real robot's or `posecom wrap`'s) and print the
    recommended next plane."""
    from .explore import estimate_recorded
    from .io import read_wraps
    from .robot.spec import get_preset, spec_from_dict
    from .session_io import SessionWriter
    from .simulate import candidate_planes

    document, observations = read_wraps(data)
    robot = document.get("robot")
    spec = spec_from_dict(robot, source=str(data)) if robot else get_preset("default")
    settings, planes = _session_setup(spec, _pop_session_options(options))
    header = {"object": document.get("object", {"name": "recorded", "source": str(data)}),
              "robot": spec.to_dict(), "settings": settings.to_dict(), "data": str(data)}
    writer = SessionWriter(out, header, figures=not no_figures, save_iterations=save_iterations)
    try:
        r = estimate_recorded(observations, candidate_planes(planes), settings)
    except PosecomError as err:
        writer.fail(str(err))
        raise
    if r.outside:
        click.echo(f"warning: {r.outside} recorded points lie outside the query region "
                   f"{settings.region} (kept as data; wrong units, or a wrong --region?)",
                   err=True)
    writer.iteration(r.record, r.assessment.training_set, r.assessment.isosurface, n_initial=0)
    _finish(writer, r.assessment.isosurface, r.stop, out)
    _write_report(out)
    a = r.assessment
    click.echo(f"{len(observations)} wraps, {len(a.training_set)} points "
               f"({a.training_set.counts()}); fit {a.fit_time_s:.2f} s; wrote {out}/")
    if r.next_plane is None:
        click.echo(f"no recommendation: {r.stop}")
    else:
        p = r.next_plane
        u = r.record.chosen["u"]
        click.echo(f"next plane: {p.key} (plane {p.index}, tilt {math.degrees(p.tilt):.1f} "
                   f"deg, {p.direction}), u = {'-' if u is None else f'{u:.3f}'} (wrap it "
                   f"next: {r.why_not_done})")
    if r.stop == "threshold":
        click.echo("the estimate is known: every plane is below the threshold")


@main.command()
@click.argument("run_dir", type=click.Path(file_okay=False))
def evaluate(run_dir):
    """Metrics of a finished run against its ground truth (writes RUN_DIR/metrics.json)."""
    from .evaluate import evaluate_directory

    r = evaluate_directory(run_dir)
    click.echo(f"{r['object']}: {r['wraps']} wraps")
    click.echo(f"  Chamfer {r['chamfer_mm']:.2f} mm, F-score @2/5/10 mm {r['f2']:.3f} / "
               f"{r['f5']:.3f} / {r['f10']:.3f}, IoU {r['iou']:.3f}")
    click.echo(f"  reachable part: Chamfer {r['reach_chamfer_mm']:.2f} mm, F-score @2/5/10 mm "
               f"{r['reach_f2']:.3f} / {r['reach_f5']:.3f} / {r['reach_f10']:.3f}")
    click.echo(f"  wrap-configuration distance (Table 2) {r['wrap_distance']:.3f}")
    click.echo(f"wrote {Path(run_dir) / 'metrics.json'}")
    _write_report(run_dir)


@main.command()
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--out", "path", type=click.Path(dir_okay=False), default=None,
              help="The page to write; default RUN_DIR/report.html.")
def report(run_dir, path):
    """Re-make RUN_DIR/report.html: the session in 3-D, one self-contained offline page."""
    _write_report(run_dir, path)


def _write_report(run_dir, path=None):
    """Write the run folder's report.html and say where (posecom.report.run_page)."""
    from .progress import Progress
    from .report.run_page import write_run_report

    with Progress("report", echo=click.echo) as bar:
        path, size = write_run_report(run_dir, path, step=bar.status)
    click.echo(f"wrote {path} ({size / 2**20:.1f} MB)")


@main.command()
@click.option("--objects", default="bottle,apple,sphere,bunny,pentagon,vase", show_default=True,
              help="Comma-separated built-in objects.")
@click.option("--seeds", type=int, default=5, show_default=True, help="Seeds 0..N-1 per run.")
@click.option("--strategies", default="active,random,sequential,probe", show_default=True,
              help="Comma-separated: active, random, sequential, probe.")
@click.option("--noise-object", default="sphere", show_default=True,
              help="Object of the skin-noise robustness curve ('' to skip).")
@click.option("--quick", is_flag=True, help="One seed, coarse grid, fewer samples (CI).")
@click.option("--jobs", type=int, default=2, show_default=True, help="Worker processes.")
@click.option("--from-runs", type=click.Path(dir_okay=False), default=None,
              help="Only rewrite the tables and plots from an earlier runs.json.")
@click.option("--set", "test_set", type=click.Choice(["paper", "generality"]), default="paper",
              show_default=True,
              help="'paper': the six objects on the paper's box (Tables 1-2, ablations); "
                   "'generality': 24 objects nobody tuned on, in the default workspace "
                   "(docs/results.md).")
@click.option("--out", type=click.Path(file_okay=False), default="results", show_default=True)
def bench(objects, seeds, strategies, noise_object, quick, jobs, from_runs, test_set, out):
    """Evaluate the method against ground truth: Tables 1 and 2, accuracy, ablations."""
    import time

    from .bench import load_scores, run_grid, write_reports
    from .robot.spec import get_preset
    from .scene.objects import BUILTIN_OBJECTS

    if test_set == "generality":
        _bench_generality(out, jobs)
        return

    if from_runs:
        write_reports(load_scores(from_runs), out, get_preset("default"))
        click.echo(f"wrote {out}/ from {from_runs}")
        return
    names = [o for o in objects.split(",") if o]
    bad = [o for o in names if o not in BUILTIN_OBJECTS]
    methods = [m for m in strategies.split(",") if m]
    wrong = [m for m in methods if m not in ("active", "random", "sequential", "probe")]
    if bad or wrong or not names or not methods:
        raise PosecomError(f"unknown object(s) {bad} or strategy(ies) {wrong}; objects: "
                           f"{', '.join(BUILTIN_OBJECTS)}; strategies: active, random, "
                           f"sequential, probe")
    seeds = 1 if quick else seeds
    start = time.perf_counter()
    scores = run_grid(names, methods, list(range(seeds)), get_preset("default"), quick=quick,
                      noise_object=noise_object or None, echo=click.echo, jobs=max(jobs, 1))
    write_reports(scores, out, get_preset("default"))
    click.echo(f"{len(scores)} runs in {time.perf_counter() - start:.1f} s; wrote {out}/")


def _bench_generality(out, jobs):
    """``posecom bench --set generality``: the test set's table (docs/results.md)."""
    import time

    from .generality import run_set, write_table
    from .scene.testset import generality_set

    names = generality_set()
    click.echo(f"{len(names)} objects of the generality set, default settings, {jobs} jobs")
    start = time.perf_counter()
    rows = run_set(names, jobs=max(jobs, 1), echo=click.echo)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = write_table(rows, out / "generality.md")
    click.echo(text.strip().splitlines()[-1])
    click.echo(f"{len(rows)} sessions in {time.perf_counter() - start:.0f} s; wrote "
               f"{out / 'generality.md'}")
