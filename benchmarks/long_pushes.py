"""The skeptic's long runs (issue 24): seeded 60-s bang-bang at F_max (held 0.05–1 s, random directions) on a
certified configuration; prints, per run, how it ended, the end-effector beyond the box, the largest commanded
|τ|/τ_max and each joint's range, then the counts.

    python benchmarks/long_pushes.py [--arm three_link] [--seeds 12] [--duration 60] [--f-max 5] [FIELD=VALUE ...]
"""

from __future__ import annotations

import argparse
import ast
import collections
import dataclasses
import time

import numpy as np

from smrac import forces
from smrac.config import SimConfig
from smrac.robot.catalog import resolve_arm
from smrac.sim import run
from smrac.system import build


def bang_bang(seed: int, duration: float, f_max: float, axes: int) -> forces.ForceTable:
    rng = np.random.default_rng(seed)
    t = [0.0]
    while t[-1] < duration:
        t.append(t[-1] + float(rng.uniform(0.05, 1.0)))
    d = rng.normal(size=(len(t), axes))
    f = f_max * d / np.linalg.norm(d, axis=1)[:, None]
    f[-1] = 0.0  # the closing row (t >= duration): a table ends with a zero row
    return forces.ForceTable(np.array(t), f, "bang-bang")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arm", default="three_link")
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--f-max", type=float, default=5.0)
    parser.add_argument("fields", nargs="*", help="more SimConfig fields, FIELD=VALUE (a Python literal)")
    args = parser.parse_args()
    source = resolve_arm(args.arm)
    fields: dict[str, object] = dict(arm=args.arm, x_d=source.x_d, limit=source.limit, controller="certified",
                                     f_max=args.f_max)
    for item in args.fields:
        name, value = item.split("=", 1)
        fields[name] = ast.literal_eval(value)
    base = SimConfig(**fields)  # type: ignore[arg-type]
    start = time.perf_counter()
    system = build(base)
    n = system.arm.n_joints
    print(f"{args.arm}: certified in {time.perf_counter() - start:.1f} s; joint range "
          f"{np.round(system.model.joint_lo[:n], 3)} .. {np.round(system.model.joint_hi[:n], 3)} rad")
    ends: collections.Counter[str] = collections.Counter()
    worst_ee = worst_tau = 0.0
    for seed in range(args.seeds):
        cfg = dataclasses.replace(base, force="table", duration=args.duration,
                                  force_table=bang_bang(seed, args.duration, args.f_max, len(base.x_d)))
        result = run(build(cfg), raise_on_failure=False)
        s = result.summary
        ends[result.status.cause] += 1
        worst_ee, worst_tau = max(worst_ee, s.ee_violation), max(worst_tau, s.max_torque_ratio)
        q = np.column_stack([result.column(f"q{j + 1}") for j in range(n)])
        print(f"seed {seed:3d}: {result.status}; ee beyond the box {s.ee_violation * 1e3:.3f} mm, "
              f"|τ|/τ_max ≤ {s.max_torque_ratio:.3f}; q from {np.round(q.min(0), 2)} to {np.round(q.max(0), 2)}",
              flush=True)
    print(f"{args.seeds} runs of {args.duration:g} s: " + "; ".join(f"{k}: {v}" for k, v in ends.items()))
    print(f"worst: {worst_ee * 1e3:.3f} mm beyond the box, |τ|/τ_max {worst_tau:.3f}")


if __name__ == "__main__":
    main()
