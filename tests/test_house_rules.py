"""House rules of the package, kept by tests (issue 9).

- No module over :data:`MAX_MODULE_LINES` lines and no function body over
  :data:`MAX_FUNCTION_LINES` lines, but for the allowlists :data:`LONG_MODULES` and
  :data:`LONG_FUNCTIONS`, which can only shrink.
- Importing any module changes no global state: matplotlib backend, numpy print options, error
  handling and random state, Python's random state, warnings filters, logging, environment; and
  writes no file. ``import posecom`` loads no heavy dependency.
- The estimator side imports nothing of the simulator side, directly or through the modules it
  imports.
- No reference to documents outside the project.
"""

import ast
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "posecom"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 50

# The allowlists hold what is too long today in modules that other work was changing at the
# same time (cli/, session/, io/, gpis/*, report/*), so they were not
# refactored with the rest. Shorten them there. Each test fails if a listed entry grows, if a
# new one appears, and if a listed one is now shorter than its number (lower the number, or
# remove the entry once it keeps the rule): the lists stay current and can only shrink.

#: Modules over MAX_MODULE_LINES: path -> lines.
LONG_MODULES = {}

#: Functions over MAX_FUNCTION_LINES: path:qualname -> body lines.
LONG_FUNCTIONS = {}


def _modules():
    return sorted(SRC.rglob("*.py"))


def function_body_lengths(source):
    """Lines of each function's body, docstring left out: {qualname: lines}.

    A body runs from its first statement after the docstring to its last line (nested
    functions count in their parent too, and on their own).
    """
    lengths = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                body = child.body
                if (len(body) > 1 and isinstance(body[0], ast.Expr)
                        and isinstance(body[0].value, ast.Constant)
                        and isinstance(body[0].value.value, str)):
                    body = body[1:]
                lengths[name] = child.end_lineno - body[0].lineno + 1
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return lengths


def _check_allowlist(found, allowed, what, limit):
    """Fail on entries over ``limit`` that are new, grew, or shrank below their allowance."""
    new = {k: n for k, n in found.items() if k not in allowed}
    grown = {k: (allowed[k], n) for k, n in found.items() if k in allowed and n > allowed[k]}
    stale = {k: (n, found.get(k)) for k, n in allowed.items() if found.get(k) != n}
    assert not new, f"{what} over {limit} lines (split them by topic): {new}"
    assert not grown, f"allowlisted {what} grew (allowed, now): {grown}"
    assert not stale, (f"allowlisted {what} shrank or are gone (allowed, now): {stale}; lower "
                       "their numbers in the allowlist, or remove them")


def _long_modules():
    return {p.relative_to(SRC.parent).as_posix(): n for p in _modules()
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}


def _long_functions():
    found = {}
    for path in _modules():
        rel = path.relative_to(SRC.parent).as_posix()
        for name, n in function_body_lengths(path.read_text()).items():
            if n > MAX_FUNCTION_LINES:
                found[f"{rel}:{name}"] = n
    return found


def test_body_length_counts_code_not_docstring():
    source = textwrap.dedent('''
        class A:
            def f(self):
                """Doc
                string."""
                x = 1

                return x

        def g():
            def h():
                pass
            return h
    ''')
    assert function_body_lengths(source) == {"A.f": 3, "g": 3, "g.h": 1}


def test_allowlist_check_fails_on_new_grown_and_stale_entries():
    _check_allowlist({"a": 60}, {"a": 60}, "functions", 50)
    for found, allowed in (({"a": 60, "b": 51}, {"a": 60}), ({"a": 61}, {"a": 60}),
                           ({"a": 59}, {"a": 60}), ({}, {"a": 60})):
        with pytest.raises(AssertionError):
            _check_allowlist(found, allowed, "functions", 50)


def test_no_module_over_500_lines_but_the_allowlist():
    _check_allowlist(_long_modules(), LONG_MODULES, "modules", MAX_MODULE_LINES)


def test_no_function_body_over_50_lines_but_the_allowlist():
    _check_allowlist(_long_functions(), LONG_FUNCTIONS, "function bodies", MAX_FUNCTION_LINES)


