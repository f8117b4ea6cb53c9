"""Figures: a wrap's snapshots over the object's cross-section (like the paper's Fig. 10)."""

import matplotlib
import numpy as np
from matplotlib.figure import Figure  # no pyplot: importing or plotting keeps the backend

from ..robot.kinematics import backbone


def cross_section(mesh, plane):
    """In-plane polylines (list of (k, 2) arrays) of the mesh cut by the wrapping plane."""
    section = mesh.section(plane_origin=plane.origin, plane_normal=plane.normal)
    if section is None:
        return []
    return [plane.to_plane(section.vertices[e.points]) for e in section.entities]


def plot_wrap(result, mesh, spec, path, snapshots=6):
    """Save the wrap from its initial to its final configuration, contacts marked.

    Parameters
    ----------
    result : WrapResult
    mesh : trimesh.Trimesh
        The object in the world frame.
    spec : RobotSpec
    path : str or Path
        PNG file to write.
    snapshots : int
        Configurations drawn, evenly spaced along the trajectory (initial and final included).
    """
    draw_wrap(wrap_drawing(result, mesh, spec, snapshots), path)


def wrap_drawing(result, mesh, spec, snapshots=6):
    """What :func:`draw_wrap` draws, in the wrapping plane's (u, w) coordinates (m).

    Parameters
    ----------
    result : WrapResult
    mesh : trimesh.Trimesh
        The object in the world frame (its cross-section is drawn).
    spec : RobotSpec
    snapshots : int
        Configurations drawn, evenly spaced along the trajectory (initial and final included).

    Returns
    -------
    dict
        ``sections`` (list of (k, 2) arrays), ``arms`` (list of (300, 2) backbones, initial
        first), ``ends`` ((n, 2) section ends of the final configuration), ``contacts``
        ((c, 2)) and ``title``: small, cheap to send to a renderer process (no mesh, no
        robot).
    """
    plane = result.plane
    traj = result.trajectory
    picks = np.unique(np.linspace(0, len(traj) - 1, min(snapshots, len(traj))).astype(int))
    arms = []
    for i in picks:
        sigma = np.linspace(0, traj[i][:, 0].sum(), 300)
        arms.append(plane.to_plane(backbone(traj[i], sigma, plane.base)[0]))
    ends = plane.to_plane(backbone(result.final_config, np.cumsum(result.final_config[:, 0]),
                                   plane.base)[0])
    contacts = (plane.to_plane(result.contacts.point) if len(result.contacts)
                else np.zeros((0, 2)))
    title = (f"plane {plane.index} ({np.degrees(plane.tilt):.0f} deg) {plane.direction}: "
             f"{result.status}, {len(result.contacts)} contacts")
    return {"sections": cross_section(mesh, plane), "arms": arms, "ends": ends,
            "contacts": contacts, "title": title}


def draw_wrap(drawing, path):
    """Save a :func:`wrap_drawing` as a PNG.

    The object's section grey, the arm's configurations from dark (initial) to light (final,
    thick), the final configuration's section ends black, the contacts red.

    Parameters
    ----------
    drawing : dict
        As :func:`wrap_drawing` returns.
    path : str or Path
        PNG file to write.
    """
    fig = Figure(figsize=(4.6, 4.2))
    ax = fig.subplots()
    for line in drawing["sections"]:
        ax.fill(line[:, 0], line[:, 1], color="0.85", zorder=0)
        ax.plot(line[:, 0], line[:, 1], color="0.3", lw=1, zorder=1)
    cmap = matplotlib.colormaps["viridis"]
    arms = drawing["arms"]
    for rank, uw in enumerate(arms):
        final = rank == len(arms) - 1
        ax.plot(uw[:, 0], uw[:, 1], color=cmap(rank / max(len(arms) - 1, 1)),
                lw=2.5 if final else 1.0, alpha=1.0 if final else 0.7, zorder=2,
                label="final" if final else ("initial" if rank == 0 else None))
    ends = drawing["ends"]
    ax.plot(ends[:, 0], ends[:, 1], "o", color="k", ms=3, zorder=3, label="section ends (final)")
    if len(drawing["contacts"]):
        c = drawing["contacts"]
        ax.plot(c[:, 0], c[:, 1], ".", color="crimson", ms=5, zorder=4, label="contacts")
    ax.axhline(0.0, color="0.5", lw=0.8, ls="--")
    ax.set_aspect("equal")
    ax.set_xlabel("u along the base axis (m)")
    ax.set_ylabel("w in the plane (m)")
    ax.set_title(drawing["title"], fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
