"""The band near the two-link's base (issue 24, item 2; docs/safety.md, section 8).

The certified controller's torque bound (eq. T6) was taken over |x| ≥ r_floor (the runtime stop's singular
band plus FILTER_SINGULAR_CLEARANCE) while the braking filter's walls let the arm go through the base: with
``--f-max 5 --accel-limit 2 --brake-decel 2 --speed-limit 0.5`` certify said "holds" (0.647 τ_max) and a
5 N push past the base took joint 1 to 3.6–4.6 τ_max, or stopped the run at the singular point.

1. What the walls allow is what is bounded: the box x_d + walls ± ē, computed here by clipping, lies inside
   the certificate's radii and outside the singular band.
2. The skeptic's configuration under the push, on our plant and on MuJoCo: in the box, |τ| ≤ τ_max, never
   saturated, no singular stop.
3. A seeded brute force: random boxes that contain the base, each under constant pushes at F_max aimed at
   and beside the base, with properties 1 and 2 checked on each.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from smrac import forces, sim
from smrac.arm_models import arm_geometry
from smrac.batch import run_batch
from smrac.certify.tracking import TrackingCertificate
from smrac.certify.two_link import FILTER_SINGULAR_CLEARANCE, TwoLinkTracking
from smrac.config import SimConfig
from smrac.controllers import certified_walls
from smrac.errors import ConfigError
from smrac.system import build
from smrac.workspace import singular_band

ARM = arm_geometry(None)
BAND = singular_band(ARM)[1]  # [m] below it |det J| < MIN_DET_J: the runtime stop
FLOOR = BAND + FILTER_SINGULAR_CLEARANCE
#: [m] the walls are placed by arithmetic on the floor: the nearest radius sits on it to rounding
_ROUNDING = 1e-9
#: The skeptic's configuration (the paper's box otherwise: x_d = (0, 0.3) m, L = 1 m).
BREAK = SimConfig(controller="certified", f_max=5.0, accel_limit=2.0, brake_decel=2.0, speed_limit=0.5,
                  duration=2.0)
#: [deg] push directions from x_d = (0, 0.3) m aimed 0–3 mm beside the base, on both sides: before the
#: fix -90.45 stopped at the singular point (4.5 τ_max) and -90.55 and -89.45 ran at 3.6–3.7 τ_max
BREAK_ANGLES = (-90.55, -90.45, -90.0, -89.45)


def _box(config: SimConfig, walls: tuple[tuple[float, float], ...], margin: float) -> tuple[float, float]:
    """(nearest, farthest) |x| of the box x_d + walls ± ē the end-effector can reach, by clipping the base
    into the box and by its corners (the oracle for the certificate's own radii)."""
    lo = np.array(config.x_d) + np.array([w[0] for w in walls]) - margin
    hi = np.array(config.x_d) + np.array([w[1] for w in walls]) + margin
    near = float(np.linalg.norm(np.clip(0.0, lo, hi)))
    far = max(math.hypot(x, y) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]))
    return near, far


def _check_region(config: SimConfig) -> tuple[tuple[tuple[float, float], ...], TrackingCertificate]:
    walls, cert = certified_walls(config, TwoLinkTracking(ARM))
    if cert.holds:
        near, far = _box(config, walls, cert.margin)
        assert cert.radii[0] <= near + _ROUNDING and far <= cert.radii[1] + _ROUNDING, (config, cert.radii, near, far)
        assert near >= FLOOR - _ROUNDING > BAND, (config, near)
    else:
        assert all("\n" not in why for why in cert.failures)
    return walls, cert


def _push(config: SimConfig, target: tuple[float, float]) -> SimConfig:
    """``config`` under a constant push at F_max from t = 0, from x_d toward ``target``."""
    d = np.array(target) - np.array(config.x_d)
    table = forces.step_force(config.duration, config.dt, config.f_max, (float(d[0]), float(d[1])))
    return dataclasses.replace(config, force="table", force_table=table)


