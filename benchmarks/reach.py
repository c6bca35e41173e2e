"""The certified controller's reach on each arm (issue 24, item 6): the largest box L it certifies at a fixed
F_max, upward from the box it starts at, and the largest F_max at that box, each by bisection on
``smrac.system.build`` (the certified controller's plan: partition, filter, end-effector certificate). Prints,
per arm, what it held with and the first reason it refused beyond.

    python benchmarks/reach.py [--arms two_link,three_link,panda] [--steps 6]

Each certificate is computed (the result cache is not used: ``build`` is called in this process). The
Panda runs with the caps its README example takes (ā = 3 m/s², 0.5 m/s).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections.abc import Callable

from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot.catalog import resolve_arm
from smrac.system import build

#: Per arm: the fixed fields (with the box both searches start from), the F_max the box search takes, and the
#: search intervals (L [m] upward from the box, F_max [N] at the box). Neither set is an interval in general
#: (a small box fails the partition, F_max/K2 > L; a large one the torque): each search starts where it holds.
ARMS: dict[str, tuple[dict[str, object], float, tuple[float, float], tuple[float, float]]] = {
    "two_link": (dict(limit=1.0), 20.0, (1.0, 1.6), (1.0, 60.0)),
    "three_link": (dict(limit=0.25), 5.0, (0.25, 0.45), (0.5, 20.0)),
    "panda": (dict(limit=0.1, accel_limit=3.0, brake_decel=3.0, speed_limit=0.5), 1.5, (0.1, 0.15), (0.2, 6.0)),
}


def _holds(config: SimConfig) -> tuple[bool, str]:
    try:
        build(config)
    except ConfigError as exc:
        return False, str(exc)
    return True, ""


def _largest(make: Callable[[float], SimConfig], lo: float, hi: float, steps: int) -> tuple[float | None, str]:
    """The largest value in [lo, hi] (to (hi − lo)/2^steps) whose configuration certifies, by bisection from lo
    (checked to hold; None if not); and the reason just above it."""
    ok, why = _holds(make(lo))
    if not ok:
        return None, why
    ok, why_hi = _holds(make(hi))
    if ok:
        return hi, "(the search's upper end)"
    why = why_hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok, reason = _holds(make(mid))
        if ok:
            lo = mid
        else:
            hi, why = mid, reason
    return lo, why


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arms", default=",".join(ARMS))
    parser.add_argument("--steps", type=int, default=6)
    args = parser.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}; bisection to 1/2^{args.steps} of each interval")
    for arm in args.arms.split(","):
        fields, f_box, (l_lo, l_hi), (f_lo, f_hi) = ARMS[arm]
        source = resolve_arm(arm)
        base = SimConfig(controller="certified", **({} if arm == "two_link" else dict(arm=arm, x_d=source.x_d)),
                         **fields)  # type: ignore[arg-type]
        start = time.perf_counter()
        L, why_l = _largest(lambda v, b=base, f=f_box: dataclasses.replace(b, limit=v, f_max=f), l_lo, l_hi,
                            args.steps)
        F, why_f = _largest(lambda v, b=base: dataclasses.replace(b, f_max=v), f_lo, f_hi, args.steps)
        spent = time.perf_counter() - start
        shown_l = "none" if L is None else f"{L:.3f} m"
        shown_f = "none" if F is None else f"{F:.2f} N"
        print(f"{arm}: largest L at F_max = {f_box:g} N: {shown_l}; largest F_max at L = {base.limit:g} m: "
              f"{shown_f} ({spent:.0f} s)")
        print(f"  beyond L: {why_l[:220]}")
        print(f"  beyond F_max: {why_f[:220]}", flush=True)


if __name__ == "__main__":
    main()