def third_party_imports():
    """The modules outside posecom and the standard library that posecom's source imports."""
    names = set()
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module)
    return sorted(n for n in names if n.split(".")[0] not in sys.stdlib_module_names
                  and n.split(".")[0] != "posecom")


# Third-party imports come first: what they change on import (scipy and trimesh add warnings
# filters, threadpoolctl sets KMP_DUPLICATE_LIB_OK) is theirs; the snapshot is taken after.
_STATE = textwrap.dedent('''
    import hashlib, importlib, json, logging, os, pkgutil, random, sys, warnings
    for name in sys.argv[1:]:
        try:
            importlib.import_module(name)
        except ImportError:  # an optional extra
            pass
    import matplotlib
    import numpy as np

    def state():
        legacy = np.random.get_state()
        return {"backend": matplotlib.get_backend(),
                "numpy print options": repr(sorted(np.get_printoptions().items())),
                "numpy error handling": repr(sorted(np.geterr().items())),
                "numpy random state": hashlib.sha256(legacy[1].tobytes()).hexdigest()
                + str(legacy[2:]),
                "python random state": hashlib.sha256(repr(random.getstate()).encode())
                .hexdigest(),
                "warnings filters": repr(warnings.filters),
                "logging": repr((logging.root.level, logging.root.handlers)),
                "environment": repr(sorted(os.environ.items())),
                "files": sorted(os.listdir(".")) + sorted(os.listdir(os.environ["HOME"]))}

    before = state()
    import posecom
    names = [m.name for m in pkgutil.walk_packages(posecom.__path__, "posecom.")]
    for name in names:
        importlib.import_module(name)
    print(json.dumps({"before": before, "after": state(), "modules": names}))
''')


