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


# --- the import graph of smrac/: no circle, no private name across modules, layers that point down ---


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


LIBRARY = {_module_name(path): path for path in (REPO / "smrac").rglob("*.py")}


def _import_edges(name: str, path: pathlib.Path) -> list[tuple[str, str | None, int]]:
    """(the smrac module ``name`` imports, the name it takes from it or None, the line) for every import in
    ``path``: at the top, inside a function or under ``if TYPE_CHECKING``; ``import smrac.x``,
    ``from smrac.x import y`` and the relative ``from . import y`` alike. ``from smrac import brake`` is
    an import of the module smrac.brake, not of the package."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    edges = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = alias.name
                while target and target not in LIBRARY:  # import smrac.robot.chain.x → smrac.robot.chain
                    target = target.rpartition(".")[0]
                if target:
                    edges.append((target, None, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            for alias in node.names:
                if f"{module}.{alias.name}" in LIBRARY:  # from smrac import brake: the module smrac.brake
                    edges.append((f"{module}.{alias.name}", None, node.lineno))
                elif module in LIBRARY:
                    edges.append((module, alias.name, node.lineno))
    return [(target, taken, line) for target, taken, line in edges if target != name]


IMPORTS = {name: _import_edges(name, path) for name, path in LIBRARY.items()}
GRAPH = {name: {target for target, _, _ in edges} for name, edges in IMPORTS.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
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
                    found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle() -> None:
    """The check below can fail: a three-module circle and a self-contained pair are found, a chain is not."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"e"}, "e": {"d", "a"}, "f": {"a"}}
    assert sorted(_cycles(graph)) == [["a", "b", "c"], ["d", "e"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_import_graph_sees_every_kind_of_import(tmp_path: pathlib.Path) -> None:
    """A function's lazy import, TYPE_CHECKING's, ``import smrac.x``, ``from smrac import x`` and a relative
    import are all edges, with the name each takes."""
    source = tmp_path / "probe.py"
    source.write_text("from typing import TYPE_CHECKING\n"
                      "import smrac.robot.chain\n"
                      "from smrac import brake\n"
                      "from . import _jit\n"
                      "from .step import MIN_DET_J\n"
                      "if TYPE_CHECKING:\n"
                      "    from smrac.config import SimConfig\n"
                      "def f():\n"
                      "    from smrac.certify.tracking import _hidden\n", encoding="utf-8")
    edges = {(target, taken) for target, taken, _ in _import_edges("smrac.probe", source)}
    assert edges == {("smrac.robot.chain", None), ("smrac.brake", None), ("smrac._jit", None),
                     ("smrac.step", "MIN_DET_J"), ("smrac.config", "SimConfig"), ("smrac.certify.tracking", "_hidden")}


def test_no_import_cycle_in_the_library() -> None:
    """No smrac module imports one that imports it back, directly or through others: imports inside functions
    and under TYPE_CHECKING count, since a circle that only a lazy import keeps working is still a circle."""
    cycles = _cycles(GRAPH)
    detail = [" ".join(f"{a} → {b};" for a in cycle for b in sorted(GRAPH[a] & set(cycle))) for cycle in cycles]
    assert cycles == [], detail


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_module_imports_a_private_name_of_another() -> None:
    """A name that starts with ``_`` is its module's own: another module that needs it gets a public name
    (private modules such as smrac._jit are the package's own, and importing them is fine)."""
    found = {(name, target, taken) for name, edges in IMPORTS.items() for target, taken, _ in edges
             if taken is not None and _private(taken)}
    assert sorted(found) == []


#: The layers of smrac/, lowest first. A module may import its own layer (the cycle check keeps that one
#: way) or a lower one, never a higher one. A new module is given its layer here.
LAYERS: tuple[tuple[str, frozenset[str]], ...] = (
    # What every layer reads: errors, text, files written whole, the compile helper, the state's index
    # arithmetic, the names of the controllers, and the compiled step's fixed parameters (smrac.model: a
    # NamedTuple of numbers and arrays that the math kernels take as their argument, as MuJoCo's functions
    # take an MjModel).
    ("foundations", frozenset({"smrac.errors", "smrac.text", "smrac._jit", "smrac.layout", "smrac.model",
                               "smrac.controller_names", "smrac._result_cache", "smrac.files"})),
    # Pure math: the arm and its URDF, a chain's dynamics, the reference models and partition, the CQLF, the
    # stability checks, the adaptation law, the torque law, the braking filter, the partition's certificate,
    # where the hand may be, the recorded forces.
    ("math", frozenset({"smrac.urdf", "smrac.arm", "smrac.robot", "smrac.robot.arms", "smrac.robot.catalog",
                        "smrac.robot.chain", "smrac.robot.two_link",
                        "smrac.robot.dynamics", "smrac.robot.meshes", "smrac._arrangement", "smrac.reference",
                        "smrac.cqlf", "smrac.stability", "smrac.mrac", "smrac.controller", "smrac.brake",
                        "smrac.certify", "smrac.certify.partition", "smrac.hand", "smrac.forces",
                        "smrac.observer"})),
    # The configuration, the step and its status, the plant model, and the figures of a log row.
    ("state and step", frozenset({"smrac.config", "smrac.step", "smrac.status", "smrac.plant", "smrac.metrics",
                                  "smrac.plant_step"})),
    # The build of a System from a configuration and the checks and certificates it runs: the workspace (the
    # IK, the box's cover and the two-link's singular band against the step's stop MIN_DET_J), the
    # end-effector certificates, the controllers' plans, and the reports on them.
    ("build", frozenset({"smrac.workspace", "smrac.posture", "smrac.certify.tracking", "smrac.certify.two_link",
                         "smrac.certify.chain",
                         "smrac.controllers", "smrac.lyapunov", "smrac.admittance_model", "smrac.arm_models",
                         "smrac.chain_setup", "smrac.arm_setup",
                         "smrac.system", "smrac.certify.verdict", "smrac.certify.report"})),
    # The loops that run a System: offline, batched, swept, distributed, searched, compared, in real time
    # (with its commands, snapshots, recorder and pacing), on MuJoCo; and what they write.
    ("loops", frozenset({"smrac.sim", "smrac.csv_log", "smrac.batch", "smrac.sweep", "smrac.distributed",
                         "smrac._dask_worker",
                         "smrac.memory", "smrac.results", "smrac.maps", "smrac.compare", "smrac.worst",
                         "smrac.figures", "smrac.bench", "smrac.mujoco_plant", "smrac.realtime",
                         "smrac.realtime_controller", "smrac._realtime_bound", "smrac.commands", "smrac.snapshot",
                         "smrac.recorder", "smrac.ringlog", "smrac.pacing", "smrac.warmup",
                         "smrac._franka_sim_server", "smrac.identify"})),
    # The faces: the command line, what it shares with the dashboard (app/, above all of smrac/), and the
    # package's front door, smrac/__init__.py, which re-exports from every layer.
    ("faces", frozenset({"smrac", "smrac.__main__", "smrac.faces", "smrac.cli", "smrac.cli._axes",
                         "smrac.cli._certify_cache", "smrac.cli._commands", "smrac.cli._compare",
                         "smrac.cli._dashboard", "smrac.cli._flags", "smrac.cli._output", "smrac.cli._sweep",
                         "smrac.cli._worst", "smrac.cli._paths", "smrac.cli._franka", "smrac.cli._franka_sim",
                         "smrac.cli._identify"})),
)
LAYER_OF = {module: rank for rank, (_, members) in enumerate(LAYERS) for module in members}


def test_every_module_has_a_layer() -> None:
    assert sorted(LIBRARY.keys() - LAYER_OF.keys()) == [], "give each a layer in LAYERS"


def _back_arrows(graph: dict[str, set[str]], layer_of: dict[str, int]) -> list[tuple[str, str]]:
    return sorted((name, target) for name, targets in graph.items() for target in targets
                  if name in layer_of and target in layer_of and layer_of[target] > layer_of[name])


def test_the_layer_check_finds_a_back_arrow() -> None:
    assert _back_arrows({"low": {"high"}, "high": {"low"}, "mid": {"low"}}, {"low": 0, "mid": 1, "high": 2}) == [
        ("low", "high")]


def test_no_module_imports_a_higher_layer() -> None:
    """Layers point down (STYLE.md, habit 1): no import, lazy or not, climbs from a module to a higher layer."""
    back = [f"{name} ({LAYERS[LAYER_OF[name]][0]}) → {target} ({LAYERS[LAYER_OF[target]][0]})"
            for name, target in _back_arrows(GRAPH, LAYER_OF)]
    assert back == []


#: A module holds one job in at most this many lines (STYLE.md; issue 28).
MAX_LINES = 400

#: The modules still longer, each with the ceiling it may not pass (its length when the rule came) and what it
#: holds. Split one and lower its ceiling, or delete its entry once it is within MAX_LINES; no new entry.
LONG_MODULES = {
    "smrac/realtime.py": (688, "the live loop's thread, its commands' handling, compile and warm-up"),
    "smrac/robot/dynamics.py": (633, "a chain's compiled kinematics and dynamics (RNEA, CRBA, ABA) and wrappers"),
    "smrac/worst.py": (465, "the worst-force search: its space, the optimiser and the report"),
    "app/_guard.py": (493, "what the dashboard accepts from a client: every field's check and its message"),
    "smrac/robot/chain.py": (484, "a chain read from its URDF: the walk, the lumping and the checks"),
    "smrac/step.py": (461, "the compiled step: force, sensor, admittance, torque, actuators, plant, log"),
    "smrac/bench.py": (447, "the benchmarks' runners: step speed, pinocchio, the controller object's latency"),
    "smrac/config.py": (435, "SimConfig: every field with its flag, unit, default and check"),
    "smrac/sweep.py": (423, "a sweep's grid, its runners (threads or Dask) and its table"),
}


def _lengths() -> dict[str, int]:
    return {str(path.relative_to(REPO)): len(path.read_text(encoding="utf-8").splitlines())
            for folder in ("smrac", "app") for path in sorted((REPO / folder).rglob("*.py"))}


def _too_long(lengths: dict[str, int], allowed: dict[str, tuple[int, str]]) -> dict[str, int]:
    return {path: n for path, n in lengths.items() if n > allowed.get(path, (MAX_LINES, ""))[0]}


def test_the_length_check_finds_a_long_module() -> None:
    assert _too_long({"a.py": 401, "b.py": 400, "c.py": 500, "d.py": 501}, {"c.py": (500, ""), "d.py": (500, "")}) == {
        "a.py": 401, "d.py": 501}


def test_no_module_is_longer_than_its_ceiling() -> None:
    """A module over MAX_LINES lines must be in LONG_MODULES, and none there may grow past its ceiling."""
    assert _too_long(_lengths(), LONG_MODULES) == {}


def test_every_long_module_entry_is_still_needed() -> None:
    """An entry whose module is now within MAX_LINES (or gone) is deleted, so that the list only shrinks."""
    lengths = _lengths()
    assert sorted(path for path in LONG_MODULES if lengths.get(path, 0) <= MAX_LINES) == []
