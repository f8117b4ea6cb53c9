"""Resource guards: refuse work this machine cannot do, before it starts.

Every input that sets the size of the work is checked against this machine's memory and a
time budget, with the estimated memory and time and a fix in a one-line
:class:`~posecom.errors.ResourceError`:

- training points m (points in T): the exact GPIS holds about :data:`FIT_MATRICES` m x m
  float64 matrices (kernel, Cholesky factor, derivatives) and one fit costs about
  :data:`FIT_FIXED_SECONDS` + :data:`FIT_SECONDS_PER_M3` m^3 seconds; above
  :data:`posecom.session.settings.EXACT_MAX_ROWS` (the ``auto`` model) the local experts
  cost about :data:`LOCAL_BYTES_PER_ROW` bytes and :data:`LOCAL_SECONDS_PER_ROW` seconds a
  row, and above
  :data:`posecom.session.settings.LOCAL_MAX_ROWS` the sparse GPIS a fixed part (its inducing
  points, at most ``MAX_INDUCING``) and :data:`SPARSE_BYTES_PER_ROW` bytes and
  :data:`SPARSE_SECONDS_PER_ROW` seconds a row (docs/scale.md);
- grid points of the isosurface (region volume / grid step^3): the mean is predicted on every
  grid point, about :data:`GRID_SECONDS_PER_POINT_POINT` seconds per grid point per training
  point, and :data:`GRID_BYTES_PER_POINT` bytes each;
- region points (y = +1 on the region's walls, :func:`posecom.gpis.data.region_points`): they
  enter T, counted without making them;
- taxels per wrap (arm length / ``taxel_spacing``): a wrap touching with every taxel adds 3
  points per taxel, which must fit the training-point limit;
- candidate wraps (planes x directions): a session may wrap them all, each adding about
  :data:`POINTS_PER_WRAP` training points;
- faces of a mesh file (:func:`check_mesh_faces`): loading it, its distance tree and the inside
  tests of the robot base grow with them; refused above :data:`MAX_MESH_FACES`
  (``POSECOM_MAX_FACES``), counted from the file's header before it is parsed.

The constants were measured on the development machine (2 cores; docs/reliability.md); the
limits are the largest m whose fit stays within :func:`memory_limit` and :func:`time_budget`.
``POSECOM_TIME_BUDGET`` (seconds) raises or lowers the time budget.
"""

import math
import os
from pathlib import Path

import numpy as np

from .errors import ConfigError, ResourceError

#: Seconds per m^3 of one cold fit of the exact GPIS (4 restarts on a subsample, the
#: optimisation on 1200 rows, then one Cholesky of T): 2.9 s at m = 3879, 19-21 s at 10 985
#: (docs/scale.md), 5e-11 and 1.5e-11; twice the larger, for the slower machines of this class.
#: (The paper's method optimises on all rows, a Cholesky per step: slower, and not forecast.)
FIT_SECONDS_PER_M3 = 1e-10
#: ...plus a part that does not grow with m: the restarts and the optimisation on at most
#: 1,200 rows, the prior. A cold fit took 0.55, 0.92 and 1.2 s at m = 389, 872 and 1,608 on
#: 2026-12-25 (where m^3 alone forecast 0.01-0.4 s), 2.4 s at 3,985.
FIT_FIXED_SECONDS = 1.0
#: m x m float64 matrices alive at the peak of a fit: 0.61 GB peak at m = 3000, 0.31 GB at 1500.
FIT_MATRICES = 8
#: Seconds per (grid point x training point) of one isosurface: 14.6 s for 187,500 grid points
#: (the default workspace at 4 mm) with m = 3000, 5.0 s with m = 1500.
GRID_SECONDS_PER_POINT_POINT = 2.6e-8
#: Bytes and seconds per row of T of the local-expert GPIS, the worst measured
#: (``benchmarks/bench_scale.py``, docs/scale.md: peak 11 GB and a 59 s cold fit at m = 54 600
#: on a large object, 2.2 GB and 11 s at 21 600). Rows of T after thinning
#: (:func:`thinned_rows`).
LOCAL_BYTES_PER_ROW = 200e3
LOCAL_SECONDS_PER_ROW = 1.1e-3
#: The sparse GPIS (:class:`posecom.gpis.sparse.SparseGPIS`): a fixed part, its inducing points'
#: (at most ``MAX_INDUCING``: two M x M factors and the two matrices they are made of, 8 bytes
#: an entry, and their two Cholesky factorisations, about 5 s each at 6,000) and the
#: hyperparameter fit on a subsample, plus a part linear in the rows of T (T, the prior, the
#: grid sums' factors). Measured (``benchmarks/bench_scale.py``, docs/scale.md): peaks of
#: 0.9-1.6 GB and cold fits of 2.1-9.0 s from 21,601 to 109,110 rows (M = 1,894-2,877); these
#: constants forecast 1.8-2.2 GB and 12-21 s there.
SPARSE_BYTES_PER_ROW = 5e3
SPARSE_FIXED_BYTES = 0.5e9
SPARSE_SECONDS_PER_ROW = 1e-4
SPARSE_FIXED_SECONDS = 10.0
#: Seconds per grid point of the sparse GPIS's grid mean (the separable sum over at most
#: ``MAX_INDUCING`` points, and the hull prior, most of it): 9 s for the 1.67 M points of the
#: bench's 109,110 rows (2,877 inducing points, a hull of 2,490 facets), twice that here.
SPARSE_GRID_SECONDS_PER_POINT = 1.1e-5
#: Bytes per grid point: coordinates, mean, marching-cubes work arrays.
GRID_BYTES_PER_POINT = 100
#: Training points a wrap adds, for the forecast of a session (the apple on the default
#: workspace: 1454 points after 32 wraps, 45 per wrap; 65 for its first wrap).
POINTS_PER_WRAP = 60
#: Default time budget (s) of one fit or one isosurface.
TIME_BUDGET_S = 120.0
#: Share of the machine's available memory one run may take.
MEMORY_FRACTION = 0.5
#: Memory assumed where the machine does not tell (bytes).
FALLBACK_MEMORY = 8 * 2**30


