"""The shape estimate: PLY export and 3-D figures colored by uncertainty (paper Figs 11-16).

Faces and vertices are colored by the GPIS posterior standard deviation with the ``jet`` colormap
(low std blue, high red, as in the paper's figures); reconstructed meshes are colored by elevation.
Lengths are metres in the world frame (z up, table z = 0).
"""

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure  # no pyplot: importing or plotting keeps the backend
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from ..validation import check_points

#: Colormap of the uncertainty figures and of the PLY vertex colors: blue (low std) to red (high).
STD_CMAP = "jet"
#: Colormap of the elevation figures (paper Fig. 16).
ELEVATION_CMAP = "viridis"
#: Text drawn in place of an empty estimate.
EMPTY_TEXT = "no surface (the estimate has no zero crossing in the region)"
_EMPTY_LINES = "no surface\n(the estimate has no zero\ncrossing in the region)"
#: Training point styles by kind; any other kind (generated points) gets ``_OTHER_STYLE``.
_POINT_STYLES = {"contact": dict(c="red", s=9, edgecolors="k", linewidths=0.3, label="contacts"),
                 "arm": dict(c="blue", s=4, edgecolors="white", linewidths=0.2, label="arm"),
                 "above": dict(c="darkorange", s=2.5, marker="^", alpha=0.7, linewidths=0,
                               label="+d (y = +1)"),
                 "below": dict(c="green", s=2.5, marker="v", alpha=0.7, linewidths=0,
                               label="-d (y = -1)"),
                 "region": dict(c="0.6", s=1.0, marker="s", alpha=0.4, linewidths=0,
                                label="region walls"),
                 "free": dict(c="purple", s=1.5, marker="s", alpha=0.5, linewidths=0,
                              label="free space (y = +1)")}
_OTHER_STYLE = dict(c="0.45", s=1.5, alpha=0.5, linewidths=0)
#: Margin of a figure's box around the data, as a share of the data's largest extent.
VIEW_MARGIN = 0.15
_PLY_VERTEX = [("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("std", "<f8"),
               ("red", "u1"), ("green", "u1"), ("blue", "u1")]
_PLY_FACE = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4",
              "uint": "<u4", "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1",
              "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4",
              "float32": "<f4", "float64": "<f8"}


def _norm(std, vmin=0.0, vmax=None):
    """Color normalization from ``vmin`` to ``vmax`` (default: the largest std, or vmin + 1)."""
    vmin = float(vmin)
    if vmax is None:
        vmax = max((float(np.max(s)) for s in std if len(s)), default=vmin + 1.0)
    vmax = float(vmax)
    if not vmax > vmin:
        vmax = vmin + 1.0
    return Normalize(vmin, vmax, clip=True)


def std_colors(std, vmin=0.0, vmax=None):
    """RGB colors (uint8, shape (v, 3)) of standard deviations in :data:`STD_CMAP`.

    ``vmax`` defaults to the largest std; values outside ``[vmin, vmax]`` are clipped.
    """
    std = np.asarray(std, dtype=np.float64).reshape(-1)
    rgba = matplotlib.colormaps[STD_CMAP](_norm([std], vmin, vmax)(std))
    return np.round(np.asarray(rgba)[:, :3] * 255).astype(np.uint8).reshape(-1, 3)


