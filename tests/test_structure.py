"""The package's structure: no import cycle within ``sasa``, deferred imports included (issue 16).

Every ``import`` and ``from ... import`` statement of every module, at any depth (inside functions
too), is an edge from the module to the ``sasa`` module it names (``from .pkg import name`` is an
edge to ``pkg.name`` when that is a module, else to ``pkg``). The implicit import of a module's
parent package is not an edge (a package ``__init__`` importing its submodules is the usual shape).
"""
from __future__ import annotations

import ast
from pathlib import Path

import sasa

PACKAGE = Path(sasa.__file__).resolve().parent


def module_names() -> dict[str, Path]:
    names = {}
    for f in PACKAGE.rglob("*.py"):
        rel = f.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = f
    return names


def import_edges(modules: dict[str, Path]) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                targets = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in modules else prefix
                           for a in node.names]
            for t in targets:
                while t and t not in modules:      # import sasa.x.y -> the deepest sasa module
                    t = t.rpartition(".")[0]
                if t and t != mod and t.startswith("sasa"):
                    edges[mod].add(t)
    return edges


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(edges[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_checker_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle_in_the_sasa_package_deferred_imports_included():
    modules = module_names()
    edges = import_edges(modules)
    assert "sasa.cosim.scenario" in edges and "sasa.cosim.algorithms" in edges["sasa.cosim.scenario"]
    cycle = find_cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