def machine_memory():
    """Bytes of memory available now (``MemAvailable``), else physical memory, else 8 GiB."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return FALLBACK_MEMORY


def memory_limit():
    """Bytes one run may use: :data:`MEMORY_FRACTION` of :func:`machine_memory`."""
    return MEMORY_FRACTION * machine_memory()


def time_budget():
    """Seconds one fit or one isosurface may take: ``POSECOM_TIME_BUDGET`` or the default."""
    try:
        value = float(os.environ.get("POSECOM_TIME_BUDGET", TIME_BUDGET_S))
    except ValueError:
        value = TIME_BUDGET_S
    return value if math.isfinite(value) and value > 0 else TIME_BUDGET_S


def _model(m, model):
    """The GPIS model (``exact``, ``local`` or ``sparse``) of a fit on m rows under ``model``
    (``SessionSettings.gpis``)."""
    from .session.settings import chosen_model

    return chosen_model(model, m)


def _exact(m, model):
    """Whether a fit on m rows is the exact GPIS under ``model`` (``SessionSettings.gpis``)."""
    return _model(m, model) == "exact"


def _sparse_fixed_bytes():
    from .gpis.sparse import MAX_INDUCING

    return SPARSE_FIXED_BYTES + 4 * 8.0 * MAX_INDUCING ** 2


def fit_bytes(m, model="auto"):
    """Peak bytes of one GPIS fit on m training points (the exact, local or sparse model)."""
    name = _model(m, model)
    if name == "exact":
        return FIT_MATRICES * 8.0 * float(m) ** 2
    if name == "sparse":
        return _sparse_fixed_bytes() + SPARSE_BYTES_PER_ROW * float(m)
    return LOCAL_BYTES_PER_ROW * float(m)


def fit_seconds(m, model="auto"):
    """Seconds of one cold GPIS fit on m training points (this machine class)."""
    name = _model(m, model)
    if name == "exact":
        return FIT_FIXED_SECONDS + FIT_SECONDS_PER_M3 * float(m) ** 3
    if name == "sparse":
        return SPARSE_FIXED_SECONDS + SPARSE_SECONDS_PER_ROW * float(m)
    return LOCAL_SECONDS_PER_ROW * float(m)


def _limit(name):
    """The largest m whose fit by the model ``name`` fits the memory and the time budget."""
    memory, seconds = memory_limit(), time_budget()
    if name == "local":
        return int(min(memory / LOCAL_BYTES_PER_ROW, seconds / LOCAL_SECONDS_PER_ROW))
    if name == "sparse":
        return int(max(0.0, min((memory - _sparse_fixed_bytes()) / SPARSE_BYTES_PER_ROW,
                                (seconds - SPARSE_FIXED_SECONDS) / SPARSE_SECONDS_PER_ROW)))
    by_memory = math.sqrt(memory / (FIT_MATRICES * 8.0))
    by_time = (max(0.0, seconds - FIT_FIXED_SECONDS) / FIT_SECONDS_PER_M3) ** (1.0 / 3.0)
    return int(min(by_memory, by_time))


def max_training_points(model="auto"):
    """The largest m such that a fit on any m' <= m fits :func:`memory_limit` and
    :func:`time_budget` (under ``auto``, by the model each m' is given)."""
    if model != "auto":
        return _limit(model)
    from .session.settings import EXACT_MAX_ROWS, LOCAL_MAX_ROWS

    for name, top in (("exact", EXACT_MAX_ROWS), ("local", LOCAL_MAX_ROWS)):
        limit = _limit(name)
        if limit < top:
            return max(limit, EXACT_MAX_ROWS) if name == "local" else limit
    return max(_limit("sparse"), LOCAL_MAX_ROWS)


def human_bytes(n):
    """``0.75 GB``, ``1.5 TB``: bytes in decimal units, two significant digits."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size or unit == "MB":
            v = n / size
            return f"{v:,.0f} {unit}" if v >= 10 else f"{v:.2g} {unit}"
    return f"{n:.0f} B"


def human_seconds(s):
    """``3 s``, ``4 min``, ``2.5 h``, ``40 days``."""
    if s < 90:
        return f"{max(s, 0.1):.2g} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.2g} h" if s < 2 * 86400 else f"{s / 86400:,.0f} days"


def _limits_text(per="fit"):
    return (f"this machine allows {human_bytes(memory_limit())} and {human_seconds(time_budget())}"
            f" per {per}")


def check_training_points(m, fix, what="training points", model="auto"):
    """Refuse a training set of m points whose fit exceeds the memory or the time budget.

    Parameters
    ----------
    m : int
        Points in T.
    fix : str
        What the user can do (said after the estimate).
    what : str
        What the m points are (said after the number).
    model : str
        The session's GPIS model (``SessionSettings.gpis``).
    """
    limit = max_training_points(_model(m, model))  # m's own model (under auto, by its size)
    if m <= limit:
        return
    name = {"exact": "exact GPIS", "local": "local-expert GPIS",
            "sparse": "sparse GPIS"}[_model(m, model)]
    raise ResourceError(f"{m:,} {what}: the {name} needs "
                        f"{human_bytes(fit_bytes(m, model))} and about "
                        f"{human_seconds(fit_seconds(m, model))} per fit ({_limits_text()}: "
                        f"{limit:,} points at most); {fix}")


def grid_count(region, step):
    """Grid points of the isosurface over ``region`` (3, 2) at ``step`` (m), without making
    them (:func:`posecom.gpis.surface.grid_points`' rule: ceil(extent / step) + 1 per axis)."""
    extent = np.ptp(np.asarray(region, float), axis=1)
    return int(np.prod(np.ceil(extent / float(step) - 1e-9) + 1))


#: A region side (m) beyond any tabletop arm's (reach 0.6 m): the grid refusal asks about units.
LARGEST_REGION_SIDE = 2.0


def check_grid(region, step, m, model="auto"):
    """Refuse an isosurface grid that exceeds the memory, or the time budget with m points."""
    from .gpis.local import MAX_EXPERT_ROWS

    n = grid_count(region, step)
    name = _model(m, model)
    m = m if name == "exact" else min(m, 2 * MAX_EXPERT_ROWS)  # a grid point meets one expert
    per_point = GRID_SECONDS_PER_POINT_POINT * max(m, 1)
    if name == "sparse":  # a separable sum over the inducing points, and the prior
        per_point = SPARSE_GRID_SECONDS_PER_POINT
    need, seconds = GRID_BYTES_PER_POINT * float(n), per_point * n
    if need <= memory_limit() and seconds <= time_budget():
        return
    sides = np.ptp(np.asarray(region, float), axis=1)
    volume = float(np.prod(sides))
    n_max = min(memory_limit() / GRID_BYTES_PER_POINT, time_budget() / per_point)
    step_min = (volume / max(n_max, 1.0)) ** (1.0 / 3.0)
    units = (f"; a region {sides.max():.3g} m wide is no tabletop: wrong units? posecom reads "
             f"metres" if sides.max() > LARGEST_REGION_SIDE else "")
    raise ResourceError(f"{n:,} grid points (region {volume:.3g} m^3 at a {step * 1e3:g} mm "
                        f"step): the isosurface needs {human_bytes(need)} and about "
                        f"{human_seconds(seconds)} with {m:,} training points "
                        f"({_limits_text('isosurface')}); use --grid-step "
                        f"{_round_up(step_min)} or more, or a smaller --region{units}")


def _round_up(x):
    """x rounded up to two significant digits (a step that passes the check)."""
    digits = 1 - int(math.floor(math.log10(x)))
    return f"{math.ceil(x * 10 ** digits) / 10 ** digits:g}"


def region_point_count(region, spacing):
    """Region points of :func:`posecom.gpis.data.region_points` (walls and ceiling), counted."""
    n = np.ceil(np.ptp(np.asarray(region, float), axis=1) / spacing - 1e-9).astype(int) + 1
    inner = max(n[0] - 2, 0) * max(n[1] - 2, 0) * max(n[2] - 1, 0)
    return int(np.prod(n) - inner)


def check_taxels(spec):
    """Refuse a taxel spacing that would let one wrap exceed the training-point limit."""
    taxels = int(spec.reach / spec.taxel_spacing)
    limit = max_training_points() // 3
    if taxels <= limit:
        return
    raise ResourceError(f"taxel_spacing {spec.taxel_spacing:g} m gives {taxels:,} taxels on the "
                        f"{spec.reach:g} m arm: one wrap touching with all of them adds "
                        f"{3 * taxels:,} training points, {human_bytes(fit_bytes(3 * taxels))} "
                        f"and about {human_seconds(fit_seconds(3 * taxels))} per fit "
                        f"({_limits_text()}); use taxel_spacing >= "
                        f"{_round_up(spec.reach / limit)} m")


def training_points(observations, use_arm_points=True, region_points=0):
    """Points in T of some wraps: 3 per contact, the arm points of complete wraps, the region's.

    Parameters
    ----------
    observations : sequence of WrapObservation
    use_arm_points : bool
    region_points : int
        Region points in T (:func:`region_point_count`), 0 without them.
    """
    m = region_points
    for obs in observations:
        m += 3 * len(obs.contact_points)
        m += len(obs.arm_points) if (use_arm_points and obs.complete) else 0
    return m


def settings_region_points(settings):
    """Region points a session's settings put in T."""
    from .gpis.data import REGION_POINT_SPACING

    return region_point_count(settings.region, REGION_POINT_SPACING) \
        if settings.region_points else 0


def check_session(spec, settings, n_candidates):
    """Before a simulated session: taxels, region points, the forecast T and the grid.

    Parameters
    ----------
    spec : RobotSpec
    settings : SessionSettings
    n_candidates : int
        Candidate wraps of the session.
    """
    check_taxels(spec)
    region = settings_region_points(settings)
    check_training_points(region, "use a smaller --region, or --no-region-points",
                          what="region points (y = +1 on the region's walls, every 2 cm)")
    wraps = n_candidates if settings.max_wraps is None else min(settings.max_wraps, n_candidates)
    m = region + POINTS_PER_WRAP * wraps
    k = max((max_training_points() - region) // POINTS_PER_WRAP, settings.n_initial)
    check_training_points(m, f"bound the session with --max-wraps {k}, or use fewer --planes",
                          what=f"training points forecast ({wraps} wraps x {POINTS_PER_WRAP} "
                               f"points + {region} region points)", model=settings.gpis)
    check_grid(settings.region, settings.grid_step, m, settings.gpis)


def thinned_rows(observations, settings):
    """Rows of the T the GPIS will fit: built (thinned, seconds even for 10^5 contacts) where
    the settings thin it, else the raw count of :func:`training_points`."""
    raw = training_points(observations, settings.use_arm_points,
                          settings_region_points(settings))
    if settings.thin is None:
        return raw
    from .errors import DataError
    from .session.explore import session_training_set

    try:
        return len(session_training_set(observations, settings))
    except DataError:  # no contact: said by the estimate itself, in its run folder
        return raw


def check_recorded(observations, settings):
    """Before estimating from recorded wraps: their T (thinned) and the isosurface grid."""
    m = thinned_rows(observations, settings)
    check_training_points(m, "thin the recorded contacts (e.g. keep every 2nd) or estimate "
                             "from fewer wraps", model=settings.gpis)
    check_grid(settings.region, settings.grid_step, m, settings.gpis)
    return m


#: Bytes of reading one recorded contact (the JSON objects, then the arrays): the guard before
#: thinning, which bounds T by the object's surface, not by the contact count.
READ_BYTES_PER_CONTACT = 2000


def check_contact_count(n_contacts):
    """Refuse, before reading them further, recorded contacts too many to read in memory."""
    need = READ_BYTES_PER_CONTACT * float(n_contacts)
    if need <= memory_limit():
        return
    raise ResourceError(f"{n_contacts:,} contacts: reading them needs about "
                        f"{human_bytes(need)} ({_limits_text('estimate')}); thin the recorded "
                        f"contacts (e.g. keep every 2nd) or estimate from fewer wraps")


#: Most faces of a mesh file (``POSECOM_MAX_FACES`` changes it). Measured on the development
#: machine, an icosphere in binary PLY, ``posecom wrap --plane 2 --direction ccw --no-figures``
#: to its first wrap: 0.33 M faces 7 s and 0.38 GB, 1.3 M 28 s and 1.2 GB, 5.2 M 144 s and
#: 4.1 GB (the mesh's cleaning, its distance tree and two winding numbers of the base; the wrap
#: itself stays 0.1-0.2 s). The built-in objects and the test set have at most 10,112 faces.
MAX_MESH_FACES = 1_000_000
#: Seconds and bytes per face before the first wrap (the 5.2 M-face measurement above).
MESH_SECONDS_PER_FACE = 27e-6
MESH_BYTES_PER_FACE = 800
#: What marks a face in the text formats counted by scanning (OBJ lines, ASCII STL facets).
_FACE_MARKS = {".obj": b"\nf ", ".stl": b"endfacet"}


def max_mesh_faces():
    """Faces a mesh file may have: ``POSECOM_MAX_FACES`` or :data:`MAX_MESH_FACES`."""
    value = os.environ.get("POSECOM_MAX_FACES", "").strip()
    if not value:
        return MAX_MESH_FACES
    if not value.isdigit() or int(value) < 1:
        raise ConfigError(f"POSECOM_MAX_FACES must be a whole number of faces >= 1, got "
                          f"{value!r}; fix it or unset it (default {MAX_MESH_FACES:,})")
    return int(value)


def _count_marks(path, mark, chunk=1 << 24):
    """Occurrences of ``mark`` in the file, a line start before the first byte (chunked)."""
    count, tail = 0, b"\n"
    with open(path, "rb") as f:
        while block := f.read(chunk):
            block = tail + block  # a mark across the chunks' boundary is counted once
            count += block.count(mark)
            tail = block[-(len(mark) - 1):]
    return count


def _header_faces(head, suffix):
    """The face count a PLY or OFF header declares, or None."""
    text = head.decode("ascii", "replace").splitlines()
    if suffix == ".ply":
        for line in text:
            words = line.split()
            if words[:2] == ["element", "face"] and len(words) == 3 and words[2].isdigit():
                return int(words[2])
            if words[:1] == ["end_header"]:
                return None
        return None
    words = " ".join(line.split("#")[0] for line in text).split()
    if words and words[0].endswith("OFF") and len(words) >= 3 and words[2].isdigit():
        return int(words[2])  # OFF, then the vertex, face and edge counts
    return None


def file_face_count(path):
    """Faces a mesh file declares, known without parsing it; None for other formats.

    PLY and OFF: the header's count; binary STL: the triangle count at byte 80 (when the
    file's size agrees); OBJ and ASCII STL: their face lines, counted by a scan (0.4 s for a
    225 MB OBJ, which trimesh takes 15 s to load). A polygon counts once, so the faces after
    loading are checked as well.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".ply", ".off", ".stl", ".obj"):
        return None
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    if suffix == ".stl" and len(head) >= 84:
        n = int(np.frombuffer(head[80:84], "<u4")[0])
        if path.stat().st_size == 84 + 50 * n:
            return n
    if suffix in _FACE_MARKS:
        return _count_marks(path, _FACE_MARKS[suffix])
    return _header_faces(head, suffix)


def check_mesh_faces(n_faces, path):
    """Refuse a mesh file of more than :func:`max_mesh_faces` faces, before the work on it."""
    limit = max_mesh_faces()
    if n_faces <= limit:
        return
    raise ResourceError(f"mesh file {path} has {n_faces:,} faces, above the limit of "
                        f"{limit:,} (about {human_seconds(MESH_SECONDS_PER_FACE * n_faces)} and "
                        f"{human_bytes(MESH_BYTES_PER_FACE * n_faces)} of work before the first "
                        f"wrap); decimate it to {limit:,} faces or fewer (trimesh's "
                        f"simplify_quadric_decimation, MeshLab or Blender), or raise the limit "
                        f"with POSECOM_MAX_FACES={n_faces}")
