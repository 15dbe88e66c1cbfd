"""The package's structure: no import cycle within ``sasa``, deferred imports included.

Every ``import`` and ``from ... import`` statement of every module, at any depth (inside functions
too), is an edge from the module to the ``sasa`` module it names (``from .pkg import name`` is an
edge to ``pkg.name`` when that is a module, else to ``pkg``). The implicit import of a module's
parent package is not an edge (a package ``__init__`` importing its submodules is the usual shape).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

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


def package_of(module: str) -> str:
    """``sasa.cosim.master`` -> ``sasa.cosim``; a top-level module (``sasa.plant``) is its own node."""
    parts = module.split(".")
    return ".".join(parts[:2])


def package_edges(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module edges collapsed to the ``sasa`` subpackages and top-level modules."""
    out: dict[str, set[str]] = {}
    for m, targets in edges.items():
        if m == "sasa":
            continue
        src = package_of(m)
        out.setdefault(src, set())
        for t in targets:
            if t != "sasa" and package_of(t) != src:
                out[src].add(package_of(t))
                out.setdefault(package_of(t), set())
    return out


def test_no_import_cycle_between_the_packages():
    """engine (cosim), FMUs (fmi), interop, study, campaign and the physics modules import one
    another in one direction only."""
    pkgs = package_edges(import_edges(module_names()))
    assert {"sasa.cosim", "sasa.fmi", "sasa.interop", "sasa.study", "sasa.campaign"} <= set(pkgs)
    cycle = find_cycle(pkgs)
    assert cycle is None, "package-level import cycle: " + " -> ".join(cycle)


def test_the_package_checker_sees_a_cycle_through_two_packages():
    edges = {"sasa.a.x": {"sasa.b.y"}, "sasa.b.y": set(), "sasa.b.z": {"sasa.a.w"}, "sasa.a.w": set()}
    assert find_cycle(package_edges(edges)) in (["sasa.a", "sasa.b", "sasa.a"],
                                                ["sasa.b", "sasa.a", "sasa.b"])


def test_the_engine_imports_nothing_sasa_specific():
    """sasa.cosim knows FMUs only through FMI: it imports no sasa.fmi, interop, study, campaign or
    physics module (only the neutral modules and itself)."""
    edges = import_edges(module_names())
    bad = {m: sorted(t for t in ts if not (t.startswith("sasa.cosim") or t in ("sasa", *NEUTRAL)))
           for m, ts in edges.items() if m.startswith("sasa.cosim")}
    bad = {m: ts for m, ts in bad.items() if ts}
    assert not bad, bad


NEUTRAL = ("sasa.errors", "sasa.files", "sasa.progress", "sasa.ccompiler")
"""Modules any package may import, the engine included: errors and the problem collector, atomic
writes, the progress bar, the C compiler driver."""


def test_the_neutral_modules_import_only_one_another():
    """A neutral module knows no FMU, physics or package of sasa: it imports only neutral modules."""
    edges = import_edges(module_names())
    bad = {m: sorted(edges[m] - set(NEUTRAL) - {"sasa"}) for m in NEUTRAL}
    bad = {m: ts for m, ts in bad.items() if ts}
    assert not bad, bad


@pytest.mark.slow
def test_one_default_in_the_interface_changes_the_fmu_the_reference_and_stability_together(
        tmp_path):
    """A copy of the package whose interface gives the beam's Young's modulus E_b twice its
    Table 1 default: the plant FMU, the monolithic reference and ``sasa stability`` all use it (they read
    parameters through sasa.fmi.reader), and the FMU still agrees with the reference."""
    import json
    import os
    import shutil
    import subprocess
    import sys

    script = Path(__file__).with_name("hosts") / "one_default.py"
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src / "sasa", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    iface = src / "sasa" / "fmi" / "interface.py"
    text = iface.read_text()
    old = '_par("E_b", p.E_b, '
    assert text.count(old) == 1
    iface.write_text(text.replace(old, '_par("E_b", 2 * p.E_b, '))

    def run(pythonpath: str | None, build: Path) -> dict:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        if pythonpath:
            env["PYTHONPATH"] = pythonpath
        p = subprocess.run([sys.executable, str(script), str(build)], capture_output=True,
                           text=True, timeout=900, env=env, cwd=tmp_path)
        assert p.returncode == 0, p.stderr[-3000:]
        return json.loads(p.stdout.strip().splitlines()[-1])

    base = run(None, tmp_path / "base")
    doubled = run(str(src), tmp_path / "doubled")
    print("base:", base, "\ndoubled:", doubled)
    from sasa.params import table1
    assert base["stability_E_b"] == table1().E_b
    assert doubled["stability_E_b"] == 2 * table1().E_b
    assert doubled["stability_rho"] != base["stability_rho"]
    # the FMU and the reference move together, away from the base run
    for r in (base, doubled):
        assert abs(r["fmu_theta"] - r["reference_theta"]) < 2e-7, r   # docs/measurements/gauss-seidel-master.md: 1.1e-7 (slews)
    assert abs(doubled["fmu_theta"] - base["fmu_theta"]) > 10 * abs(
        base["fmu_theta"] - base["reference_theta"]), (base, doubled)


def test_every_closed_loop_scenario_uses_the_standard_connection_list():
    """scenarios/{paper,paper-short,stiff,sampled,experiment,testbed,converged,friction}: their connections are
    sasa.study.loops.closed_loop("state") or ("markers"), written once for all."""
    import tomllib

    from sasa.study.loops import closed_loop

    root = PACKAGE.parents[1] / "scenarios"
    standard = {tuple(closed_loop("state")), tuple(closed_loop("markers")),
                tuple(closed_loop("state", echo=True))}     # scenarios/sampled reads the echo
    files = [f for d in ("paper", "paper-short", "stiff", "sampled", "experiment", "testbed",
                         "converged", "friction")
             for f in sorted((root / d).glob("*.toml"))]
    assert len(files) >= 60
    odd = [f.relative_to(root) for f in files
           if tuple(tomllib.loads(f.read_text())["connections"]) not in standard]
    assert not odd, odd