def write_estimate_ply(isosurface, path, *, vmin=0.0, vmax=None):
    """Write the isosurface as a binary little-endian PLY with std and colors per vertex.

    Vertices carry ``double x, y, z, std`` (exact round trip) and ``uchar red, green, blue`` from
    :func:`std_colors`; faces are ``list uchar int vertex_indices``. An empty isosurface writes a
    valid PLY with 0 vertices and 0 faces, so a run never loses an output.

    Parameters
    ----------
    isosurface : Isosurface
    path : str or Path
        File to write.
    vmin, vmax : float
        Color scale of the std (``vmax`` defaults to the largest std).
    """
    vertices = check_points(isosurface.vertices, "isosurface.vertices")
    faces = np.asarray(isosurface.faces, dtype=np.int64).reshape(-1, 3)
    std = np.asarray(isosurface.std, dtype=np.float64).reshape(-1)
    if len(std) != len(vertices):
        raise ValueError(f"Expected one std per vertex ({len(vertices)}), got {len(std)}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"Expected face indices in [0, {len(vertices)}), got "
                         f"[{faces.min()}, {faces.max()}]")
    vert = np.empty(len(vertices), dtype=_PLY_VERTEX)
    for i, axis in enumerate("xyz"):
        vert[axis] = vertices[:, i]
    vert["std"] = std
    rgb = std_colors(std, vmin, vmax)
    for i, channel in enumerate(("red", "green", "blue")):
        vert[channel] = rgb[:, i]
    face = np.empty(len(faces), dtype=_PLY_FACE)
    face["n"] = 3
    face["v"] = faces
    names = {"<f8": "double", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0",
              "comment posecom GPIS shape estimate, std = posterior standard deviation",
              f"element vertex {len(vert)}"]
    header += [f"property {names[t]} {n}" for n, t in _PLY_VERTEX]
    header += [f"element face {len(face)}", "property list uchar int vertex_indices",
               "end_header"]
    with open(Path(path), "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(vert.tobytes())
        f.write(face.tobytes())


def read_estimate_ply(path):
    """Read a triangle PLY written by :func:`write_estimate_ply` (binary little-endian).

    Returns
    -------
    vertices : ndarray, shape (v, 3)
    faces : ndarray of int64, shape (f, 3)
    std : ndarray, shape (v,)
        The ``std`` vertex property (NaN when the file has none).
    """
    data = Path(path).read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError(f"Expected a PLY file, got {path}")
    body = data.index(b"\n", end) + 1
    elements, current = {}, None
    for line in data[:end].decode("ascii").splitlines():
        words = line.split()
        if words[:1] == ["format"] and words[1] != "binary_little_endian":
            raise ValueError(f"Expected format binary_little_endian, got {words[1]}")
        if words[:1] == ["element"]:
            current = words[1]
            elements[current] = [int(words[2]), []]
        elif words[:1] == ["property"]:
            elements[current][1].append(words[1:])
    n_vert, vprops = elements.get("vertex", [0, []])
    vdtype = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in vprops])
    vert = np.frombuffer(data, dtype=vdtype, count=n_vert, offset=body)
    n_face, fprops = elements.get("face", [0, [["list", "uchar", "int", "vertex_indices"]]])
    if len(fprops) != 1 or fprops[0][0] != "list":
        raise ValueError(f"Expected one list property per face, got {fprops}")
    fdtype = np.dtype([("n", _PLY_TYPES[fprops[0][1]]), ("v", _PLY_TYPES[fprops[0][2]], (3,))])
    face = np.frombuffer(data, dtype=fdtype, count=n_face, offset=body + vdtype.itemsize * n_vert)
    if np.any(face["n"] != 3):
        raise ValueError("Expected triangles only")
    vertices = np.stack([vert[a].astype(np.float64) for a in "xyz"], axis=1).reshape(-1, 3)
    std = vert["std"].astype(np.float64) if "std" in vdtype.names else np.full(n_vert, np.nan)
    return vertices, face["v"].astype(np.int64).reshape(-1, 3), std


def _direction(elev, azim):
    elev, azim = np.radians(elev), np.radians(azim)
    return np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])


def _shaded(vertices, faces, rgba, view, ambient=0.35):
    """Face colors dimmed by a two-sided light above and left of the camera of ``view``."""
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    # Light the side of each face that the camera sees, whatever the winding.
    normals *= np.where(normals @ _direction(*view) < 0, -1.0, 1.0)[:, None]
    light = _direction(view[0] + 35.0, view[1] - 40.0)
    intensity = ambient + (1.0 - ambient) * np.clip(normals @ light, 0.0, 1.0)
    out = np.array(rgba, dtype=np.float64)
    out[:, :3] *= intensity[:, None]
    return out


def _mesh(ax, vertices, faces, values, norm, cmap, view):
    """Add the mesh, faces colored by the mean vertex value, shaded for ``view``."""
    rgba = matplotlib.colormaps[cmap](norm(values[faces].mean(axis=1)))
    colors = _shaded(vertices, faces, rgba, view)
    ax.add_collection3d(Poly3DCollection(vertices[faces], facecolors=colors, edgecolors=colors,
                                         linewidths=0.15, zorder=1))


def _frame(ax, region, view, title=""):
    """Limits, equal aspect from the region, labels in metres, the table z = 0 outline."""
    region = np.asarray(region, dtype=np.float64)
    ax.computed_zorder = False
    ax.set_xlim(*region[0])
    ax.set_ylim(*region[1])
    ax.set_zlim(*region[2])
    ax.set_box_aspect(np.maximum(region[:, 1] - region[:, 0], 1e-9))
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.tick_params(labelsize=7)
    if title:
        ax.set_title(title, fontsize=10)
    if region[2, 0] <= 0.0 <= region[2, 1]:
        (x0, x1), (y0, y1) = region[0], region[1]
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], 0.0, color="0.4", lw=0.8, ls="--",
                zorder=0 if view[0] >= 0 else 3)


