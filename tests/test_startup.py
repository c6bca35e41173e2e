"""What the fast commands import: nothing they do not use (benchmarks/bench_startup.py times them).

Each test runs a command in a fresh interpreter, through :func:`smrac.cli.main` as the ``smrac``
script does, and reads back the names in ``sys.modules`` when it is done. It checks which modules
were loaded, not how long they took, so it holds on a loaded machine too.

- ``smrac --help``: no numba (importing it and readying it for a first kernel take about a second)
  and none of the scene, plotting, solver, cluster or table stacks.
- ``smrac run --duration 0``: a run of no steps calls no kernel, so no numba either; the URDF is
  read with xml.etree, so neither yourdfpy nor trimesh (nor scipy.spatial, networkx under it).
- ``smrac certify``: the certificate calls compiled kernels and the CQLF is solved with cvxpy, so
  those two load (and what cvxpy imports: scipy, its solvers), and nothing else of the list; a repeat
  with the same inputs reads the figures from the result cache (smrac/_result_cache.py) and loads neither.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

_REPO = pathlib.Path(__file__).resolve().parent.parent

_PROBE = """
import contextlib, io, json, sys
from smrac.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""

#: Top-level packages no fast command needs: the dashboard's scene (viser, and yourdfpy with trimesh and
#: networkx under it), figures (matplotlib), sweeps' tables and clusters (pyarrow, dask), MuJoCo.
_SCENE_AND_FRIENDS = ("viser", "yourdfpy", "trimesh", "networkx", "matplotlib", "pyarrow", "dask", "distributed",
                      "mujoco")


def _modules(*argv: str, env: dict[str, str] | None = None) -> tuple[int, set[str]]:
    done = subprocess.run([sys.executable, "-c", _PROBE, *argv], cwd=_REPO, capture_output=True, text=True,
                          timeout=600, check=True, env=None if env is None else {**os.environ, **env})
    answer = json.loads(done.stdout.strip().splitlines()[-1])
    return answer["code"], set(answer["modules"])


def _loaded(modules: set[str], package: str) -> bool:
    return package in modules or any(name.startswith(package + ".") for name in modules)


def _absent(modules: set[str], packages: tuple[str, ...]) -> list[str]:
    """The names of ``packages`` that were loaded (should be none)."""
    return [p for p in packages if _loaded(modules, p)]


def test_help_loads_no_numba_and_no_heavy_stack() -> None:
    code, modules = _modules("--help")
    assert code == 0
    assert "smrac.cli" in modules and "argparse" in modules
    assert _absent(modules, ("numba", "llvmlite", "cvxpy", "scipy", *_SCENE_AND_FRIENDS)) == []


def test_a_run_of_no_steps_loads_no_kernel_and_no_mesh_stack() -> None:
    code, modules = _modules("run", "--duration", "0")
    assert code == 0
    assert {"smrac.urdf", "smrac.system", "smrac.sim", "xml.etree.ElementTree"} <= modules
    assert _absent(modules, ("numba", "llvmlite", "cvxpy", "scipy.spatial", *_SCENE_AND_FRIENDS)) == []


def test_certify_loads_numba_and_cvxpy_and_nothing_else_heavy() -> None:
    code, modules = _modules("certify")
    assert code == 0
    assert _loaded(modules, "numba") and _loaded(modules, "cvxpy")  # it needs both: kernels, the CQLF solve
    assert _absent(modules, _SCENE_AND_FRIENDS) == []


def test_a_repeated_certify_loads_neither_numba_nor_cvxpy(tmp_path: pathlib.Path) -> None:
    cache = {"SMRAC_NO_RESULT_CACHE": "0", "SMRAC_CACHE_DIR": str(tmp_path)}
    code, first = _modules("certify", env=cache)
    assert code == 0 and _loaded(first, "numba") and _loaded(first, "cvxpy")  # a miss computes
    code, modules = _modules("certify", env=cache)
    assert code == 0
    assert _absent(modules, ("numba", "llvmlite", "cvxpy", "scipy", *_SCENE_AND_FRIENDS)) == []


@pytest.mark.parametrize("package", ["smrac", "smrac.cli", "smrac.system", "smrac.sim", "smrac.certify.report"])
def test_importing_the_library_loads_no_numba(package: str) -> None:
    done = subprocess.run([sys.executable, "-c", f"import sys, {package}; print('numba' in sys.modules)"],
                          cwd=_REPO, capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "False"


_SWAP = """
import sys
import smrac.batch, smrac.step
from smrac.brake import stopping_point  # held by name in this module, as a test module holds a kernel
print("numba" in sys.modules, type(smrac.step.step).__name__, type(stopping_point).__name__)
print(stopping_point(0.5, 1.0, 10.0))
print("numba" in sys.modules, type(smrac.step.step).__name__, type(smrac.batch.step).__name__,
      type(stopping_point).__name__, smrac.batch.step is smrac.step.step)
"""


def test_the_first_kernel_call_puts_the_dispatchers_in_place() -> None:
    """Before a call every kernel is a LazyKernel; the first call of any makes them numba dispatchers,
    in their own module and wherever they were imported by name (so compiled callers see numba's)."""
    done = subprocess.run([sys.executable, "-c", _SWAP], cwd=_REPO, capture_output=True, text=True, timeout=600,
                          check=True)
    before, value, after = done.stdout.strip().splitlines()
    assert before == "False LazyKernel LazyKernel"
    assert float(value) == 0.5 + 1.0**2 / (2 * 10.0)
    assert after == "True CPUDispatcher CPUDispatcher CPUDispatcher True"


_HELD = """
import numba
import smrac.brake
held = {"filter": smrac.brake.filter_acceleration}  # a LazyKernel in a container: no swap reaches it


def make():
    fn = held["filter"]

    @numba.njit(cache=False)
    def drive(u):
        return fn(u, 0.0, 0.0, -1.0, 1.0, 10.0, 0.001)
    return drive


print(type(held["filter"]).__name__, make()(25.0) == smrac.brake.filter_acceleration.py_func(25.0, 0.0, 0.0, -1.0,
                                                                                             1.0, 10.0, 0.001))
"""


def test_a_kernel_numba_meets_before_the_swap_still_compiles_as_its_dispatcher() -> None:
    """Compiled code that reaches a LazyKernel by a way the swap does not cover (a closure over a container's
    item, compiled before any smrac kernel was called) types it as its dispatcher (``_numba_type_``)."""
    done = subprocess.run([sys.executable, "-c", _HELD], cwd=_REPO, capture_output=True, text=True, timeout=600,
                          check=True)
    assert done.stdout.strip() == "LazyKernel True"
