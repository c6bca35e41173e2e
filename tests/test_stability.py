"""The sampled PD loop's stability check against the arm it protects and against Jury's test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.layout import LOG_COLUMNS
from smrac.sim import run
from smrac.stability import MIN_RATE, check_pd_step, pd_step_matrix, slowest_rate
from smrac.step import OK, simulate
from smrac.system import build
from tests.support.oracles import pd_step_radius


def test_the_map_is_the_zero_order_hold_double_integrator() -> None:
    """Φ is the exact one-step map of ë = −K_p e − K_d ė with the acceleration held (closed form)."""
    kp, kd, dt = 400.0, 40.0, 1e-3
    e, v = 0.01, -0.2
    u = -kp * e - kd * v
    expected = np.array([e + v * dt + 0.5 * u * dt * dt, v + u * dt])
    np.testing.assert_allclose(pd_step_matrix(kp, kd, dt) @ [e, v], expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_radius_agrees_with_jury(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(400):
        dt = 10 ** rng.uniform(-4, -2)
        kp, kd = 10 ** rng.uniform(0, 7), 10 ** rng.uniform(-1, 4)
        a, b = kp * dt * dt, kd * dt
        jury = a > 0 and b < 2 and b > a / 2
        radius = pd_step_radius(kp, kd, dt)
        if abs(radius - 1.0) > 1e-6:  # away from the stability boundary the two must agree
            assert (radius < 1.0) == jury, (kp, kd, dt, radius)
            try:
                check_pd_step(kp, kd, dt)
                accepted = True
            except ConfigError:
                accepted = False
            assert accepted == (jury and slowest_rate(kp, kd) >= MIN_RATE)


def test_the_defaults_pass_and_a_huge_kp_is_refused() -> None:
    check_pd_step(400.0, 40.0, 1e-3)
    with pytest.raises(ConfigError, match=r"^kp = 1000000.0: with kd = 40 makes the arm's sampled PD loop unstable"):
        check_pd_step(1e6, 40.0, 1e-3)
    with pytest.raises(ConfigError, match=r"^kp = 1e-300: with kd = 40 makes the arm's loop too slow"):
        check_pd_step(1e-300, 40.0, 1e-3)
    check_pd_step(400.0, 40.0, 1e-300)  # a tiny step is stable: the check does not underflow


def test_the_check_predicts_the_real_arm() -> None:
    """Just inside the bound the closed loop runs; just outside it the arm leaves the box or blows up."""
    dt, kd = 1e-3, 40.0
    kp_edge = 2.0 * kd / dt  # K_d = ½ K_p dt
    check_pd_step(0.9 * kp_edge, kd, dt)
    with pytest.raises(ConfigError):
        check_pd_step(1.1 * kp_edge, kd, dt)
    inside = run(build(SimConfig(kp=0.9 * kp_edge, kd=kd, duration=3.0)))
    assert inside.summary.status == "ok"
    assert inside.summary.max_tracking_error < 1e-3  # the paper run's 0.81 mm
    # Outside, the same arm (the check bypassed on the compiled model) leaves x_r and diverges: without
    # torque limits, which would turn the divergence into a saturated oscillation the check is not about.
    system = build(SimConfig(duration=3.0, kd=kd))
    for factor, steps in ((1.5, 3000), (2.0, 3000)):
        log = np.empty((steps, len(LOG_COLUMNS)))
        model = system.model._replace(kp=factor * kp_edge, tau_max=(math.inf,) * len(system.model.tau_max))
        done, status = simulate(model, system.table, system.initial_state(), np.full((1, 2), np.nan), log)
        assert status != OK and done < steps, (factor, done)
