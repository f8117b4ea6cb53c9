"""The command line's shared options and what they are turned into (``posecom.cli``)."""

import click

from ..errors import ConfigError, PosecomError


def load_scene_object(object_name, mesh, scale, fit_region, recentre, y_up):
    """The object a command works on: a built-in by name, or a mesh file with placement."""
    from ..scene.objects import DEFAULT_OBJECT, builtin_object, load_mesh

    if mesh is not None:
        if object_name is not None:
            raise PosecomError("give either --object or --mesh, not both")
        return load_mesh(mesh, scale=scale, fit_region=fit_region, recentre=recentre, y_up=y_up)
    placing = [flag for flag, on in (("--scale", scale != 1.0), ("--fit-region", fit_region),
                                     ("--keep-position", not recentre), ("--y-up", y_up)) if on]
    if placing:
        raise PosecomError(f"{', '.join(placing)}: options of a --mesh; a built-in object stands "
                           f"as it is (to change one: posecom objects --export NAME FILE, then "
                           f"--mesh FILE)")
    return builtin_object(object_name or DEFAULT_OBJECT)


def object_options(f):
    """The options that choose and place the object, shared by the commands."""
    f = click.option("--y-up", is_flag=True, help="The mesh is y-up: turn it z-up.")(f)
    f = click.option("--recentre/--keep-position", default=True, show_default=True,
                     help="Place a --mesh on the table beside the arm, 2 cm clear of the base "
                          "axis (docs/conventions.md), or keep the file's coordinates.")(f)
    f = click.option("--fit-region", is_flag=True,
                     help="Scale the mesh uniformly to the size of the paper's objects (to fit "
                          "its 10 x 10 x 8 cm box), whatever --region.")(f)
    f = click.option("--scale", type=float, default=1.0, show_default=True,
                     help="Multiply the mesh coordinates (e.g. 0.001 for millimetres).")(f)
    f = click.option("--mesh", type=click.Path(dir_okay=False),
                     help="A mesh file trimesh reads, in metres.")(f)
    f = click.option("--object", "object_name", metavar="NAME",
                     help="A built-in object (see `posecom objects`); default apple.")(f)
    return f


def turntable_options(f):
    """``posecom run``'s turntable: the angles (deg) and the axis (m), docs/estimation.md."""
    f = click.option("--turntable-axis", "turntable_axis", metavar="X,Y", default=None,
                     help="The turntable's vertical axis (m); default the centre of the "
                          "object's footprint (the object stands in its middle).")(f)
    return click.option("--turntable", "turntable_angles", metavar="DEG,DEG,...",
                        default=None,
                        help="The object on a turntable, turned between wraps to these angles "
                             "(deg, counter-clockwise from above): every plane at every angle "
                             "is a candidate (docs/estimation.md, 'Turntable').")(f)


def _training_set_options(f):
    """Options of T and of the GPIS model (part of :func:`session_options`)."""
    f = click.option("--region-points/--no-region-points", default=None,
                     help="y = +1 points on the region's walls (docs/estimation.md); default "
                          "on with the zero prior only.")(f)
    f = click.option("--gpis", type=click.Choice(["auto", "exact", "local", "sparse"]),
                     default="auto", show_default=True,
                     help="GPIS model: 'auto' fits T exactly up to 4,000 rows, with local "
                          "experts up to 20,000 and with inducing points above "
                          "(docs/scale.md).")(f)
    return click.option("--offset", type=float, default=None,
                        help="d of the generated points along the contact normal (m); "
                             "default 0.005.")(f)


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
    f = click.option("--directions", default=None, metavar="LIST",
                     help="Wrap directions of every plane, comma-separated among ccw, cw and "
                          "cw-low; default ccw,cw,cw-low (ccw,cw, the paper's, on the paper "
                          "region; docs/estimation.md).")(f)
    f = click.option("--method", type=click.Choice(["default", "paper"]), default="default",
                     show_default=True,
                     help="'paper': the paper's estimator (zero prior mean with region points, "
                          "its stopping rule, warm fits, nothing assumed of the table); "
                          "--prior, --stop and --final-fit override it (docs/estimation.md).")(f)
    f = click.option("--prior", default=None,
                     type=click.Choice(["sections", "hull", "sphere", "ellipsoid", "zero"]),
                     help="GPIS prior mean: the union of the convex hulls of the contacts of "
                          "3 adjacent wrapped planes (default), the convex hull of all "
                          "contacts, a sphere or an ellipsoid fitted to them, or the paper's "
                          "zero mean (docs/estimation.md).")(f)
    f = click.option("--stop", "stop_rule", type=click.Choice(["coverage", "paper"]),
                     default=None,
                     help="Stopping rule: 'coverage' (default) needs a closed estimate, a "
                          "measured u on every plane and an estimate the contacts support; "
                          "'paper' is the paper's (docs/estimation.md).")(f)
    f = click.option("--final-fit", type=click.Choice(["cold", "warm"]), default=None,
                     help="The final estimate: a fit on the final data alone ('cold', the "
                          "default: the same wraps give the same estimate in `run` and "
                          "`estimate`) or a session's last warm-started fit.")(f)
    f = _training_set_options(f)
    f = click.option("--grid-step", type=float, default=None,
                     help="Grid step of the isosurface (m); default 0.004.")(f)
    f = click.option("--threshold", type=float, default=0.15, show_default=True,
                     help="Uncertainty threshold (u / sigma_f, below 1): `run` stops when "
                          "every plane is below it; `estimate` says whether the estimate is "
                          "known.")(f)
    f = click.option("--seed", type=int, default=0, show_default=True,
                     help="Seeds the random choices of `run` (0..2^32-1): the initial "
                          "planes, the random strategy and the skin noise (`estimate` makes "
                          "none: it recommends the active strategy's plane).")(f)
    return _output_options(f)


def _output_options(f):
    """Options of what a session writes (part of :func:`session_options`)."""
    f = click.option("--overwrite", is_flag=True,
                     help="Replace the run the --out folder holds (only the files posecom "
                          "wrote: session.json, wraps.json, points.npz, estimate.ply, "
                          "figures/, iterations/...).")(f)
    f = click.option("--no-figures", is_flag=True,
                     help="Skip the PNGs of figures/ (drawn beside the session by a second "
                          "process); report.html is written either way.")(f)
    f = click.option("--save-iterations", is_flag=True,
                     help="Also write iterations/estimate_NN.ply after every fit (every wrap "
                          "of `run`, the one fit of `estimate`).")(f)
    return f


def settings(options, **extra):
    """SessionSettings from the session options (the rules live in posecom.session.explore)."""
    from ..session.explore import settings_from_options

    try:
        return settings_from_options(**options, **extra)
    except ValueError as err:
        raise ConfigError(str(err)) from None


def session_setup(spec, options, **extra):
    """(settings, candidate planes) of a session from its options."""
    from ..simulator.session import planes_for

    plane_count, directions = options.pop("plane_count"), options.pop("directions")
    s = settings(options, **extra)
    if directions is not None:
        directions = [d.strip() for d in directions.split(",")]
    return s, planes_for(spec, s.region, plane_count, directions)


_SESSION_KEYS = ("no_arm_points", "region", "plane_count", "directions", "method", "prior",
                 "stop_rule", "region_points", "offset", "grid_step", "threshold", "seed",
                 "final_fit", "gpis")


def pop_session_options(kwargs):
    return {k: kwargs.pop(k) for k in _SESSION_KEYS}
