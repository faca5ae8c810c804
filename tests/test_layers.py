"""The package's layers (docs/architecture.md), checked over every import statement of
``src/uwcalib`` — module-level and inside functions alike, read with :mod:`ast`, nothing run:

- no import circle between modules;
- no upward import: a module imports only its own layer's modules and the layers below
  (``models`` and ``optim`` sit side by side and know nothing of each other);
- nothing inside the package imports the package root (``from uwcalib import ...``,
  ``from .. import __version__``): the root is the public facade and imports everything;
- no module of the package imports an old path (``uwcalib.pipeline`` …, kept for users only).

The checker is exercised on small bad trees too, so that it is known to fail when it should.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "uwcalib"

#: bottom first; a module in layer i may import layers 0..i. Each entry: the top-level
#: subpackages (under ``uwcalib.``) of that layer; several in one entry are siblings that must
#: not import each other.
LAYERS: list[tuple[str, ...]] = [
    ("core",),
    ("models", "optim"),
    ("detection",),
    ("calib",),
    ("outputs",),
    ("rig", "live"),
    ("synth",),
    ("experiment",),
    ("cli",),
]
#: modules outside every layer: the facade (may import anything, nothing imports it)
FACADE = {"uwcalib", "uwcalib._old_paths", "uwcalib.__main__"}


def module_table(root: Path) -> dict[str, tuple[Path, bool]]:
    """``{dotted module name: (file, is a package)}`` for every ``.py`` under ``root`` (a package
    folder; its name is the top-level name)."""
    table = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        package = parts[-1] == "__init__"
        if package:
            parts = parts[:-1]
        table[".".join(parts)] = (path, package)
    return table


def imports_of(root: Path) -> list[tuple[str, str, int, bool]]:
    """Every import of one module of ``root``'s package by another: ``(importer, imported,
    line, inside a function)``. ``from . import x`` with ``x`` a module is an import of ``x``
    (not of the package); ``from pkg import name`` is an import of ``pkg``."""
    top = root.name
    table = module_table(root)
    found = []
    for module, (path, package) in table.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        scopes = {}
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                for inner in ast.walk(node):
                    if inner is not node:
                        scopes[id(inner)] = True
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".") if package else module.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                submodules = [f"{target}.{alias.name}" for alias in node.names if f"{target}.{alias.name}" in table]
                targets = submodules if len(submodules) == len(node.names) else [target, *submodules]
            else:
                continue
            for target in targets:
                if target != top and not target.startswith(top + "."):
                    continue
                found.append((module, target, node.lineno, scopes.get(id(node), False)))
    return found


def layer_of(module: str, layers=LAYERS) -> tuple[int, str] | None:
    """``(layer index, subpackage)`` of a dotted module name, or None (the facade)."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    for index, names in enumerate(layers):
        if parts[1] in names:
            return index, parts[1]
    return None


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def layer_violations(root: Path, layers=LAYERS, facade=frozenset(FACADE), old_paths=()) -> list[str]:
    """Every broken rule of the module docstring, one line each (empty: the layers hold)."""
    top = root.name
    table = module_table(root)
    old = {f"{top}.{name}" for name in old_paths}
    problems = []
    edges: dict[str, set[str]] = {}
    for importer, imported, line, in_function in imports_of(root):
        where = f"{importer} (line {line}{', in a function' if in_function else ''})"
        if imported in old:
            problems.append(f"{where} imports the old path {imported}")
            continue
        while imported not in table and "." in imported:
            imported = imported.rsplit(".", 1)[0]  # a name inside a module: the module
        if imported == importer:
            continue
        edges.setdefault(importer, set()).add(imported)
        if importer in facade:
            continue
        if imported in facade:
            problems.append(f"{where} imports the package root {imported}")
            continue
        mine, theirs = layer_of(importer, layers), layer_of(imported, layers)
        if mine is None or theirs is None:
            problems.append(f"{where} -> {imported}: a module in no layer")
        elif theirs[0] > mine[0]:
            problems.append(f"{where} imports {imported}, a layer above ({theirs[1]} over {mine[1]})")
        elif theirs[0] == mine[0] and theirs[1] != mine[1]:
            problems.append(f"{where} imports {imported}: {mine[1]} and {theirs[1]} are siblings")
    for component in circles(edges):
        problems.append("import circle: " + ", ".join(component))
    return problems


