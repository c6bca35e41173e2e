"""The controllers' names and what each one is, in a leaf that imports nothing of smrac.

:mod:`smrac.config` validates a name against :data:`CONTROLLERS` without importing the
controllers themselves (:mod:`smrac.controllers`, which reads the configuration), so the
imports point one way.
"""

from __future__ import annotations

import typing
from typing import Literal

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "ControllerName"]

ControllerName = Literal["paper", "velocity", "certified", "compliant", "stiff", "clamp", "cbf"]
#: Each controller's one-line description (the faces show them).
CONTROLLERS: dict[str, str] = {
    "paper": "the paper's SMRAC, surface on position only",
    "velocity": "SMRAC with the certified velocity-aware partition, no output filter",
    "certified": "SMRAC, certified partition, braking filter on the plant (hedged), inner-loop margin",
    "compliant": "a fixed admittance M = 1, D = 9, K = 5 (unsafe but transparent)",
    "stiff": "a fixed admittance K = 20, D = 25 everywhere",
    "clamp": "the compliant admittance with x_r clipped to the box",
    "cbf": "the compliant admittance with the braking filter and no switching",
}
CONTROLLER_NAMES: tuple[ControllerName, ...] = typing.get_args(ControllerName)
