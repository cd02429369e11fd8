"""The package's architecture, checked on the source: no import cycles, modules that fit a sitting.

The import graph is read with ``ast`` from every module of the four packages, counting every
import: at module level, inside functions and under ``TYPE_CHECKING`` (a cycle there still
couples the two modules). An import names the most specific first-party module it reaches
(``from warehouse_env.sim import metrics`` names ``warehouse_env.sim.metrics``). The one cycle
allowed is a registry and its members: imports inside functions from a ``registry`` module to
a module of its own package (the lazy load of its built-in members, which import the registry
to register) and from such a module to its registry (a member type that looks a saved object up
by name, as ``Predictor.load``) are left out; every other import counts.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("warehouse_env", "predictors", "allocators", "benchmarks")
MAX_MODULE_LINES = 500


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the packages by its dotted name (a package by its ``__init__``)."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _imported_names(module: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        package = package[: len(package) - node.level + 1]
        base = ".".join([*package, base] if base else package)
    return [base] + [f"{base}.{alias.name}" for alias in node.names]


def _function_level(tree: ast.Module) -> set[int]:
    """ids of the import nodes that sit inside a function body."""
    inner: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            inner.update(
                id(sub) for sub in ast.walk(node) if isinstance(sub, ast.Import | ast.ImportFrom)
            )
    return inner


def _is_registry(module: str) -> bool:
    return module.rsplit(".", 1)[-1] == "registry"


def _registry_pair(module: str, name: str) -> bool:
    """A registry and a module of its own top-level package, either way round."""
    same_package = module.split(".")[0] == name.split(".")[0]
    return same_package and (_is_registry(module) or _is_registry(name))


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the first-party modules it imports (see the module docstring for the rules)."""
    modules = module_files(root)
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        lazy = _function_level(tree)
        targets: set[str] = set()
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            for name in _imported_names(module, path, node):
                while name and name not in modules:
                    name = name.rpartition(".")[0]
                if (
                    name
                    and name != module
                    and not (id(node) in lazy and _registry_pair(module, name))
                ):
                    targets.add(name)
        graph[module] = targets
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(start: str) -> None:
        # Iterative Tarjan: (node, iterator over its targets).
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, targets = work[-1]
            for target in targets:
                if target not in index:
                    index[target] = low[target] = len(index)
                    stack.append(target)
                    on_stack.add(target)
                    work.append((target, iter(sorted(graph.get(target, ())))))
                    break
                if target in on_stack:
                    low[node] = min(low[node], index[target])
            else:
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
                        components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(components)


def test_find_cycles__finds_a_three_cycle_and_ignores_a_chain() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert find_cycles(graph) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_import_graph__resolves_relative_and_module_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "warehouse_env"
    (pkg / "sim").mkdir(parents=True)
    for other in PACKAGES[1:]:
        (tmp_path / other).mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "sim" / "__init__.py").write_text("")
    (pkg / "sim" / "a.py").write_text("from . import b\nfrom warehouse_env.sim.b import X\n")
    (pkg / "sim" / "b.py").write_text("def f():\n    from warehouse_env.sim import a\n")
    graph = import_graph(tmp_path)
    assert graph["warehouse_env.sim.a"] == {"warehouse_env.sim", "warehouse_env.sim.b"}
    # an import inside a function counts (only a registry's lazy loads are left out)
    assert graph["warehouse_env.sim.b"] == {"warehouse_env.sim", "warehouse_env.sim.a"}
    assert find_cycles(graph) == [["warehouse_env.sim.a", "warehouse_env.sim.b"]]


def test_architecture__no_import_cycle_between_modules() -> None:
    assert find_cycles(import_graph()) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_architecture__modules_fit_a_sitting(package: str) -> None:
    long = {
        str(path.relative_to(ROOT)): n
        for name, path in module_files().items()
        if name.split(".")[0] == package
        and (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}, f"modules over {MAX_MODULE_LINES} lines: split them by responsibility"


def test_import_graph__type_checking_counts_and_the_registry_exception_stays_in_its_package(
    tmp_path: Path,
) -> None:
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    alloc = tmp_path / "allocators"
    (alloc / "registry.py").write_text("def load():\n    from allocators import member\n")
    (alloc / "member.py").write_text("from allocators.registry import load\n")
    (alloc / "typed.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from allocators import other\n"
    )
    (alloc / "other.py").write_text("from allocators import typed\n")
    bench = tmp_path / "benchmarks"
    (bench / "uses.py").write_text("def f():\n    from allocators import registry\n")
    graph = import_graph(tmp_path)
    assert graph["allocators.registry"] == set()  # the lazy load of its member: left out
    assert graph["allocators.member"] == {"allocators.registry"}
    assert graph["benchmarks.uses"] == {"allocators", "allocators.registry"}  # counted
    assert find_cycles(graph) == [["allocators.other", "allocators.typed"]]