def old_paths(root: Path) -> dict[str, str]:
    """``_old_paths.OLD_PATHS``, read from the file (importing it would import the package)."""
    tree = ast.parse((root / "_old_paths.py").read_text())
    return next(ast.literal_eval(node.value) for node in tree.body
                if isinstance(node, ast.AnnAssign) and node.target.id == "OLD_PATHS")


def test_the_package_keeps_its_layers():
    found = imports_of(SRC)
    # the check reads the real graph: hundreds of imports, function-level ones among them
    assert len(found) > 300 and sum(in_function for *_, in_function in found) > 50
    assert [m for m in module_table(SRC) if m not in FACADE and layer_of(m) is None] == []
    problems = layer_violations(SRC, old_paths=old_paths(SRC))
    assert not problems, "\n".join(problems)


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


GOOD = {
    "__init__.py": "from .top.a import f\n",
    "low/__init__.py": "",
    "low/x.py": "def g():\n    return 1\n",
    "top/__init__.py": "",
    "top/a.py": "from ..low.x import g\nfrom . import b\n\ndef f():\n    return g()\n",
    "top/b.py": "from ..low import x\n",
}
TOY_LAYERS = [("low",), ("top",)]


def test_the_checker_passes_a_layered_tree(tmp_path):
    assert layer_violations(_tree(tmp_path, GOOD), TOY_LAYERS, {"pkg"}) == []


@pytest.mark.parametrize("name, text, expected", [
    ("low/x.py", "def g():\n    from ..top.a import f\n    return f\n", "a layer above"),  # upward, in a function
    ("low/x.py", "import pkg.top.b\n", "a layer above"),  # upward, absolute
    ("top/b.py", "def h():\n    from . import a\n", "import circle: pkg.top.a, pkg.top.b"),  # circle in a layer
    ("low/x.py", "from .. import f\n", "imports the package root"),
    ("top/b.py", "from ..old import thing\n", "imports the old path pkg.old"),
])
def test_the_checker_fails_a_bad_import(tmp_path, name, text, expected):
    files = dict(GOOD, **{name: text})
    problems = layer_violations(_tree(tmp_path, files), TOY_LAYERS, {"pkg"}, old_paths=("old",))
    assert any(expected in p for p in problems), problems


#: the modules allowed above :data:`MAX_MODULE_LINES`, each with why it stays whole (docs/architecture.md)
LONG_MODULES = {
    "outputs/calibfile.py": "the calibration file's one format: its writer, reader and every node's strict check",
    "detection/frames.py": "video frame selection: the screening and the choice rules share their constants",
    "core/safety.py": "one guarantee (nothing a user owns is replaced): record, lock and no-replace swap agree",
    "detection/corners.py": "the X-junction fit's compiled kernels and their driver (numba inlines within a module)",
}
MAX_MODULE_LINES = 500
MAX_PARAMETERS = 12


def _parameters(node) -> int:
    args = node.args
    names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
    count = len(names) + (args.vararg is not None) + (args.kwarg is not None)
    return count - (names[:1] in (["self"], ["cls"]))


def test_no_module_is_long_without_a_reason():
    long = {str(p.relative_to(SRC)): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")
            if len(p.read_text().splitlines()) > MAX_MODULE_LINES}
    assert set(long) <= set(LONG_MODULES), {m: n for m, n in long.items() if m not in LONG_MODULES}
    assert set(LONG_MODULES) <= set(long), "a module in LONG_MODULES is short now: take it out"


def test_no_function_takes_more_than_twelve_parameters_outside_the_cli():
    """The CLI's command functions take one parameter per option (click's declarations); every
    other function groups its inputs (dataclasses, tuples of a kernel's arrays)."""
    many = [f"{p.relative_to(SRC)}:{node.lineno} {node.name} ({_parameters(node)})"
            for p in SRC.rglob("*.py") if p.relative_to(SRC).parts[0] != "cli"
            for node in ast.walk(ast.parse(p.read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _parameters(node) > MAX_PARAMETERS]
    assert not many, many
