"""The house rules, checked: dependencies run one way (config -> lti -> synth -> sim / identify -> pipeline ->
report), no import circle, the library never imports the CLI, and the public surface is documented."""

from __future__ import annotations

import ast
import functools
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import indihinf

PACKAGE = Path(indihinf.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@functools.cache
def _imports() -> dict[str, set[str]]:
    """Module -> the indihinf modules it imports anywhere (module level, inside functions and under
    ``TYPE_CHECKING``: a lazy or annotation-only import is a dependency all the same)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # the module itself (its __init__ runs) and any submodule named
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            found |= {t for t in targets if t in modules and t != name}
        graph[name] = found
    return graph


def _third_party(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_import_graph_has_no_circle():
    graph = _imports()
    assert len(graph) > 30  # the walk found the package, not an empty folder
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


# layer -> the layers it must not import (the pipeline's order, read left to right)
FORBIDDEN = {
    "indihinf.config": ("indihinf.lti", "indihinf.synth", "indihinf.sim", "indihinf.identify", "indihinf.pipeline",
                        "indihinf.report"),
    "indihinf.lti": ("indihinf.synth", "indihinf.sim", "indihinf.identify", "indihinf.pipeline", "indihinf.report"),
    "indihinf.synth": ("indihinf.sim", "indihinf.identify", "indihinf.pipeline", "indihinf.report"),
    "indihinf.sim": ("indihinf.pipeline", "indihinf.report"),
    "indihinf.identify": ("indihinf.synth", "indihinf.pipeline", "indihinf.report"),
    "indihinf.export": ("indihinf.pipeline", "indihinf.report"),
    "indihinf.report": ("indihinf.pipeline",),
}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_dependencies_run_one_way(layer):
    graph = _imports()
    wrong = sorted(f"{m} imports {t}" for m, targets in graph.items() if m == layer or m.startswith(layer + ".")
                   for t in targets if t.startswith(FORBIDDEN[layer]))
    assert not wrong, wrong


def test_the_library_never_imports_the_cli():
    offenders = sorted(_module_name(p) for p in PACKAGE.rglob("*.py") if {"typer", "indihinf_cli"} & _third_party(p))
    assert not offenders, offenders


def test_importing_the_model_layer_loads_no_synthesis():
    code = ("import sys, indihinf.lti.loops, indihinf.lti.analysis; "
            "print(sorted(m for m in sys.modules if m.startswith(('indihinf.synth', 'indihinf.sim', 'cvxpy'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", out


def test_version_and_surface():
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", indihinf.__version__)
    assert 10 <= len(indihinf.__all__) <= 25
    for name in indihinf.__all__:
        assert getattr(indihinf, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        indihinf.nonexistent  # noqa: B018


def _documented_parameters(doc: str) -> set[str]:
    """Parameter names of a numpydoc ``Parameters`` section (``name : type`` lines)."""
    match = re.search(r"Parameters\n\s*-{3,}\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-{3,}|\Z)", doc, re.S)
    if not match:
        return set()
    names = set()
    for line in match.group(1).splitlines():
        m = re.match(r"\s{0,8}(\*{0,2}[A-Za-z_][A-Za-z_0-9]*(?:\s*,\s*[A-Za-z_][A-Za-z_0-9]*)*)\s*:", line)
        if m:
            names |= {n.strip().lstrip("*") for n in m.group(1).split(",")}
    return names


def _public_callables():
    for name in indihinf.__all__:
        if name == "__version__":
            continue
        obj = getattr(indihinf, name)
        if inspect.isclass(obj) and issubclass(obj, Exception):
            continue
        yield name, obj


@pytest.mark.parametrize("name", [n for n, _ in _public_callables()])
def test_every_public_name_documents_its_parameters(name):
    obj = getattr(indihinf, name)
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{name} has no docstring"
    params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
    if params:
        missing = set(params) - _documented_parameters(doc)
        assert not missing, f"{name}: parameters not documented: {sorted(missing)}"


def test_the_docstring_checker_catches_an_undocumented_parameter():
    def f(a, b):
        """Do it.

        Parameters
        ----------
        a : int
            The first.

        Returns
        -------
        int
        """

    assert _documented_parameters(inspect.getdoc(f)) == {"a"}


@pytest.mark.parametrize("name", [n for n, _ in _public_callables()])
def test_docstring_examples_run(name, monkeypatch):
    import doctest

    monkeypatch.chdir(PACKAGE.parent)  # the examples name configs/ relative to the repository
    obj = getattr(indihinf, name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in doctest.DocTestFinder(recurse=False).find(obj, name, globs={"indihinf": indihinf}):
        test.globs.update(vars(inspect.getmodule(obj)))
        runner.run(test)
    assert runner.failures == 0, f"{name}: {runner.failures} failing example(s) (run pytest -s to see them)"
