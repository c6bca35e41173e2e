"""The run's figures show what their titles name: the band between the threshold and ±L and a violation of a
few millimetres in a zoom of their own, a legend on every axis, and every joint's torque limit on an arm
whose limits differ by 7× (the Panda's 87 and 12 N·m)."""

from __future__ import annotations

import pathlib
from typing import Any

import pytest

from smrac import figures
from smrac.config import SimConfig
from smrac.robot.catalog import resolve_arm
from smrac.sim import run
from smrac.system import build


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch, tmp_path: pathlib.Path) -> dict[str, Any]:
    """write_figures with the figures kept (by name) instead of closed."""
    kept: dict[str, Any] = {}

    def keep(fig: Any, path: pathlib.Path) -> pathlib.Path:
        kept[path.name] = fig
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return kept


def test_the_paper_runs_admittance_figure_zooms_on_its_violation(drawn: dict[str, Any],
                                                                 tmp_path: pathlib.Path) -> None:
    result = run(build(SimConfig()))
    figures.write_figures(result, tmp_path)
    axes = [ax for ax in drawn["admittance.png"].axes if ax.get_label() != "<colorbar>" and ax.get_legend()]
    assert len(axes) == 2  # x and y, each with its own legend
    insets = [child for ax in axes for child in ax.child_axes]
    assert insets, "φ = 0.002 puts the threshold 2 mm inside L: the band needs a zoom"
    peak_mm = result.summary.violation * 1e3
    assert any(f"{peak_mm:+.1f} mm" in inset.get_title() for inset in insets)
    lo, hi = insets[0].get_ylim()
    assert hi - lo < 0.1 * result.system.config.limit  # a zoom, not the whole axis again
    assert all(ax.get_legend() is not None for ax in drawn["gains.png"].axes)


def test_every_joints_limit_is_drawn_on_the_pandas_torques(drawn: dict[str, Any], tmp_path: pathlib.Path) -> None:
    source = resolve_arm("panda")
    result = run(build(SimConfig(arm="panda", x_d=source.x_d, limit=source.limit, duration=0.5)))
    figures.write_figures(result, tmp_path)
    panels = drawn["torques.png"].axes
    labels = [line.get_label() for ax in panels for line in ax.get_lines()]
    assert sum(label.startswith("τ_") for label in labels) == 7
    assert all(any(line.get_label() == "±τ_max (every joint)" for line in ax.get_lines()) for ax in panels)
    for ax in panels:  # the data are fractions of the limits, so the ±1 lines bound them
        for line in ax.get_lines():
            if line.get_label().startswith("τ_"):
                assert abs(line.get_ydata()).max() <= 1.0 + 1e-12
