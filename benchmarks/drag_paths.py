"""The dashboard's drag, offline (issue 24): a hand on the spring along five 30-s paths (out past the wall and
back, circles inside and outside the box, a random walk to 2 L, corner to corner) on the certified three-link
(catalogued box, F_max 5 N) and the certified Panda (the README's caps). Prints how each run ended: the goal
is that no safety stop (joint range, self-motion speed, torque) ever fires in normal use.

    python benchmarks/drag_paths.py [--duration 30]
"""

from __future__ import annotations

import argparse

import numpy as np

from smrac.config import SimConfig
from smrac.robot.catalog import resolve_arm
from smrac.sim import run
from smrac.system import build

ARMS: dict[str, dict[str, float]] = {
    "three_link": dict(f_max=5.0),
    "panda": dict(f_max=1.5, limit=0.1, accel_limit=3.0, brake_decel=3.0, speed_limit=0.5),
}


def paths(x_d: np.ndarray, L: float, t: np.ndarray, seed: int = 0) -> dict[str, np.ndarray]:
    """The hand's points (steps, n_axes) [m] along each path."""
    n, na = t.shape[0], x_d.shape[0]
    along_x = np.zeros((n, na))
    along_x[:, 0] = 1.0
    circle = np.zeros((n, na))
    circle[:, 0], circle[:, 1] = np.cos(2 * np.pi * 0.1 * t), np.sin(2 * np.pi * 0.1 * t)
    fast = np.zeros((n, na))
    fast[:, 0], fast[:, 1] = np.cos(2 * np.pi * 0.5 * t), np.sin(2 * np.pi * 0.5 * t)
    walk = np.cumsum(np.random.default_rng(seed).normal(0.0, 1.0, (n, na)), axis=0)
    corner = np.where((t % 6.0) < 3.0, 1.0, -1.0)[:, None] * np.ones((n, na))
    return {
        "out and back along x, 1.6 L": x_d + 1.6 * L * np.sin(2 * np.pi * 0.2 * t)[:, None] * along_x,
        "circle of 1.5 L, 0.1 Hz": x_d + 1.5 * L * circle,
        "circle of 0.5 L, 0.5 Hz": x_d + 0.5 * L * fast,
        "random walk to 2 L": x_d + walk / np.abs(walk).max() * 2.0 * L,
        "corner to corner, 1.5 L": x_d + 1.5 * L * corner,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args()
    stops = runs = 0
    for arm, extra in ARMS.items():
        source = resolve_arm(arm)
        fields: dict[str, object] = dict(arm=arm, x_d=source.x_d, limit=source.limit, controller="certified",
                                         force="off", duration=args.duration)
        fields.update(extra)
        system = build(SimConfig(**fields))  # type: ignore[arg-type]
        config = system.config
        t = np.arange(system.n_steps) * config.dt
        for name, hands in paths(np.asarray(config.x_d), config.limit, t).items():
            result = run(system, hands=np.ascontiguousarray(hands), raise_on_failure=False)
            runs, stops = runs + 1, stops + (not result.status.ok)
            print(f"{arm:10s} {name:28s} {result.status}; beyond the box "
                  f"{result.summary.ee_violation * 1e3:.3f} mm; |τ|/τ_max {result.summary.max_torque_ratio:.3f}",
                  flush=True)
    print(f"{runs} drags of {args.duration:g} s: {stops} ended at a stop")


if __name__ == "__main__":
    main()
