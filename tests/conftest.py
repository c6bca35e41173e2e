"""Shared fixtures: the arm read from the project's URDF and one paper run reused by every module."""

from __future__ import annotations

import os

import pytest

# Tests monkeypatch the library in-process, which no digest of the sources sees: no test (nor any command a
# test starts) reads a result another computed, unless it turns the cache on itself (tests/test_result_cache.py).
os.environ["SMRAC_NO_RESULT_CACHE"] = "1"

from smrac.config import SimConfig
from smrac.sim import RunResult, run
from smrac.system import build
from smrac.urdf import ArmGeometry, load_arm


@pytest.fixture(scope="session")
def arm() -> ArmGeometry:
    """l1, l2, m1, m2 as read from urdf/two_link.urdf."""
    return load_arm()


@pytest.fixture(scope="session")
def paper_run() -> RunResult:
    """The paper scenario with every default (60 s at dt = 1 ms), run once per session."""
    return run(build(SimConfig()))
