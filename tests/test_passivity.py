"""The human port's energy (issue 27, item 4): E_in = Σ F_kᵀ (x_k+1 − x_k) and the passivity deficit
max(0, −min E_in), folded from a log as the comparison and the sweep fold it, against closed forms on logs
whose energy is known, and the same figures in every face's summary."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from smrac.config import SimConfig
from smrac.layout import layout
from smrac.metrics import figures, fold_log, new_accumulator
from smrac.sim import run
from smrac.system import build


def _log(f: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """A two-link log whose force and end-effector columns are ``f`` and ``ee`` (rows, 2), zero elsewhere."""
    lay = layout(2, 2)
    log = np.zeros((f.shape[0], len(lay.LOG_COLUMNS)))
    for a, ax in enumerate("xy"):
        log[:, lay.COL[f"f_{ax}"]] = f[:, a]
        log[:, lay.COL[f"ee_{ax}"]] = ee[:, a]
    return log


def _fold(log: np.ndarray) -> dict[str, float]:
    acc = new_accumulator()
    fold_log(acc, log, 2, 2, (0.0, 0.0, 0.0), 1.0, (np.inf, np.inf))
    return figures(acc, 1.0, 0.001)


def test_a_spring_that_returns_what_it_stored_is_passive_and_one_that_pushes_back_more_is_not() -> None:
    """A held push of 2 N along x moves the point 0.3 m out (0.6 J in), then the point comes back 0.3 m under
    the same push (−0.6 J): E_in returns to 0 and never goes below it, deficit 0. Pushed back 0.5 m, the port
    gave back 0.4 J more than it received: the deficit is 0.4 J, to rounding."""
    n = 200
    out = np.linspace(0.0, 0.3, n)
    f = np.column_stack([np.full(2 * n, 2.0), np.zeros(2 * n)])
    there_and_back = np.column_stack([np.concatenate([out, out[::-1]]), np.zeros(2 * n)])
    got = _fold(_log(f, there_and_back))
    assert got["energy_in"] == pytest.approx(0.0, abs=1e-12)
    assert got["passivity_deficit"] == pytest.approx(0.0, abs=1e-12)
    back = np.linspace(0.3, -0.2, n)
    beyond = np.column_stack([np.concatenate([out, back]), np.zeros(2 * n)])
    got = _fold(_log(f, beyond))
    assert got["energy_in"] == pytest.approx(2.0 * -0.2, rel=1e-12)
    assert got["passivity_deficit"] == pytest.approx(0.4, rel=1e-12)


def test_the_work_is_the_held_force_over_the_steps_displacement() -> None:
    """Row k's force acts over step k: a force that changes at every row against a path that does too,
    summed by hand in exact arithmetic order."""
    rng = np.random.default_rng(4)
    f, ee = rng.normal(size=(50, 2)), np.cumsum(rng.normal(size=(50, 2)), axis=0)
    want = 0.0
    least = 0.0
    for k in range(49):
        want += float(f[k] @ (ee[k + 1] - ee[k]))
        least = min(least, want)
    got = _fold(_log(f, ee))
    assert got["energy_in"] == pytest.approx(want, rel=1e-12)
    assert got["passivity_deficit"] == pytest.approx(-least, rel=1e-12)


def test_every_face_reports_the_same_figures(capsys: pytest.CaptureFixture[str]) -> None:
    """A run's summary (folded chunk by chunk), the comparison's fold of its whole log and `smrac run --json`
    agree; on the paper run the human delivers energy and the arm never gives back more."""
    from smrac import cli

    config = dataclasses.replace(SimConfig(), duration=5.0)
    result = run(build(config))
    whole = _fold_result(result)
    assert result.summary.energy_in == pytest.approx(whole["energy_in"], rel=1e-9)
    assert result.summary.passivity_deficit == pytest.approx(whole["passivity_deficit"], abs=1e-12)
    assert result.summary.energy_in > 1.0
    cli.main(["run", "--duration", "5", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert data["energy_in"] == pytest.approx(result.summary.energy_in, rel=1e-12)
    assert data["passivity_deficit"] == result.summary.passivity_deficit


def _fold_result(result: object) -> dict[str, float]:
    acc = new_accumulator()
    system = result.system  # type: ignore[attr-defined]
    m = system.model
    fold_log(acc, result.log, m.n_joints, m.n_axes, (m.xd_x, m.xd_y, m.xd_z), system.config.limit,  # type: ignore[attr-defined]
             m.tau_max)
    return figures(acc, system.config.limit, system.config.dt)
