"""The package's layering contract, read from the source (issue 11).

Layers, bottom to top (a module may import its own layer and the ones below it, never one
above)::

    errors, version < robot < io < laban < sim < motion < viz, study < cli < labanrec

Also checked: no import circles between modules, no module importing another module's
private (``_``) names, and every import inside a function carries a comment saying why it
is deferred (``# lazy: ...`` for start-up cost, ``# optional: ...`` for an optional
dependency), on its own line or the line above.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "labanrec"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("labanrec.errors", "labanrec.version"),
    ("labanrec.robot",),
    ("labanrec.io",),
    ("labanrec.laban",),
    ("labanrec.sim",),
    ("labanrec.motion",),
    ("labanrec.viz", "labanrec.study"),
    ("labanrec.cli",),
    ("labanrec", "labanrec.__main__"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer_of(module: str) -> int:
    best, rank = -1, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), index
    assert rank >= 0, f"{module} is in no layer: add it to LAYERS"
    return rank


@dataclass(frozen=True)
class Import:
    source: str
    target: str  # a module of the package
    names: tuple[str, ...]  # names imported from it ("" for a plain import)
    line: int
    in_function: bool
    type_checking: bool


def _resolve(name: str) -> str:
    """The package module ``name`` refers to (a module, or the package defining it)."""
    while name not in MODULES and "." in name:
        name = name.rpartition(".")[0]
    return name


@dataclass(frozen=True)
class Statement:
    """An import statement of a module and where it stands."""

    node: ast.Import | ast.ImportFrom
    in_function: bool  # inside a function (at any depth)
    type_checking: bool  # under an ``if TYPE_CHECKING`` (either branch)


@dataclass(frozen=True)
class Parsed:
    """One module read and walked once: its lines, its import statements, and the
    ``name._attr`` attribute uses (the name, the attribute, the line)."""

    lines: tuple[str, ...]
    statements: tuple[Statement, ...]
    attributes: tuple[tuple[str, str, int], ...]


class _Walker(ast.NodeVisitor):
    def __init__(self) -> None:
        self.functions = self.type_checking = 0
        self.statements: list[Statement] = []
        self.attributes: list[tuple[str, str, int]] = []

    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        self.functions += 1
        self.generic_visit(node)
        self.functions -= 1

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_If(self, node: ast.If) -> None:
        guard = "TYPE_CHECKING" in ast.unparse(node.test)
        self.type_checking += guard
        self.generic_visit(node)
        self.type_checking -= guard

    def visit_Import(self, node: ast.Import | ast.ImportFrom) -> None:
        self.statements.append(Statement(node, self.functions > 0, self.type_checking > 0))

    visit_ImportFrom = visit_Import

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if isinstance(node.value, ast.Name) and node.attr.startswith("_"):
            self.attributes.append((node.value.id, node.attr, node.lineno))
        self.generic_visit(node)


@functools.cache
def parsed(module: str) -> Parsed:
    """The module parsed once per test process (the checks below share it)."""
    path = MODULES[module]
    text = path.read_text()
    walker = _Walker()
    walker.visit(ast.parse(text, str(path)))
    return Parsed(tuple(text.splitlines()), tuple(walker.statements), tuple(walker.attributes))


def imports_of(module: str) -> Iterator[Import]:
    for statement in parsed(module).statements:
        node, context = statement.node, (statement.in_function, statement.type_checking)
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "labanrec":
                    yield Import(module, _resolve(alias.name), ("",), node.lineno, *context)
        elif node.module and node.level == 0:
            if node.module.split(".")[0] != "labanrec":
                continue
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                if sub in MODULES:  # from labanrec.io import mcapfile
                    yield Import(module, sub, ("",), node.lineno, *context)
                else:
                    yield Import(module, _resolve(node.module), (alias.name,), node.lineno,
                                 *context)  # fmt: skip


@functools.cache
def all_imports() -> tuple[Import, ...]:
    """Every package import of every module (read when a test needs them, not at
    collection: each test process collects this file)."""
    return tuple(imp for module in MODULES for imp in imports_of(module))


def test_every_module_is_in_a_layer() -> None:
    for module in MODULES:
        layer_of(module)


def test_no_module_imports_a_higher_layer() -> None:
    upward = [
        f"{imp.source}:{imp.line} imports {imp.target}"
        for imp in all_imports()
        if layer_of(imp.target) > layer_of(imp.source)
    ]
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_no_import_circles() -> None:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for imp in all_imports():
        if imp.target != imp.source and not imp.type_checking:
            graph[imp.source].add(imp.target)
    # A package's __init__ importing its own submodules is how packages work, not a circle.
    for module, targets in graph.items():
        graph[module] = {t for t in targets if not t.startswith(module + ".")}
    cycles: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_no_private_names_across_modules() -> None:
    private = [
        f"{imp.source}:{imp.line} imports {name} from {imp.target}"
        for imp in all_imports()
        for name in imp.names
        if name.startswith("_")
        and not (name.startswith("__") and name.endswith("__"))
        and imp.target != imp.source
    ]
    assert not private, "private names imported:\n" + "\n".join(private)


def _private_attribute_uses(module: str) -> Iterator[str]:
    """``mod._name`` where ``mod`` is another package module bound by an import."""
    bound: dict[str, str] = {}
    for statement in parsed(module).statements:
        node = statement.node
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                if sub in MODULES:
                    bound[alias.asname or alias.name] = sub
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in MODULES and alias.asname:
                    bound[alias.asname] = alias.name
    for name, attr, line in parsed(module).attributes:
        if name in bound and not attr.startswith("__"):
            yield f"{module}:{line} uses {name}.{attr}"


def test_no_private_attributes_of_other_modules() -> None:
    found = [use for module in MODULES for use in _private_attribute_uses(module)]
    assert not found, "private names used:\n" + "\n".join(found)


def _deferred_without_reason(module: str) -> Iterator[str]:
    lines = parsed(module).lines
    for statement in parsed(module).statements:
        if not statement.in_function:
            continue
        node = statement.node
        here = lines[node.lineno - 1]
        reasons = ("# lazy:", "# optional:")
        if any(r in here for r in reasons):
            continue
        # The comment stands above the block of deferred imports this one belongs to.
        k = node.lineno - 2
        while k >= 0 and lines[k].strip().startswith(("from ", "import ", ")")):
            k -= 1
        while k >= 0 and not lines[k].strip().startswith(("from ", "import ", "#")):
            k -= 1  # inside a parenthesised import: back to its first line
            if k >= 0 and lines[k].strip().startswith(("from ", "import ")):
                k -= 1
                break
        if k < 0 or not lines[k].strip().startswith(reasons):
            yield f"{module}:{node.lineno}: {here.strip()}"


def test_imports_inside_functions_say_why() -> None:
    found = [item for module in MODULES for item in _deferred_without_reason(module)]
    assert not found, (
        "imports inside functions without a '# lazy: ...' or '# optional: ...' comment:\n"
        + "\n".join(found)
    )


HEAVY = ("mujoco", "pinocchio", "rerun", "scipy", "matplotlib")


@functools.cache
def heavy_loaded() -> dict[str, bool]:
    """Which heavy libraries a fresh ``import labanrec`` plus the CLI's --help loaded (one
    new process for all of them)."""
    import json
    import subprocess
    import sys

    code = (
        "import json, sys, labanrec, labanrec.cli.app as app\n"
        "from click.testing import CliRunner\n"
        "assert CliRunner().invoke(app.cli, ['--help']).exit_code == 0\n"
        f"print(json.dumps({{h: h in sys.modules for h in {HEAVY!r}}}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded: dict[str, bool] = json.loads(out.stdout)
    return loaded


@pytest.mark.parametrize("heavy", HEAVY)
def test_import_labanrec_is_cheap(heavy: str) -> None:
    """``import labanrec`` and the CLI's --help load none of the heavy libraries."""
    assert not heavy_loaded()[heavy], f"{heavy} imported by import labanrec / --help"
