"""The linter and the type checker are part of the test command."""

from __future__ import annotations

import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)


def test_ruff_is_clean() -> None:
    if shutil.which("ruff") is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    proc = _run("ruff", "check", ".")
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
def test_mypy_is_clean() -> None:
    proc = _run(sys.executable, "-m", "mypy")  # files and options from pyproject.toml
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout


def test_library_never_imports_viser() -> None:
    """Layers point one way: smrac/ is below app/ and knows nothing of the dashboard."""
    offenders = [
        str(path.relative_to(REPO))
        for path in (REPO / "smrac").rglob("*.py")
        if any(word in path.read_text(encoding="utf-8") for word in ("import viser", "from viser",
                                                                       "import app", "from app"))
    ]
    assert offenders == []


def _imports(path: pathlib.Path) -> set[str]:
    """The modules ``path`` imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def test_no_face_imports_a_private_module_of_another() -> None:
    """The dashboard (app/) takes what it shares with the command line from public smrac modules
    (smrac.faces), never from smrac.cli's private ones."""
    offenders = {str(path.relative_to(REPO)): sorted(m for m in _imports(path) if m.startswith("smrac.cli._"))
                 for path in (REPO / "app").rglob("*.py")}
    assert {path: found for path, found in offenders.items() if found} == {}


def test_no_two_dashboard_modules_import_each_other() -> None:
    """Within app/ the imports point one way: no module imports one that imports it back (the charts and the
    phase plane share their inputs through app._plot_inputs)."""
    modules = {".".join(path.relative_to(REPO).with_suffix("").parts): path for path in (REPO / "app").rglob("*.py")}
    graph = {name: _imports(path) & modules.keys() for name, path in modules.items()}
    mutual = sorted((a, b) for a, deps in graph.items() for b in deps if a < b and a in graph[b])
    assert mutual == []
