"""The certificates' brute force, shared by tests/test_tracking.py (the two-link) and
tests/test_chain_tracking.py (any chain): seeded draws the certificate accepts, plants at the corners of
their declared set, and the worst of their runs."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import numpy as np

from smrac.batch import run_batch
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.system import System, build


def certified_bases(draw: Callable[[np.random.Generator], SimConfig | None], rng: np.random.Generator,
                    draws: int) -> Iterator[SimConfig]:
    """Of ``draws`` configurations drawn from ``rng``, those that build (the certified controller's
    certificate holds there)."""
    for _ in range(draws):
        base = draw(rng)
        if base is None:
            continue
        try:
            build(base)
        except ConfigError:
            continue
        yield base


def plant_corner(base: SimConfig, rng: np.random.Generator, sensor_bias: tuple[float, ...]) -> SimConfig:
    """``base`` on a plant at a corner of its declared set (payload 0 or its maximum, masses × 1 ± tolerance),
    measured through a sensor of the given bias."""
    return dataclasses.replace(base, payload=float(rng.choice([0.0, base.payload_max])),
                               plant_mass_scale=float(rng.choice([1 - base.mass_tolerance,
                                                                  1 + base.mass_tolerance])),
                               sensor_bias=sensor_bias)


def worst_of(systems: list[System]) -> tuple[int, float, float]:
    """(runs, worst mm beyond the box, worst |τ|/τ_max) of ``systems`` run in one batch; each must end ok."""
    result = run_batch(systems)
    worst_ee = worst_tau = 0.0
    for figures, status in zip(result.figures, result.status, strict=True):
        assert status.ok, str(status)
        worst_ee = max(worst_ee, figures["ee_beyond_mm"])
        worst_tau = max(worst_tau, figures["max_torque_ratio"])
    return len(systems), worst_ee, worst_tau
