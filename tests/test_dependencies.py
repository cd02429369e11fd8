"""The dependency rules of DESIGN section 2, checked on the source and on a real import."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# package -> packages it must never import
FORBIDDEN = {
    "warehouse_env": {"predictors", "allocators", "benchmarks", "torch"},
    "predictors": {"allocators", "benchmarks"},
    "allocators": {"predictors", "benchmarks", "torch"},
}


def imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_dependencies__package_never_imports_what_design_forbids(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"{package} has no modules"
    offenders = {
        str(f.relative_to(ROOT)): sorted(imported_top_levels(f) & FORBIDDEN[package]) for f in files
    }
    assert {f: bad for f, bad in offenders.items() if bad} == {}


def test_dependencies__warehouse_env_imports_without_torch() -> None:
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('torch is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import warehouse_env, allocators\n"
        "from warehouse_env.sim.scenario import preset_scenario\n"
        "assert 'torch' not in sys.modules\n"
        "print('ok')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_packaging__pyproject_finds_every_package() -> None:
    """Every folder of Python modules is a package (has ``__init__.py``: setuptools' ``find``
    skips a folder without one, and a wheel would silently lack its modules) matched by
    pyproject's ``include`` patterns."""
    import fnmatch

    import tomllib

    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    patterns = find["find"]["include"]
    folders = {
        path.parent
        for top in ("warehouse_env", "predictors", "allocators", "benchmarks")
        for path in (ROOT / top).rglob("*.py")
    }
    assert (
        sorted(str(f.relative_to(ROOT)) for f in folders if not (f / "__init__.py").exists()) == []
    )
    packages = {".".join(f.relative_to(ROOT).parts) for f in folders}
    unmatched = {p for p in packages if not any(fnmatch.fnmatchcase(p, pat) for pat in patterns)}
    assert unmatched == set()
    assert not any(fnmatch.fnmatchcase("tests", pat) for pat in patterns)
