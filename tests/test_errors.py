"""Every error sasa raises on purpose is a :class:`sasa.errors.SasaError`.

The package's source is scanned (AST): a ``raise`` of a builtin exception class fails, except a
``raise SystemExit(main(...))`` (a command's exit status, not an error), a ``raise
NotImplementedError`` that is the whole body of an abstract method, and the entries of ALLOWED.
An exception class the package defines (not private) derives from a sasa class.
"""
from __future__ import annotations

import ast
import builtins
from pathlib import Path

import pytest

import sasa
from sasa import errors

PACKAGE = Path(sasa.__file__).resolve().parent

BUILTIN_EXCEPTIONS = frozenset(n for n, v in vars(builtins).items()
                               if isinstance(v, type) and issubclass(v, BaseException))

ALLOWED = {
    # the compiled implicit step stops where the Python step raises the builtin OverflowError
    # (int() of an infinite level): the C path raises the same class with the same message
    ("cosim/fixedstep.py", "ImplicitSteps._raise", "OverflowError"),
    # the C compiler driver (no compiler, a failed compile), kept with the C tree's files; its
    # callers catch RuntimeError
    ("ccompiler.py", "compile_library", "RuntimeError"),
}
"""(file relative to the package, enclosing function, exception class): bare raises allowed."""

PLAIN_CLASSES_ALLOWED: set[tuple[str, str]] = set()
"""(file relative to the package, class): exception classes not yet derived from a sasa class."""


def _abstract(fn: ast.AST) -> bool:
    """A function whose body is (a docstring and) ``raise NotImplementedError``."""
    if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return False
    body = list(fn.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]
    return len(body) == 1 and isinstance(body[0], ast.Raise)


def bare_raises(source: str, rel: str, allowed: set = ALLOWED) -> list[str]:
    """``rel:line: Class (in function)`` for every raise of a builtin exception class in source
    that is not one of the allowed forms."""
    found = []

    def visit(node: ast.AST, scope: list[ast.AST]) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Raise) and child.exc is not None:
                exc = child.exc
                func = exc.func if isinstance(exc, ast.Call) else exc
                if isinstance(func, ast.Name) and func.id in BUILTIN_EXCEPTIONS:
                    where = ".".join(s.name for s in scope)
                    ok = (func.id == "SystemExit" and isinstance(exc, ast.Call) and exc.args
                          and isinstance(exc.args[0], ast.Call)
                          and isinstance(exc.args[0].func, ast.Name) and exc.args[0].func.id == "main")
                    ok = ok or (func.id == "NotImplementedError" and scope and _abstract(scope[-1]))
                    ok = ok or (rel, where, func.id) in allowed
                    if not ok:
                        found.append(f"{rel}:{child.lineno}: {func.id} (in {where or 'the module'})")
            named = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
            visit(child, scope + [child] if named else scope)

    visit(ast.parse(source), [])
    return found