def test_importing_every_module_changes_no_global_state(tmp_path):
    import matplotlib

    home = tmp_path / "home"
    home.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    env = dict(os.environ, MPLBACKEND="svg", HOME=str(home),
               MPLCONFIGDIR=matplotlib.get_configdir(), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", _STATE, *third_party_imports()], cwd=work,
                         env=env, text=True, capture_output=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert "posecom.report.estimate" in result["modules"] and len(result["modules"]) > 30
    assert result["before"]["backend"] == "svg"
    changed = {k: (v, result["after"][k]) for k, v in result["before"].items()
               if result["after"][k] != v}
    assert not changed, f"importing posecom's modules changed global state: {changed}"


def test_import_posecom_loads_no_heavy_dependency():
    code = ("import sys, posecom; print(sorted(m for m in ('numpy', 'scipy', 'matplotlib', "
            "'trimesh', 'igl', 'skimage', 'click') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], text=True, capture_output=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def _module_imports(path, src=SRC):
    """The absolute names of the posecom modules that ``path`` imports (anywhere in it)."""
    package = path.relative_to(src.parent).with_suffix("").parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else ()
            module = ".".join([*base, *([node.module] if node.module else [])])
            yield from [module] + [f"{module}.{a.name}" for a in node.names]


#: The two sides of the paper's Fig. 3 (docs/architecture.md), as paths under src/posecom/. The
#: estimator sees wraps only as WrapObservation: it imports nothing of the simulator, neither
#: directly nor through the modules it imports (io/, budget.py, limits.py, ...).
ESTIMATOR = ("gpis", "session", "region.py")
SIMULATOR = ("robot", "scene", "wrapping", "sensing", "simulator")


def _source(module, src):
    """The file of a posecom module or package, or None (a name defined in a module)."""
    path = src.parent.joinpath(*module.split("."))
    return next((p for p in (path / "__init__.py", path.with_suffix(".py")) if p.is_file()),
                None)


def simulator_imports(src=SRC, estimator=ESTIMATOR, simulator=SIMULATOR):
    """{estimator file: the chain of imports from it to the simulator side} for every file of
    the estimator side that reaches it.

    Every import of a posecom module is followed, at a module's top or inside a function (a
    lazy import is an import when it runs), through the modules that are not of the simulator
    side; a package's ``__init__`` counts where a name is imported from the package itself.
    """
    sides = [f"{src.name}.{name.removesuffix('.py')}" for name in simulator]

    def simulator_module(name):
        return any(name == side or name.startswith(f"{side}.") for side in sides)

    files = [p for name in estimator for p in sorted((src / name).rglob("*.py"))
             or [src / name]]
    found = {}
    for start in files:
        queue, seen = [(start, [])], {start}
        while queue and start not in found:
            path, chain = queue.pop(0)
            for name in _module_imports(path, src):
                if simulator_module(name):
                    found[start] = [*chain, name]
                    break
                source = _source(name, src) if name.split(".")[0] == src.name else None
                if source is not None and source not in seen:
                    seen.add(source)
                    queue.append((source, [*chain, name]))
    return {p.relative_to(src).as_posix(): chain for p, chain in found.items()}


def test_estimator_side_imports_nothing_of_the_simulator_side():
    bad = simulator_imports()
    assert not bad, f"the estimator side imports the simulator side (file: import chain): {bad}"
    assert "posecom.gpis.data" in set(_module_imports(SRC / "session" / "explore.py"))


def test_simulator_imports_are_found_directly_and_through_other_modules(tmp_path):
    src = tmp_path / "posecom"
    files = {"__init__.py": "", "region.py": "from .limits import x\n",
             "limits.py": "def f():\n    from .robot.spec import y\n",
             "gpis/__init__.py": "", "gpis/data.py": "from ..region import z\n",
             "gpis/model.py": "from posecom.errors import e\n", "errors.py": "",
             "session/__init__.py": "", "session/engine.py": "from .. import simulator\n",
             "session/settings.py": "from ..io import wraps\n", "io/__init__.py": "",
             "io/wraps.py": "import posecom.sensing.skin as skin\n",
             "robot/__init__.py": "", "robot/spec.py": "", "simulator/__init__.py": "",
             "sensing/__init__.py": "", "sensing/skin.py": ""}
    for name, text in files.items():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_text(text)
    assert simulator_imports(src) == {
        "gpis/data.py": ["posecom.region", "posecom.limits", "posecom.robot.spec"],
        "region.py": ["posecom.limits", "posecom.robot.spec"],
        "session/engine.py": ["posecom.simulator"],
        "session/settings.py": ["posecom.io.wraps", "posecom.sensing.skin"]}


def test_architecture_md_lists_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text()
    missing = [p.relative_to(SRC).as_posix() for p in _modules()
               if p.name != "__init__.py" and f"`{p.relative_to(SRC).as_posix()}`" not in text]
    assert not missing, f"modules without their line in docs/architecture.md: {missing}"


#: A document outside the project: the specification it started from, or a sibling folder.
OUTSIDE = re.compile(r"\bDESIGN(\.md)?\b|\.\./shared")
_LINK = re.compile(r"\]\(([^)#\s]+)")


def _texts():
    files = [*SRC.rglob("*.py"), *(ROOT / "docs").rglob("*.md"), ROOT / "README.md"]
    return [(p, p.read_text()) for p in files if p.exists()]


def test_no_reference_to_documents_outside_the_project():
    hits = [f"{p.relative_to(ROOT)}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0)}"
            for p, text in _texts() for m in OUTSIDE.finditer(text)]
    assert not hits, f"references to documents outside the project: {hits}"


@pytest.mark.parametrize("text", ["as DESIGN.md says", "(DESIGN: the user knows)",
                                  "see ../shared/spec.md"])
def test_outside_reference_pattern_finds_them(text):
    assert OUTSIDE.search(text)


def test_markdown_links_stay_in_the_project():
    outside = []
    for p, text in _texts():
        if p.suffix != ".md":
            continue
        for target in _LINK.findall(text):
            if "://" in target or target.startswith("mailto:"):
                continue
            resolved = (p.parent / target).resolve()
            if not resolved.is_relative_to(ROOT):
                outside.append(f"{p.relative_to(ROOT)}: {target}")
    assert not outside, f"links out of the project: {outside}"
