"""Shared fixtures: the arm read from the project's URDF and one paper run reused by every module."""

from __future__ import annotations

import os

import pytest

# Tests monkeypatch the library in-process, which no digest of the sources sees: no test (nor any command a
# test starts) reads a result another computed, unless it turns the cache on itself (tests/test_result_cache.py).
os.environ["SMRAC_NO_RESULT_CACHE"] = "1"

from smrac.config import SimConfig
from smrac.robot.two_link import ArmGeometry, load_arm
from smrac.sim import RunResult, run
from smrac.system import build


@pytest.fixture(scope="session")
def arm() -> ArmGeometry:
    """l1, l2, m1, m2 as read from urdf/two_link.urdf."""
    return load_arm()


@pytest.fixture(scope="session")
def paper_run() -> RunResult:
    """The paper scenario with every default (60 s at dt = 1 ms), run once per session."""
    return run(build(SimConfig()))


@pytest.hookimpl(optionalhook=True)  # without pytest-xdist, a hook of no plugin's
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """``-n auto``: one worker more than pytest-xdist's own count (the physical cores with psutil, else the
    usable CPUs). A worker waiting on a browser, a subprocess, a compile lock or a real-time loop leaves
    its core idle, and the extra worker takes it: on this 2-core machine, with a cold numba cache, 3
    workers ran the suite in 4 min 54 s and 2 workers in 5 min 19 s, the same tree in successive runs,
    and used the same CPU (584 and 576 CPU-s). PYTEST_XDIST_AUTO_NUM_WORKERS, or ``-n logical`` or a
    number, keeps pytest-xdist's rule."""
    if config.option.numprocesses != "auto" or "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ:
        return None
    from xdist.plugin import pytest_xdist_auto_num_workers as xdist_count

    return int(xdist_count(config)) + 1


def pytest_configure(config: pytest.Config) -> None:
    # pytest-xdist's --dist loadfile hands out whole modules, by default the ones with the most tests first;
    # the order below (the slow modules first) packs the workers' loads better: a long module taken
    # last leaves the other workers idle (a 50 s tail measured on the suite).
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Modules with a test marked slow first, then the browser's, then the rest; each module's tests kept
    together and in order. The browser's software rendering run beside the first compiles slowed both
    (the Panda's drag took 126 s instead of 71 s)."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    browser = {item.path for item in items if item.get_closest_marker("browser") is not None}
    items.sort(key=lambda item: 1 if item.path in browser else 0 if item.path in slow else 2)  # stable