def _points(ax, points, kinds, view, center=None):
    """Overlay training points: contacts red, arm points blue, other (generated) small grey.

    Points are drawn over the mesh; those farther from the camera than ``center`` are faded.
    """
    points = check_points(points, "points")
    kinds = np.full(len(points), "point") if kinds is None else np.asarray(kinds).astype(str)
    if kinds.shape != (len(points),):
        raise ValueError(f"Expected one kind per point ({len(points)}), got {kinds.shape}")
    behind = np.zeros(len(points), dtype=bool)
    if center is not None:
        behind = (points - center) @ _direction(*view) < 0
    # Generated points first so contacts stay on top.
    for kind in sorted(set(kinds), key=lambda k: (k in _POINT_STYLES, k)):
        style = _POINT_STYLES.get(kind, dict(_OTHER_STYLE, label=kind))
        for back in (True, False):
            p = points[(kinds == kind) & (behind == back)]
            faded = dict(alpha=0.25 * style.get("alpha", 1.0), label=None) if back else {}
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], depthshade=False, zorder=2,
                       **dict(style, **faded))


def view_box(region, parts, kinds=None):
    """The box a figure shows: the data (``parts``, arrays of points) with a margin of
    :data:`VIEW_MARGIN` (at least 1 cm), inside the query region; the region without data.

    ``kinds`` (one array per part, or None) leaves out region points, which sit on the walls.
    """
    region = np.asarray(region, dtype=np.float64)
    kinds = [None] * len(parts) if kinds is None else kinds
    keep = [np.zeros((0, 3))]
    for part, kind in zip(parts, kinds, strict=True):
        if part is not None:
            part = np.asarray(part, dtype=np.float64).reshape(-1, 3)
            kind = None if kind is None else np.asarray(kind).astype(str).reshape(-1)
            if kind is not None and len(kind) == len(part):  # else _points says what is wrong
                part = part[kind != "region"]
            keep.append(part)
    X = np.concatenate(keep)
    if not len(X):
        return region
    lo, hi = X.min(axis=0), X.max(axis=0)
    pad = max(VIEW_MARGIN * float(np.max(hi - lo)), 0.01)
    lo, hi = np.maximum(lo - pad, region[:, 0]), np.minimum(hi + pad, region[:, 1])
    return np.stack([lo, np.maximum(hi, lo + 1e-3)], axis=1)


def _estimate_axes(ax, isosurface, norm, view, region, title="", points=None, kinds=None):
    """Draw one estimate panel (or the empty-surface note) with optional training points."""
    _frame(ax, region, view, title)
    if isosurface.empty:
        ax.text2D(0.5, 0.5, _EMPTY_LINES, transform=ax.transAxes,
                  ha="center", va="center", fontsize=8, color="0.3")
    else:
        _mesh(ax, np.asarray(isosurface.vertices, dtype=np.float64),
              np.asarray(isosurface.faces, dtype=np.int64),
              np.asarray(isosurface.std, dtype=np.float64), norm, STD_CMAP, view)
    if points is not None and len(points):
        center = None if isosurface.empty else np.mean(isosurface.vertices, axis=0)
        _points(ax, points, kinds, view, center)
        # Above the axes' box, not over its corner.
        ax.legend(loc="lower left", bbox_to_anchor=(-0.08, 0.93), fontsize=7, markerscale=1.5,
                  frameon=False, ncol=3, columnspacing=0.8, handletextpad=0.2)


def _save(fig, axes, norm, cmap, label, path, cax=None):
    sm = ScalarMappable(norm=norm, cmap=cmap)
    if cax is None:  # pad: the colour bar clear of the z axis label of the 3-D axes
        fig.colorbar(sm, ax=axes, label=label, shrink=0.7, pad=0.16)
    else:
        fig.colorbar(sm, cax=cax, label=label)
    fig.savefig(Path(path), dpi=130)