def plain_exception_classes(source: str, rel: str, allowed: set = PLAIN_CLASSES_ALLOWED) -> list[str]:
    """Public classes whose bases are all builtin exception classes (no sasa class among them)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.ClassDef) and not node.name.startswith("_") and node.bases
                and (rel, node.name) != ("errors.py", "SasaError")   # the base itself
                and (rel, node.name) not in allowed):
            names = [b.id for b in node.bases if isinstance(b, ast.Name)]
            if len(names) == len(node.bases) and all(n in BUILTIN_EXCEPTIONS for n in names):
                out.append(f"{rel}:{node.lineno}: class {node.name}({', '.join(names)})")
    return out


def _sources():
    for f in sorted(PACKAGE.rglob("*.py")):
        yield f.relative_to(PACKAGE).as_posix(), f.read_text()


def test_the_scanner_finds_a_bare_raise_and_passes_the_allowed_forms():
    src = '''
def f(x):
    if x:
        raise ValueError("x")
    raise RuntimeError
class A:
    def abstract(self):
        """doc"""
        raise NotImplementedError
    def concrete(self):
        y = 1
        raise NotImplementedError(y)
def g():
    raise SasaError("fine")
if __name__ == "__main__":
    raise SystemExit(main())
raise SystemExit(1)
'''
    assert bare_raises(src, "m.py") == ["m.py:4: ValueError (in f)", "m.py:5: RuntimeError (in f)",
                                        "m.py:12: NotImplementedError (in A.concrete)",
                                        "m.py:17: SystemExit (in the module)"]
    assert plain_exception_classes("class E(RuntimeError): pass\nclass F(SasaError, ValueError): pass\n"
                                   "class _G(Exception): pass\n", "m.py") == ["m.py:1: class E(RuntimeError)"]


def test_no_bare_raise_of_a_builtin_exception_in_the_package():
    found = [hit for rel, src in _sources() for hit in bare_raises(src, rel)]
    assert not found, "raise a sasa.errors.SasaError subclass instead:\n" + "\n".join(found)


def test_every_exception_class_of_the_package_is_a_sasa_error():
    found = [hit for rel, src in _sources() for hit in plain_exception_classes(src, rel)]
    assert not found, "derive from sasa.errors.SasaError:\n" + "\n".join(found)


def test_the_allow_list_names_raises_that_exist():
    """An entry of ALLOWED whose raise is gone is removed, not kept."""
    for rel, where, name in ALLOWED:
        hits = bare_raises((PACKAGE / rel).read_text(), rel, allowed=set())
        assert any(h.endswith(f": {name} (in {where})") for h in hits), (rel, where, name)
    for rel, name in PLAIN_CLASSES_ALLOWED:
        hits = plain_exception_classes((PACKAGE / rel).read_text(), rel, allowed=set())
        assert any(f": class {name}(" in h for h in hits), (rel, name)


@pytest.mark.parametrize("cls, builtin, status", [
    (errors.InvalidValue, ValueError, 2), (errors.UnknownName, KeyError, 2),
    (errors.InvalidType, TypeError, 2), (errors.NonFiniteState, FloatingPointError, 1),
    (errors.ToolFailure, RuntimeError, 1), (errors.InternalError, RuntimeError, 1),
    (errors.BuildError, RuntimeError, 1)])
def test_the_errors_are_caught_as_the_builtin_class_they_stand_for(cls, builtin, status):
    with pytest.raises(builtin) as e:
        raise cls("x = 3: allowed 1 or 2")
    assert isinstance(e.value, errors.SasaError) and e.value.exit_status == status
    assert str(e.value) == "x = 3: allowed 1 or 2"      # UnknownName too: not quoted as KeyError


def test_a_parameter_override_that_is_not_a_parameter_names_the_allowed_ones():
    from sasa.fmi import registry
    with pytest.raises(KeyError) as e:
        registry.component_values("SasaController", {"no_such_gain": 1.0})
    assert isinstance(e.value, errors.UnknownName)
    assert "'no_such_gain' is not a parameter of SasaController" in str(e.value)
    assert "allowed: " in str(e.value) and "K_theta" in str(e.value)


@pytest.mark.parametrize("gains, message", [
    ("foo", "--gains: expected name=value, got 'foo'"),
    ("nope=1", "--gains: unknown gain 'nope' (allowed: lambda_theta, K_theta, K_xi, delta)")])
def test_an_invalid_option_is_one_line_and_exit_status_2(gains, message, capsys):
    """An InvalidValue deep in a command reaches the sasa command as its message, not a
    traceback, with the exit status of invalid input."""
    from sasa import cli
    assert cli.main(["stability", "--gains", gains]) == 2
    assert capsys.readouterr().err == f"error: {message}\n"


def test_the_problem_collector_reports_every_problem_once_in_the_file_error(tmp_path):
    class Demo(errors.FileError):
        pass

    class Reader(errors.ProblemCollector):
        error = Demo
        what = "demo"

    p = tmp_path / "d.toml"
    p.write_text('a = 1\nb = "x"\n')
    r = Reader(p)
    text, doc = r.read_toml()
    assert doc == {"a": 1, "b": "x"} and text == p.read_bytes()
    r.raise_problems()                       # nothing recorded: nothing raised
    with r.collecting():
        raise r.err("a", "must be a string, got 1", "a string")
    with r.collecting():
        raise errors.DependentCheck("a")     # depends on a: not reported again
    r.add("b", "unknown key", "a, c")
    with pytest.raises(Demo) as e:
        r.raise_problems()
    assert str(e.value) == (f"{p}: 2 problems:\n  a: must be a string, got 1 (allowed: a string)\n"
                            "  b: unknown key (allowed: a, c)")
    assert e.value.exit_status == 2
    with pytest.raises(ValueError):          # another error is not collected
        with r.collecting():
            raise ValueError("not a problem of the file")
    p.write_text("a = ")
    with pytest.raises(Demo, match="not valid TOML"):
        Reader(p).read_toml()
    with pytest.raises(Demo, match="cannot read the demo file"):
        Reader(tmp_path / "missing.toml").read_toml()
