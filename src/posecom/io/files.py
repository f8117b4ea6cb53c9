"""Files of a run written so that a crash never leaves half of one: JSON, ``points.npz``."""

import json
import os
import uuid
from pathlib import Path


def write_atomic(path, data):
    """Write ``data`` (str or bytes) to ``path`` through a temporary file beside it, then a
    rename: a crash or an error never leaves half a file, and an existing file stays as it was
    until the new one is whole."""
    path = Path(path)
    # Opened with mode "x", not tempfile.mkstemp: the file's mode follows the umask (mkstemp
    # makes 0600), like every other output.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "xb" if isinstance(data, bytes) else "x") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:  # an interrupt too: no temporary file left behind
        tmp.unlink(missing_ok=True)
        raise


def write_json(path, document, indent=1):
    """Write JSON atomically (:func:`write_atomic`): a crash never leaves half a file.

    ``indent=None`` writes one line with json's C encoder, 3x faster than an indented file
    (which json encodes in Python): for the files rewritten after every wrap whose arrays
    would take a line per number (``wraps.json``, ``state.json``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(document, indent=indent))


def write_points_npz(path, training_set):
    """Write T as ``points.npz`` (X, y, kind, wrap), byte for byte reproducible.

    ``numpy.savez`` stamps each member with the current time; here every member gets the zip
    epoch, so the same T always gives the same file.
    """
    import io as _io
    import zipfile

    import numpy as np

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"X": training_set.X, "y": training_set.y, "kind": training_set.kind,
              "wrap": training_set.wrap}
    tmp = path.with_suffix(".npz.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as z:
        for name, a in arrays.items():
            buf = _io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(a), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            z.writestr(info, buf.getvalue())
    os.replace(tmp, path)