def plot_estimate(isosurface, path, *, title="", points=None, point_kinds=None, vmin=0.0,
                  vmax=None, views=((25, -60),), figsize=None):
    """Save a 3-D rendering of the estimate, faces colored by posterior std (blue low, red high).

    Parameters
    ----------
    isosurface : Isosurface
    path : str or Path
        PNG file to write.
    title : str
        Figure title.
    points : array-like, shape (m, 3), optional
        Training points to overlay.
    point_kinds : array-like of str, shape (m,), optional
        Kind per point: ``"contact"`` (red dots), ``"arm"`` (blue), ``"above"`` (orange),
        ``"below"`` (green), ``"region"`` (light grey), anything else small grey dots
        labelled by kind. The figure shows the box of the mesh and the points
        (:func:`view_box`), not the whole query region.
    vmin, vmax : float
        Color scale; pass a fixed ``vmax`` (e.g. the prior ``sigma_f``) to share it across figures.
        ``vmax`` defaults to the largest std.
    views : sequence of (elev, azim)
        One panel per view (degrees), side by side.
    figsize : (float, float), optional
        Defaults to 4.4 inches per view by 4.2.

    Notes
    -----
    An empty isosurface draws the axes and :data:`EMPTY_TEXT`; it never raises.
    """
    views = [tuple(v) for v in views]
    fig = Figure(figsize=figsize or (4.4 * len(views) + 0.9, 4.2))
    norm = _norm([np.asarray(isosurface.std, dtype=np.float64).reshape(-1)], vmin, vmax)
    axes = [fig.add_subplot(1, len(views), i + 1, projection="3d") for i in range(len(views))]
    box = view_box(isosurface.region, [isosurface.vertices, points],
                   [None, point_kinds if points is not None else None])
    for ax, view in zip(axes, views, strict=True):
        _estimate_axes(ax, isosurface, norm, view, box, points=points, kinds=point_kinds)
    if title:
        fig.suptitle(title)
    _save(fig, axes, norm, STD_CMAP, "posterior std", path)


def plot_estimate_series(isosurfaces, labels, path, *, vmin=0.0, vmax=None, view=(25, -60)):
    """Save one row of estimates (e.g. after 2, 4, 6 wraps, paper Fig. 11) on one color scale.

    Parameters
    ----------
    isosurfaces : sequence of Isosurface
    labels : sequence of str
        Panel titles, one per isosurface.
    path : str or Path
        PNG file to write.
    vmin, vmax : float
        Shared color scale; ``vmax`` defaults to the largest std over all estimates.
    view : (elev, azim)
        Camera of every panel (degrees).
    """
    isosurfaces, labels = list(isosurfaces), list(labels)
    if not isosurfaces or len(labels) != len(isosurfaces):
        raise ValueError(f"Expected one label per isosurface (at least one), got "
                         f"{len(labels)} labels for {len(isosurfaces)} isosurfaces")
    regions = np.stack([np.asarray(s.region, dtype=np.float64) for s in isosurfaces])
    region = np.stack([regions[:, :, 0].min(axis=0), regions[:, :, 1].max(axis=0)], axis=1)
    region = view_box(region, [s.vertices for s in isosurfaces])
    norm = _norm([np.asarray(s.std, dtype=np.float64).reshape(-1) for s in isosurfaces],
                 vmin, vmax)
    n = len(isosurfaces)
    fig = Figure(figsize=(4.0 * n + 0.9, 3.8))
    axes = [fig.add_subplot(1, n, i + 1, projection="3d") for i in range(n)]
    for ax, surface, label in zip(axes, isosurfaces, labels, strict=True):
        _estimate_axes(ax, surface, norm, view, region, title=label)
    fig.subplots_adjust(left=0.0, right=0.92, wspace=0.25)  # each z label clear of the next
    # The colour bar in its own strip beside the last panel: `ax=axes` would take its pad
    # from the whole row's width and leave a gap as wide as a panel.
    cax = fig.add_axes([0.945, 0.22, 0.01, 0.56])
    _save(fig, axes, norm, STD_CMAP, "posterior std", path, cax=cax)


def plot_elevation(vertices, faces, path, title="", *, view=(25, -60)):
    """Save a mesh colored by elevation z (paper Fig. 16), equal aspect from its bounds.

    Parameters
    ----------
    vertices : array-like, shape (v, 3)
    faces : array-like of int, shape (f, 3)
    path : str or Path
        PNG file to write.
    title : str
    view : (elev, azim)
        Camera (degrees). An empty mesh draws a note instead of raising.
    """
    vertices = check_points(vertices, "vertices")
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    fig = Figure(figsize=(5.3, 4.2))
    ax = fig.add_subplot(projection="3d")
    if len(vertices) and len(faces):
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        pad = 0.05 * max(float(np.max(hi - lo)), 1e-3)
        region = np.stack([lo - pad, hi + pad], axis=1)
        norm = Normalize(float(lo[2]), float(hi[2]) if hi[2] > lo[2] else float(lo[2]) + 1e-3)
        _frame(ax, region, view, title)
        _mesh(ax, vertices, faces, vertices[:, 2], norm, ELEVATION_CMAP, view)
    else:
        norm = Normalize(0.0, 1.0)
        _frame(ax, [[-0.1, 0.1], [-0.1, 0.1], [0.0, 0.2]], view, title)
        ax.text2D(0.5, 0.5, "empty mesh", transform=ax.transAxes, ha="center", color="0.3")
    _save(fig, [ax], norm, ELEVATION_CMAP, "elevation z (m)", path)
