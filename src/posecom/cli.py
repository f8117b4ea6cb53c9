"""Command-line interface: ``posecom objects`` and ``posecom wrap``."""

import math
import sys
from pathlib import Path

import click
import numpy as np

from .errors import MissingDependencyError, PosecomError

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
    f = click.option("--recentre", is_flag=True,
                     help="Put the footprint centre at (0.05, 0.05) m on the table.")(f)
    f = click.option("--fit-region", is_flag=True,
                     help="Scale the mesh uniformly to fit the query region.")(f)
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