def _toward(angle_deg: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return BREAK.x_d[0] + math.cos(a), BREAK.x_d[1] + math.sin(a)


def test_the_breaks_box_is_all_bounded() -> None:
    """The walls keep the arm out of the radii the bound does not cover: the base-facing wall has moved."""
    walls, cert = _check_region(BREAK)
    assert cert.holds, cert.failures
    assert walls[1][0] > -BREAK.x_d[1]  # the wall below x_d no longer lets x_r reach the base's height


def test_the_push_past_the_base_keeps_box_and_torque_on_our_plant() -> None:
    systems = [build(_push(BREAK, _toward(a))) for a in BREAK_ANGLES]
    result = run_batch(systems)
    for angle, figures, status in zip(BREAK_ANGLES, result.figures, result.status, strict=True):
        assert status.ok, (angle, str(status))
        assert figures["ee_beyond_mm"] == 0.0, angle
        assert figures["max_torque_ratio"] <= 1.0, (angle, figures["max_torque_ratio"])
        assert figures["saturated_fraction"] == 0.0, angle


def test_the_push_past_the_base_keeps_box_and_torque_on_mujoco() -> None:
    pytest.importorskip("mujoco")
    angle = BREAK_ANGLES[0]
    run = sim.run(build(_push(dataclasses.replace(BREAK, plant="mujoco"), _toward(angle))), raise_on_failure=False)
    s = run.summary
    assert run.status.ok, str(run.status)
    assert s.ee_violation == 0.0 and s.max_torque_ratio <= 1.0 and s.saturated_fraction == 0.0, s
    lay = run.system.layout
    radius = np.hypot(run.log[:, lay.C_EE], run.log[:, lay.C_EE + 1])
    assert np.all(np.isfinite(radius)) and radius.min() >= FLOOR - _ROUNDING - 1e-3  # within ē (< 1 mm) of x_r


def _draw(rng: np.random.Generator) -> SimConfig | None:
    """A box around x_d that contains the base, with a weak enough arm that the torque may fit near it."""
    r, angle = rng.uniform(0.15, 0.45), rng.uniform(-math.pi, math.pi)
    x_d = (r * math.cos(angle), r * math.sin(angle))
    a_cap = rng.uniform(0.5, 4.0)
    try:
        return SimConfig(controller="certified", x_d=x_d,
                         limit=rng.uniform(max(0.45, max(abs(x_d[0]), abs(x_d[1])) + 0.03), 0.9),
                         f_max=rng.uniform(2.0, 8.0), accel_limit=a_cap, brake_decel=rng.uniform(0.5, 1.0) * a_cap,
                         speed_limit=rng.uniform(0.2, 0.8), duration=2.0)
    except ConfigError:
        return None


def test_random_boxes_around_the_base_under_pushes_toward_it() -> None:
    """Seeded boxes that contain the base; each certified one under constant pushes at F_max from x_d at the
    base and up to 60 mm beside it (the per-axis speed cap bends the path, so the offsets are many)."""
    rng = np.random.default_rng(29)
    certified = floored = runs = 0
    worst = 0.0
    for _ in range(8):
        config = _draw(rng)
        if config is None:
            continue
        _, cert = _check_region(config)
        if not cert.holds:
            continue
        certified += 1
        floored += abs(cert.radii[0] - FLOOR) <= _ROUNDING
        x_d = np.array(config.x_d)
        side = np.array([-x_d[1], x_d[0]]) / np.linalg.norm(x_d)
        systems = [build(_push(config, (float(t[0]), float(t[1]))))
                   for t in (off * side for off in np.linspace(-0.06, 0.06, 13))]
        result = run_batch(systems)
        for figures, status in zip(result.figures, result.status, strict=True):
            runs += 1
            assert status.ok, (config, str(status))
            assert figures["ee_beyond_mm"] == 0.0 and figures["saturated_fraction"] == 0.0, (config, figures)
            worst = max(worst, figures["max_torque_ratio"])
    assert certified >= 4, f"only {certified} boxes were certified: the test tests too little"
    assert floored >= 2, "too few boxes where the floor, not the torque, placed the wall: the fix is barely tested"
    assert worst <= 1.0
    print(f"{certified} boxes certified ({floored} with the wall on the floor), {runs} pushes: τ ≤ {worst:.3f} τ_max")
