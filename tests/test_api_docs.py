"""The public API: every exported name resolves and is listed in docs/api.md, whose examples
run and check what they compute; the README's and docs/api.md's examples use public names only.
"""

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api.md"
API_TEXT = API.read_text() if API.exists() else ""
BLOCKS = re.findall(r"```python\n(.*?)```", API_TEXT, flags=re.S)
README_BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)

#: The packages whose ``__all__`` is the public surface: import from these, not from the
#: modules inside them (which may move; the names stay).
PUBLIC = ("posecom", "posecom.cli", "posecom.evaluation", "posecom.evaluation.baselines",
          "posecom.gpis", "posecom.io", "posecom.report", "posecom.robot", "posecom.scene",
          "posecom.sensing", "posecom.session", "posecom.simulator", "posecom.wrapping")


def _exports():
    return [(package, name) for package in PUBLIC
            for name in importlib.import_module(package).__all__]


def _imported_modules(source):
    """Every module an example imports from (``import a.b`` and ``from a.b import c``)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield node.module


def test_api_docs_hold_examples():
    assert API.exists(), "docs/api.md is missing"
    assert len(BLOCKS) >= 8


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_api_example_runs_and_checks(index, tmp_path, monkeypatch):
    source = BLOCKS[index]
    tree = ast.parse(source)
    assert any(isinstance(n, ast.Assert) for n in ast.walk(tree)), \
        f"docs/api.md python block {index} checks nothing: add assert lines"
    monkeypatch.chdir(tmp_path)  # examples write their files here
    exec(compile(tree, f"docs/api.md python block {index}", "exec"), {"__name__": "__api__"})


@pytest.mark.parametrize("where, blocks", [("docs/api.md", BLOCKS), ("README.md", README_BLOCKS)])
def test_examples_import_public_names_only(where, blocks):
    modules = {m for block in blocks for m in _imported_modules(block)}
    private = sorted(m for m in modules if m.split(".")[0] == "posecom" and m not in PUBLIC)
    assert not private, f"{where} imports from modules inside the packages: {private}"
    assert any(m in PUBLIC for m in modules)


def test_every_public_name_resolves_and_is_listed_in_api_md():
    missing = []
    for package, name in _exports():
        value = getattr(importlib.import_module(package), name)
        listed = f"{package}.{name}" if inspect.ismodule(value) else name  # subpackages by path
        if f"`{listed}`" not in API_TEXT:
            missing.append(f"{package}.{name}")
    assert not missing, f"not listed in docs/api.md: {missing}"


@pytest.mark.parametrize("package", PUBLIC)
def test_all_is_unique_and_dir_shows_it(package):
    module = importlib.import_module(package)
    assert len(set(module.__all__)) == len(module.__all__)
    assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018
