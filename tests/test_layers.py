"""The package's layering: no import cycles, and no module imports a layer above its own.

An AST walk over ``bida/`` (function-local imports included, ``if TYPE_CHECKING:`` blocks not:
they never run). Entry points (``__main__`` modules) may import anything below them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "bida"

LAYERS: list[tuple[str, ...]] = [
    (
        "bida.errors",
        "bida.paths",
        "bida.stats",
        "bida.cli",
        "bida.files",
        "bida.memory",
        "bida.runtime",
        "bida.results_dir",
    ),
    ("bida.envs.core",),
    ("bida.envs.scenarios",),
    ("bida.envs.world",),
    ("bida.envs.convert",),
    ("bida.envs.make", "bida.envs"),
    ("bida.motion",),
    ("bida.search", "bida.rl", "bida.baselines"),
    ("bida.config", "bida.deciders", "bida.plot", "bida.recording"),
    ("bida.evaluate", "bida.train", "bida.report", "bida.compare", "bida.audit", "bida.view"),
    ("bida",),
]
"""Bottom to top; a module belongs to the layer of its longest matching prefix."""

SIBLINGS_APART = [("bida.search", "bida.rl"), ("bida.rl", "bida.search")]
"""Same-layer packages that must not import each other (the search knows no training code)."""


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, package: str) -> set[str]:
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            for alias in node.names:
                child = f"{base}.{alias.name}"
                found.add(child if child in MODULES else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return {name for name in found if name == "bida" or name.startswith("bida.")}


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        graph[name] = {m for m in _imports(ast.parse(path.read_text()), package) if m != name}
    return graph


def layer_of(name: str) -> tuple[int, str]:
    best = (-1, "")
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            matches = name == prefix or name.startswith(prefix + ".")
            if matches and len(prefix) > len(best[1]):
                best = (index, prefix)
    return best


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for name, targets in graph.items():
        if name.endswith("__main__"):
            continue
        level, prefix = layer_of(name)
        for target in sorted(targets):
            target_level, target_prefix = layer_of(target)
            if target_level > level or (prefix, target_prefix) in SIBLINGS_APART:
                bad.append(f"{name} -> {target}")
    return bad


def test_every_module_has_a_layer():
    assert [name for name in MODULES if layer_of(name)[0] < 0] == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_no_upward_imports():
    assert upward_imports(import_graph()) == []


@pytest.mark.parametrize(
    ("graph", "expect_cycle", "expect_upward"),
    [
        ({"bida.envs.core.a": {"bida.envs.world.b"}, "bida.envs.world.b": set()}, False, True),
        (
            {"bida.motion.a": {"bida.motion.b"}, "bida.motion.b": {"bida.motion.a"}},
            True,
            False,
        ),
        ({"bida.search.x": {"bida.rl.y"}, "bida.rl.y": set()}, False, True),
        ({"bida.motion.__main__": {"bida.baselines.rule"}}, False, False),
    ],
)
def test_the_checks_catch_what_they_look_for(graph, expect_cycle, expect_upward):
    assert bool(cycles(graph)) == expect_cycle
    assert bool(upward_imports(graph)) == expect_upward


def test_type_checking_imports_and_function_imports_are_told_apart():
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from bida.rl import agent\n"
        "def f():\n    from bida.search import tree\n"
    )
    assert _imports(ast.parse(source), "bida.envs") == {"bida.search.tree"}
