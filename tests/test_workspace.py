"""The safety box against the arm's singular set, decided in closed form and checked by brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot.two_link import ArmGeometry
from smrac.step import MIN_DET_J
from smrac.system import build
from smrac.workspace import box_reaches_singular, singular_band


def _min_det_j_on_box(arm: ArmGeometry, x_d: tuple[float, float], limit: float, n: int = 801) -> float:
    """min |det J| = l1 l2 |sin q2| over a fine grid of the box, q2 from the law of cosines."""
    xs = np.linspace(x_d[0] - limit, x_d[0] + limit, n)
    ys = np.linspace(x_d[1] - limit, x_d[1] + limit, n)
    X, Y = np.meshgrid(xs, ys)
    c2 = (X**2 + Y**2 - arm.l1**2 - arm.l2**2) / (2.0 * arm.l1 * arm.l2)
    c2 = np.clip(c2, -1.0, 1.0)
    return float((arm.l1 * arm.l2 * np.sqrt(1.0 - c2**2)).min())


def test_the_band_is_where_det_j_is_small(arm: ArmGeometry) -> None:
    low, high = singular_band(arm)
    for r in (low + 1e-6, 0.5 * (low + high), high - 1e-6):
        c2 = (r * r - arm.l1**2 - arm.l2**2) / (2.0 * arm.l1 * arm.l2)
        assert arm.l1 * arm.l2 * math.sqrt(1.0 - c2 * c2) < MIN_DET_J
    c2 = ((high + 1e-6) ** 2 - arm.l1**2 - arm.l2**2) / (2.0 * arm.l1 * arm.l2)
    assert arm.l1 * arm.l2 * math.sqrt(1.0 - c2 * c2) > MIN_DET_J


def test_box_check_agrees_with_a_grid_of_the_box(arm: ArmGeometry) -> None:
    rng = np.random.default_rng(11)
    agree = tried = 0
    outcomes: set[bool] = set()
    for _ in range(60):
        x_d = (float(rng.uniform(-0.8, 0.8)), float(rng.uniform(-0.8, 0.8)))
        # Half of the boxes are sized to end near the base, where the decision is close.
        near = math.hypot(*x_d)
        limit = float(rng.uniform(0.3, 1.2) * near if rng.random() < 0.5 else rng.uniform(0.02, 0.9))
        corner = max(math.hypot(x_d[0] + sx * limit, x_d[1] + sy * limit) for sx in (-1, 1) for sy in (-1, 1))
        if corner > arm.reach:
            continue  # such a box is refused outright (beyond the reach)
        grid = _min_det_j_on_box(arm, x_d, limit) < MIN_DET_J
        exact = box_reaches_singular(x_d, limit, arm)
        outcomes.add(exact)
        if exact != grid:  # only within a grid cell of a band's edge
            step = 2.0 * limit / 800
            nearest = math.hypot(*(min(max(0.0, c - limit), c + limit) for c in x_d))
            assert abs(nearest - singular_band(arm)[1]) < step or arm.reach - corner < step, (x_d, limit)
        else:
            agree += 1
        tried += 1
    assert tried >= 30 and agree >= tried - 2
    assert outcomes == {True, False}  # both kinds of box were tried


def test_the_paper_box_warns_and_refuse_rejects_it() -> None:
    system = build(SimConfig())
    assert len(system.warnings) == 1
    assert "singular point (the base" in system.warnings[0]
    with pytest.raises(ConfigError, match=r"^limit = 1.0: puts the arm's singular point \(the base"):
        build(SimConfig(singular_box="refuse"))
    clear = build(SimConfig(x_d=(0.0, 1.0), limit=0.5, singular_box="refuse"))
    assert clear.warnings == ()
