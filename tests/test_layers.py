"""The import picture of sirius (docs/design.md §3): layers that point one way.

The graph is built from the source with :mod:`ast`, every ``import`` counted — at module
level, inside a function (a "lazy" import is still a dependency) and under
``TYPE_CHECKING`` alike — so a cycle cannot hide behind an import moved into a function.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"sirius_cli": ROOT / "sirius_cli",
            "sirius_drivers": ROOT / "drivers" / "sirius_drivers"}


def _modules() -> dict[str, Path]:
    """Every module of both packages by dotted name (a package by its ``__init__``)."""
    out: dict[str, Path] = {}
    for package, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(importer: str, node: ast.ImportFrom) -> str:
    """The absolute module an ``import from`` names (relative imports included)."""
    if not node.level:
        return node.module or ""
    is_package = MODULES[importer].name == "__init__.py"
    base = importer.split(".")[: len(importer.split(".")) - node.level + is_package]
    return ".".join([*base, *([node.module] if node.module else [])])


@functools.cache
def imports_of(module: str) -> tuple[tuple[str, str | None], ...]:
    """``(module, name)`` pairs that ``module`` imports from the two packages.

    ``name`` is the imported name of ``from m import name`` (``None`` for ``import m``). A
    name that is itself a submodule (``from sirius_cli import kinematics``) is reported as
    that module with ``name`` ``None``.
    """
    found: list[tuple[str, str | None]] = []
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES:
                    found.append((alias.name, None))
        elif isinstance(node, ast.ImportFrom):
            source = _resolve(module, node)
            if source.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                found.append((sub, None) if sub in MODULES else (source, alias.name))
        elif _lazy_command(node):  # cli's table: LazyCommand(name, "module", ...)
            assert isinstance(node, ast.Call)
            target = node.args[1]
            assert isinstance(target, ast.Constant) and isinstance(target.value, str)
            found.append((target.value, None))
    return tuple(found)


def _lazy_command(node: ast.AST) -> bool:
    """A ``LazyCommand(...)`` call naming its module as a string: a dependency too."""
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "LazyCommand" and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant))


def graph() -> dict[str, set[str]]:
    """Module → the modules of both packages it imports (itself excluded)."""
    return {m: {target for target, _ in imports_of(m) if target != m and target in MODULES}
            for m in MODULES}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(edges[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return sorted(found)


@pytest.mark.slow
def test_the_graph_sees_lazy_imports() -> None:
    # cli imports the command modules inside a function; they must still be edges
    assert "sirius_cli.commands.replay" in graph()["sirius_cli.cli"]


def test_cycles_are_found() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(edges) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules() -> None:
    assert cycles(graph()) == []


def test_the_bus_side_uses_only_public_names_of_the_core() -> None:
    private = sorted(
        f"{module} imports {target}{'.' + name if name else ''}"
        for module in MODULES if module.startswith("sirius_drivers")
        for target, name in imports_of(module) if target.startswith("sirius_cli")
        if (name or "").startswith("_")
        or any(part.startswith("_") for part in target.split("."))
    )
    assert private == []


def test_the_replay_command_imports_nothing_from_batch() -> None:
    batch = {"sirius_cli.batch", "sirius_cli.commands.batch"}
    assert {t for t, _ in imports_of("sirius_cli.commands.replay")} & batch == set()
