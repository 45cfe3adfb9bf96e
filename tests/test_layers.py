"""The package's layers, read from its imports with ``ast``: no cycle, no upward import, no CLI import.

A module may import from its own layer or below. The layers, lowest first, are
the architecture of ``README.md``; the package root (``ascentguide/__init__.py``,
the public API) stands above them all.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parents[1] / "src" / "ascentguide"
#: top-level module or sub-package -> layer (lowest first)
LAYERS = {
    "version": 0,
    "errors": 0,
    "native": 0,
    "model": 0,
    "offline": 1,
    "guidance": 2,
    "closedloop": 3,
    "faults": 3,
    "laws": 4,
    "scenario": 4,
    "reporting": 4,
    "assemble": 5,
    "experiments": 6,
    "cli": 7,
}


def module_name(path, root=PACKAGE):
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path, modules, root=PACKAGE):
    """The package modules ``path`` imports; ``from x import name`` counts as x.name if that is a module."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                found.add(f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target)
    return {m for m in found if m in modules and m != name}


def graph(root=PACKAGE):
    """Module -> the package modules it imports."""
    paths = {module_name(p, root): p for p in root.rglob("*.py")}
    return {m: imports(p, paths, root) for m, p in paths.items()}


def layer(module):
    parts = module.split(".")
    return LAYERS[parts[1]] if len(parts) > 1 else None  # None: the package root


def violations(root=PACKAGE):
    """Every import from a higher layer, every import of the CLI, every cycle of modules."""
    g = graph(root)
    found = []
    for module, targets in g.items():
        for target in targets:
            if target.endswith(".cli") and module != target:
                found.append(f"{module} imports the CLI")
            if layer(module) is not None and (layer(target) is None or layer(target) > layer(module)):
                found.append(f"{module} (layer {layer(module)}) imports {target} (layer {layer(target)})")

    # cycles: a depth-first search over module edges, package faces excluded
    def face(a, b):
        return b.startswith(a + ".") or a.startswith(b + ".")

    state = {}

    def visit(m, path):
        state[m] = "open"
        for t in sorted(g[m]):
            if face(m, t):
                continue
            if state.get(t) == "open":
                found.append("import cycle: " + " -> ".join(path[path.index(t) :] + [t]))
            elif t not in state:
                visit(t, path + [t])
        state[m] = "done"

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    return found


def test_every_module_has_a_layer():
    for module in graph():
        if module != "ascentguide":
            assert module.split(".")[1] in LAYERS, module


def test_no_upward_import_no_cycle_and_nobody_imports_the_cli():
    assert violations() == []


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from ..experiments.table2 import reproduce\n", "imports ascentguide.experiments.table2"),
        ("from .. import cli\n", "imports the CLI"),
    ],
)
def test_a_broken_boundary_is_found(tmp_path, source, expected):
    # A copy of the package with one boundary broken: the model imports from above.
    import shutil

    copy = tmp_path / "ascentguide"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    target = copy / "model" / "plant.py"
    target.write_text(source + target.read_text(encoding="utf-8"))
    found = violations(copy)
    assert any(expected in v for v in found), found


def test_a_cycle_is_found(tmp_path):
    import shutil

    copy = tmp_path / "ascentguide"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "model" / "dynamics.py").write_text(
        "from .plant import Plant\n" + (copy / "model" / "dynamics.py").read_text(encoding="utf-8")
    )
    assert any(v.startswith("import cycle:") for v in violations(copy))


def test_no_function_is_over_60_lines():
    # Issue 30: short functions that say their job. Counted from the def to its last line, less
    # its docstring (a numpydoc docstring of a public function is long by design).

    long = []
    for path in (Path(__file__).parents[1] / "src" / "ascentguide").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = node.body[0]
                doc = isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant)
                doc_lines = (
                    first.end_lineno - first.lineno + 1 if doc and isinstance(first.value.value, str) else 0
                )
                lines = node.end_lineno - node.lineno + 1 - doc_lines
                if lines > 60:
                    long.append(f"{path.name}:{node.lineno} {node.name} ({lines} lines)")
    assert long == []
