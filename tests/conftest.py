"""Shared fixtures: the arm read from the project's URDF and one paper run reused by every module."""

from __future__ import annotations

import pytest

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
