"""A script of ``benchmarks/`` as a module, for the tests of its rules (``benchmarks/`` is
not a package: the module is loaded from its file)."""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name):
    """The module of ``benchmarks/<name>.py``; the folder is on ``sys.path`` while it loads
    (a script may import another beside it)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module
