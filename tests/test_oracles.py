"""The library holds no test oracles and no code that only tests call (issue 28, item 4): they live in
tests/support/oracles.py, built on the library's public names only.

Oracles: the former homes of the moved functions, and the oracle module's own imports (ast).
"""

from __future__ import annotations

import ast
import importlib
import pathlib

import pytest

from tests.support import oracles

_MOVED = [("smrac.step", "status_text"), ("smrac.urdf", "_load_arm_yourdfpy"), ("smrac.arm", "cartesian_dynamics"),
          ("smrac.mrac", "admittance_rhs"), ("smrac.stability", "pd_step_radius")]


@pytest.mark.parametrize(("module", "name"), _MOVED)
def test_a_moved_oracle_is_gone_from_the_library(module: str, name: str) -> None:
    library = importlib.import_module(module)
    assert not hasattr(library, name)
    assert name not in getattr(library, "__all__", ())
    assert hasattr(oracles, name.removeprefix("_"))


def test_the_oracles_use_only_public_names_of_the_library() -> None:
    tree = ast.parse(pathlib.Path(oracles.__file__).read_text(encoding="utf-8"))
    private = [f"{node.module}.{alias.name}" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
               for alias in node.names if alias.name.startswith("_") and (node.module or "").startswith("smrac")]
    assert private == []
