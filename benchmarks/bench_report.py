"""Viewer approaches for report.html, measured: file size, offline use, animation, load time.

    python benchmarks/bench_report.py RUN_DIR [--repeat 3]

Writes into RUN_DIR/viewers/: ``plotly.html`` (posecom's report: plotly.js inlined, page
script for the slider) and ``trimesh.html`` (trimesh's three.js viewer,
``trimesh.viewer.scene_to_html``, of the final estimate and the contacts: its template
bundles three.js), plus ``blank.html`` for the browser's own start-up time. Each page is
opened in headless Chromium (swiftshader WebGL) ``--repeat`` times; the table gives the
median wall time of the browser taking a screenshot, less the blank page's, and the page's
own "ready" time where it logs one (console ``posecom-report ready N ms``).
"""

import argparse
import re
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--no-first-run",
         "--hide-scrollbars", "--window-size=1280,800", "--enable-logging=stderr", "--v=0",
         "--virtual-time-budget=15000"]


def trimesh_page(run_dir, path):
    """trimesh's three.js viewer of the final estimate (std colours) and the contacts."""
    from posecom.report.estimate import read_estimate_ply, std_colors

    v, f, std = read_estimate_ply(run_dir / "estimate.ply")
    mesh = trimesh.Trimesh(v, f, process=False)
    mesh.visual.vertex_colors = np.c_[std_colors(std, 0.0, 1.0), np.full(len(v), 255)]
    with np.load(run_dir / "points.npz") as d:
        contacts = d["X"][d["kind"].astype(str) == "contact"]
    scene = trimesh.Scene([mesh, trimesh.PointCloud(contacts, colors=[255, 0, 0, 255])])
    from trimesh.viewer.notebook import scene_to_html

    path.write_text(scene_to_html(scene))


def offline(text):
    """No script, style or image fetched from elsewhere (attributes src= / href= on tags)."""
    return not re.search(r"<(script|link|img)[^>]+(src|href)=[\"']?(https?:)?//", text)


def load(page, repeat):
    """(median wall s, median page-ready ms or None) over ``repeat`` screenshots."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    walls, ready = [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as profile:
            start = time.perf_counter()
            out = subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}",
                                  f"--screenshot={profile}/shot.png", page.as_uri()],
                                 capture_output=True, text=True, timeout=180)
            walls.append(time.perf_counter() - start)
        found = re.search(r"posecom-\w+ ready (\d+) ms", out.stderr)
        if found:
            ready.append(int(found.group(1)))
    return statistics.median(walls), statistics.median(ready) if ready else None


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from posecom.report.run_page import write_run_report

    folder = args.run_dir / "viewers"
    folder.mkdir(exist_ok=True)
    pages = {"blank": folder / "blank.html", "plotly": folder / "plotly.html",
             "trimesh": folder / "trimesh.html"}
    pages["blank"].write_text("<!DOCTYPE html><title>blank</title><p>blank</p>")
    start = time.perf_counter()
    write_run_report(args.run_dir, pages["plotly"])
    made = {"plotly": time.perf_counter() - start}
    start = time.perf_counter()
    trimesh_page(args.run_dir, pages["trimesh"])
    made["trimesh"] = time.perf_counter() - start
    base, _ = load(pages["blank"], args.repeat)
    print(f"blank page: {base:.2f} s (browser start-up, subtracted below)")
    print("| viewer | size MB | offline | animation | written s | load s (wall - blank) "
          "| page ready ms |")
    print("|---|---|---|---|---|---|---|")
    for name in ("plotly", "trimesh"):
        text = pages[name].read_text()
        wall, ready = load(pages[name], args.repeat)
        print(f"| {name} | {pages[name].stat().st_size / 2**20:.2f} | "
              f"{'yes' if offline(text) else 'no'} | "
              f"{'slider + play (page script)' if name == 'plotly' else 'none (static scene)'} "
              f"| {made[name]:.2f} | {wall - base:.2f} | {ready if ready else '-'} |")


if __name__ == "__main__":
    main()
