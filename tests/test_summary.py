"""The run summary: running maxima over chunks equal the same figures computed on the whole log."""

from __future__ import annotations

import numpy as np

from smrac.layout import COL
from smrac.sim import RunResult, SummaryAccumulator


def test_tracking_errors_at_the_same_instant_and_against_the_command(paper_run: RunResult) -> None:
    log = paper_run.log
    xr = log[:, [COL["xr_x"], COL["xr_y"]]]
    ee = log[:, [COL["ee_x"], COL["ee_y"]]]
    same_instant = np.hypot(*(xr - ee).T).max()
    command = np.hypot(*(xr[1:] - ee[:-1]).T).max()  # x_r(t + dt), commanded over [t, t + dt]
    cfg = paper_run.system.config
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.choice(np.arange(1, log.shape[0]), size=40, replace=False))
    acc = SummaryAccumulator(cfg.limit, cfg.threshold, cfg.x_d, tau_max=paper_run.system.model.joint_limits)
    for chunk in np.split(log, cuts):
        acc.add(chunk)
    summary = acc.summary(1.0, sim_time=paper_run.summary.sim_time)
    assert not np.isnan(summary.max_tracking_error) and not np.isnan(summary.max_command_error)
    assert summary.max_tracking_error == same_instant
    assert summary.max_command_error == command
    assert summary == paper_run.summary.__class__(**{**paper_run.summary.as_dict(), "wall_time": 1.0,
                                                      "realtime_factor": summary.realtime_factor})
    # The arm leads x_r by a step: at the same instant the error is mostly |ẋ_r| dt.
    speed = np.hypot(log[:, COL["d2_x"]], log[:, COL["d2_y"]]).max()
    assert summary.max_command_error < summary.max_tracking_error <= speed * cfg.dt + summary.max_command_error


def test_the_summary_measures_the_partitions_own_switching_variable() -> None:
    """With a velocity term the surface is |Δ_m1 + c Δ_m2| = (1−φ)L: σ, not Δ_m1, is what switches."""
    from smrac.config import SimConfig
    from smrac.sim import run
    from smrac.system import build

    config = SimConfig(velocity_gain=0.1, duration=20.0)
    result = run(build(config))
    sigma = [result.column(f"dm1_{ax}") + 0.1 * result.column(f"dm2_{ax}") for ax in "xy"]
    expected = max(float(np.abs(s).max()) for s in sigma) - config.threshold
    assert not np.isnan(expected)
    assert result.summary.switching_excess == max(0.0, expected)
    assert result.summary.switching_excess != result.summary.ref_violation
    # Model 2 is active exactly where |σ| > threshold: the regions follow σ.
    for s, ax in zip(sigma, "xy", strict=True):
        np.testing.assert_array_equal(result.column(f"region_{ax}") == 2.0, np.abs(s) > config.threshold)
