"""One self-contained HTML page: plotly.js inlined, the data as JSON, a page script.

Nothing is fetched when the page is viewed (no CDN, no server): plotly.js comes from the
installed ``plotly`` package (:func:`plotly_js`) and is written into the file.
"""

import html
import json
import re
from importlib import resources
from pathlib import Path

from ..errors import FolderError, MissingDependencyError

#: Size budget of a run's report (bytes): plotly.js is about 4.8 MB of it.
MAX_REPORT_BYTES = 10 * 1024 * 1024


def plotly_js():
    """The minified plotly.js bundle of the installed ``plotly`` package (str)."""
    try:
        from plotly.offline import get_plotlyjs
    except ImportError:
        raise MissingDependencyError("the HTML report needs plotly: pip install plotly") \
            from None
    return get_plotlyjs()


def asset(name):
    """The text of ``posecom/report/assets/<name>``."""
    return resources.files("posecom.report").joinpath("assets", name).read_text("utf-8")


def json_for_script(data):
    """JSON that is safe inside a ``<script>`` element (no ``</`` sequence)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def render(title, body, data, script):
    """The page: ``assets/page.html`` with its ``$NAME`` slots filled (each filled once)."""
    slots = {"TITLE": html.escape(title), "BODY": body, "DATA": json_for_script(data),
             "PLOTLYJS": plotly_js(), "VIEWERJS": script}
    return re.sub(r"\$([A-Z]+)", lambda m: slots.get(m.group(1), m.group(0)),
                  asset("page.html"))


def table(rows, header=None):
    """An HTML table of rows of cells (escaped)."""
    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    for row in rows:
        cells = [f"<th>{html.escape(str(row[0]))}</th>"] + [
            f"<td>{html.escape(str(c))}</td>" for c in row[1:]]
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join(out + ["</table>"])


#: The start of every page posecom writes (``assets/page.html``'s head, then its title).
_PAGE_MARK = "<title>posecom"


def check_page_path(path):
    """``path`` as a Path if a report may be written there, else a one-line FolderError.

    The page must be an ``.html`` / ``.htm`` file in a folder that exists, and may replace
    only a page posecom wrote: ``--out`` pointed at a run's ``session.json`` or at the user's
    data would otherwise be overwritten with HTML.
    """
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise FolderError(f"{path}: the report is an HTML page; give a file name ending in "
                          f".html")
    if not path.parent.is_dir():
        raise FolderError(f"{path}: the folder {path.parent} does not exist; create it or "
                          f"write the page elsewhere")
    if path.is_dir():
        raise FolderError(f"{path} is a folder; give a file name ending in .html")
    if path.exists() and not _is_page(path):
        raise FolderError(f"{path} exists and is not a posecom report; choose another name, "
                          f"or delete the file first")
    return path


def _is_page(path):
    """Whether the file at ``path`` is a page posecom wrote (its head holds the mark)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return _PAGE_MARK in f.read(4096)
    except OSError:
        return False


def write_page(path, text):
    """Write the page (UTF-8) where :func:`check_page_path` allows; returns its size in
    bytes."""
    path = check_page_path(path)
    path.write_text(text, encoding="utf-8")
    return path.stat().st_size
