"""report.html in a real browser: headless Chromium draws the mesh, the slider changes it.

Needs Debian's ``chromium`` (``.ci/run`` installs it). Outside CI the test skips when it is
missing; under ``CI=true`` it fails instead, so a CI without a browser cannot pass quietly.
"""

import os
import shutil
import subprocess

import numpy as np
import pytest

#: The 3-D view's box in a 1280 x 800 window (page.html: header 64 px, #scene 780 x 640).
SCENE = (slice(64, 704), slice(0, 780))
#: Every layer of the 3-D view, to hide them all.
ALL_LAYERS = "estimate,truth,contact,arm,above,below,region,plane"
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--no-first-run", "--hide-scrollbars",
         "--window-size=1280,800", "--virtual-time-budget=10000"]


@pytest.fixture()
def browser():
    """The Chromium executable; skip (or, under CI=true, fail) without one."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed, and CI must run the browser test "
                        "(.ci/run installs Debian's chromium)")
        pytest.skip("chromium not installed (apt-get install chromium); the report's browser "
                    "test runs in CI")
    return exe


def screenshot(browser, page, fragment, tmp_path):
    """The page at ``#fragment`` as an (h, w, 3) float array in [0, 1]."""
    from matplotlib.image import imread

    out = tmp_path / f"shot_{abs(hash(fragment))}.png"
    subprocess.run([browser, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                    f"--screenshot={out}", f"{page.as_uri()}#{fragment}"],
                   check=True, capture_output=True, timeout=120)
    return imread(out)[..., :3]


def changed(a, b, box=SCENE):
    """Pixels of the box that differ between two screenshots."""
    return int(np.count_nonzero(np.abs(a[box] - b[box]).max(axis=2) > 0.1))


def test_report_draws_the_mesh_and_follows_the_slider(browser, report_run, tmp_path):
    page = report_run / "report.html"

    def shot(fragment):
        return screenshot(browser, page, fragment, tmp_path)

    last, first = shot("iteration=5"), shot("iteration=1")
    empty = shot(f"iteration=5&hide={ALL_LAYERS}")
    mesh_only = shot("iteration=5&hide=truth,contact,arm,above,below,plane")
    # The estimate alone is drawn: saturated colours of the std scale in the plot (left of
    # the colour bar, below the legend), where the scene without layers has none.
    def saturated(shot):
        plot = shot[240:704, 0:660]
        return int(np.count_nonzero(plot.max(axis=2) - plot.min(axis=2) > 0.3))

    assert saturated(mesh_only) > 5000
    assert saturated(empty) == 0
    assert changed(mesh_only, empty) > 5000
    # Nothing changes outside the scene and the controls when the layers go.
    assert changed(last, empty, (slice(120, 700), slice(800, 1280))) == 0
    # The slider's iteration changes the picture: another estimate, plane and arm.
    assert changed(first, last) > 2000
