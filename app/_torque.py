"""Per-joint torque bars: the commanded |τ_j| against τ_max,j, red while the actuator saturates."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import viser

__all__ = ["TorqueBars", "bar_states"]


def bar_states(tau: Sequence[float] | np.ndarray | None, applied: Sequence[float] | np.ndarray | None,
               limits: Sequence[float]) -> list[tuple[float, str, str]]:
    """Per joint: (bar value 0–100, colour, label). The value is 100·|τ_cmd|/τ_max (capped at 100; 0 with no
    finite limit), red while the applied torque is not the commanded one (saturated), green otherwise."""
    out = []
    for j, limit in enumerate(limits):
        cmd = 0.0 if tau is None else float(tau[j])
        app = cmd if applied is None else float(applied[j])
        ratio = abs(cmd) / limit if math.isfinite(limit) and limit > 0.0 else 0.0
        saturated = app != cmd
        label = (f"τ{j + 1}: {cmd:+.1f} N·m of ±{limit:g}" + (f" (saturated: {app:+.1f} applied)" if saturated else ""))
        out.append((min(100.0, 100.0 * ratio), "red" if saturated else "green", label))
    return out


class TorqueBars:
    """One markdown label and one progress bar per joint, in the current GUI folder."""

    def __init__(self, gui: viser.GuiApi, limits: Sequence[float]) -> None:
        self._labels = []
        self._bars = []
        for value, color, label in bar_states(None, None, limits):
            self._labels.append(gui.add_markdown(label))
            self._bars.append(gui.add_progress_bar(value, color=color))  # type: ignore[arg-type]

    def update(self, tau: np.ndarray | None, applied: np.ndarray | None, limits: Sequence[float]) -> None:
        for state, label, bar in zip(bar_states(tau, applied, limits), self._labels, self._bars, strict=False):
            value, color, text = state
            label.content = text
            bar.value = value  # type: ignore[misc]
            bar.color = color  # type: ignore[assignment]
