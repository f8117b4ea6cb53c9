"""One self-contained HTML page: plotly.js inlined, the data as JSON, a page script.

Nothing is fetched when the page is viewed (no CDN, no server): plotly.js comes from the
installed ``plotly`` package (:func:`plotly_js`) and is written into the file.
"""

import html
import json
import re
from importlib import resources
from pathlib import Path

from ..errors import MissingDependencyError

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


def write_page(path, text):
    """Write the page (UTF-8); returns its size in bytes."""
    path = Path(path)
    path.write_text(text, encoding="utf-8")
    return path.stat().st_size
