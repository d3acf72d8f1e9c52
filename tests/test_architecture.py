"""The house (DESIGN.md section 1): imports run one way, modules stay small.

The import graph is read from the source with ``ast`` (lazy imports inside
functions included), so a cycle or an upward import fails here before anyone
trips over it at run time.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "gwmap"

#: stage of every module, in the order data flows (DESIGN.md section 1). A module
#: may import its own stage or an earlier one, never a later one. Keys are module
#: names or package prefixes ("gwmap.plot" covers gwmap.plot.*); the longest match wins.
STAGES = [
    ("gwmap", "gwmap.errors", "gwmap.units"),
    ("gwmap.io", "gwmap.names", "gwmap.schema"),
    ("gwmap.physics", "gwmap.geometry", "gwmap.signal", "gwmap.scans"),
    ("gwmap.probe",),
    ("gwmap.settings", "gwmap.excitations"),
    ("gwmap.scenario",),
    ("gwmap.probe_file",),
    ("gwmap.simulate",),
    ("gwmap.ranging",),
    ("gwmap.estimation",),
    ("gwmap.mapping",),
    ("gwmap.wall_loss",),
    ("gwmap.evaluate", "gwmap.observable", "gwmap.metrics"),
    ("gwmap.export", "gwmap.plot"),
    ("gwmap.report",),
    ("gwmap.pipeline",),
    ("gwmap.suite", "gwmap.explore", "gwmap.importers", "gwmap.calibrate"),
    ("gwmap.cli", "gwmap.__main__"),
]

MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def _module_name(path):
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules():
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _imports(name, path):
    """gwmap modules imported by one module (top level and inside functions)."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod]
            # "from . import x" / "from .pkg import sub": the names may be modules
            targets += [f"{mod}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for t in targets:
            if t == "gwmap" or t.startswith("gwmap."):
                out.add(t)
    return out


def _stage(name):
    best, rank = None, None
    for i, group in enumerate(STAGES):
        for key in group:
            if (name == key or name.startswith(key + ".")) and (best is None or len(key) > len(best)):
                best, rank = key, i
    return rank


def _graph():
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        deps = set()
        for t in _imports(name, path):
            # resolve "gwmap.x.y" to the longest existing module prefix
            while t not in mods and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in mods and t != name:
                deps.add(t)
        graph[name] = deps
    return graph


def test_every_module_has_a_stage():
    assert [m for m in _modules() if _stage(m) is None] == []


def test_no_import_of_a_later_stage():
    graph = _graph()
    upward = sorted(f"{m} -> {d}" for m, deps in graph.items() for d in deps if _stage(d) > _stage(m))
    assert upward == []


def test_no_import_cycles():
    graph = _graph()
    # a package's __init__ re-exporting its submodules is not a cycle of the stages
    edges = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        for d in edges[node]:
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[node] = 2

    for node in edges:
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_the_scenario_schema_loads_no_numba():
    # validating a scenario file must not compile kernels
    import subprocess
    import sys

    code = "import sys, gwmap.scenario; sys.exit(1 if 'numba' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")), ids=lambda p: str(p.relative_to(SRC)))
def test_module_and_function_size(path):
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES
    long = [
        f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for n in ast.walk(ast.parse(text))
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert long == []


def test_registries_match_the_names_the_scenario_validates():
    from gwmap.mapping.sensor_model import SENSOR_MODELS
    from gwmap.names import MODELS, RANGING_METHODS, SENSOR_MODEL_NAMES
    from gwmap.ranging import RANGERS
    from gwmap.simulate.registry import get_model

    assert sorted(SENSOR_MODELS) == sorted(SENSOR_MODEL_NAMES)
    assert sorted(RANGERS) == sorted(RANGING_METHODS)
    for name in MODELS:
        assert get_model(name).__name__ == MODELS[name].split(":")[1]
