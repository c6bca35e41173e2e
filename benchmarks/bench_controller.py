"""The controller object's latency per call (smrac.realtime_controller.Controller.update), beside a CPU burner.

Usage::

    python -m benchmarks.bench_controller [--calls 1000000] [--burners 1] [--arms two_link,three_link,panda]
                                          [--fifo] [--json]

Per arm, one controller with a Franka's conventions (gravity left to the robot, 1000 N·m/s, a zero first
command, the limits clamped) is stepped ``--calls`` times against our plant (the step's RK4, advanced between
the calls, untimed) under the paper's force; each ``update`` is timed on its own with ``perf_counter_ns``,
the garbage collector off, as a robot's loop would run it. Meanwhile ``--burners`` processes spin (a busy
loop each), so that the controller shares its core as it would on a loaded robot PC. It prints the median,
p99, p99.9 and the worst call per arm [µs], the 1-minute load average before and after, and the verdict
against the issue's bounds: p99.9 ≤ 100 µs on the Panda is required, ≤ 20 µs the goal.

``--fifo`` runs the timed loop under SCHED_FIFO (root only; what a real-time robot loop uses): the kernel
then preempts it only for higher-priority work, and the tail is nearer the controller's own. It rests 20 ms
every 2000 calls (untimed), so that the kernel's real-time throttling (a FIFO task may run 0.95 s a second)
does not stall it.

The Panda runs the certified controller in the configuration that certifies (``--f-max 1.5 --limit 0.1
--accel-limit 3 --brake-decel 3 --speed-limit 0.5``); the two-link and the three-link their defaults.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import multiprocessing
import os
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac.cli import build_parser, config_from_args
from smrac.realtime_controller import Controller, RobotConventions
from smrac.robot.dynamics import ABA_COLUMNS
from smrac.step import _arm_rk4, _chain_rk4, plant_joints

ARMS = {
    "two_link": "",
    "three_link": "--arm three_link",
    "panda": "--arm panda --controller certified --f-max 1.5 --limit 0.1 --accel-limit 3 --brake-decel 3 "
             "--speed-limit 0.5",
}
REQUIRED_US = 100.0  # p99.9 on the Panda (issue 26)
GOAL_US = 20.0

Arr = NDArray[np.float64]


def _spin() -> None:  # pragma: no cover - a burner process
    while True:
        pass


def _controller(arm: str) -> Controller:
    config = config_from_args(build_parser().parse_args(["run", *ARMS[arm].split()]))
    return Controller(config, RobotConventions.franka())


#: Under SCHED_FIFO, a rest of _REST_S after every _REST_EVERY calls (untimed): a FIFO task that runs for
#: 0.95 s of a second is throttled for the rest of it by the kernel (sched_rt_runtime_us), a 50 ms stall
#: that is the kernel's, not the controller's. A robot's loop waits for each packet anyway.
_REST_EVERY, _REST_S = 2000, 0.02


def time_calls(c: Controller, calls: int, rest: bool = False) -> NDArray[np.int64]:
    """ns per ``update``, ``calls`` of them against our plant (advanced between the calls, untimed); ``rest``:
    a pause of _REST_S every _REST_EVERY calls."""
    m, lay = c.system.model, c.layout
    c.reset()
    q, qd = c.command.state[lay.Q].copy(), c.command.state[lay.QD].copy()
    f, f_true = np.zeros(6), np.zeros(3)
    f_cols = lay.columns("f")
    chain = c.system.robot
    if chain is not None:
        _, plant, gravity = chain
        joints = plant_joints(m)
        q_next, qd_next = np.empty_like(q), np.empty_like(qd)
        work, stages = np.empty((lay.n_joints, ABA_COLUMNS)), np.empty((9, lay.n_joints))
    ns = np.empty(calls, dtype=np.int64)
    clock, update, dt = time.perf_counter_ns, c.update, m.dt
    a, w = m.force_a, m.force_b
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for k in range(calls):
            if rest and k % _REST_EVERY == _REST_EVERY - 1:
                time.sleep(_REST_S)
            t = k * dt
            f[0], f[1] = a * math.sin(w * t), a * math.cos(w * t)
            start = clock()
            command = update(q, qd, f, dt)
            ns[k] = clock() - start
            if not command.ok:
                raise RuntimeError(f"{command.status_text()} at call {k}")
            applied = command.torque + command.gravity  # the robot adds g(q) to what it is sent
            if chain is None:
                q[0], q[1], qd[0], qd[1] = _arm_rk4(m, applied[0], applied[1], command.row[f_cols[0]],
                                                     command.row[f_cols[1]], q[0], q[1], qd[0], qd[1])
            else:
                f_true[: len(f_cols)] = command.row[f_cols]
                _chain_rk4(dt, joints, plant, gravity, applied, f_true, q, qd, q_next, qd_next, work, stages)
                q[:], qd[:] = q_next, qd_next
    finally:
        if gc_was:
            gc.enable()
    return ns


def figures(ns: NDArray[np.int64]) -> dict[str, float]:
    us = ns / 1e3
    p50, p99, p999 = np.percentile(us, [50.0, 99.0, 99.9])
    return {"median_us": float(p50), "p99_us": float(p99), "p999_us": float(p999), "max_us": float(us.max()),
            "calls": int(ns.size)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_controller", description=__doc__.split("\n\n")[0])
    p.add_argument("--calls", type=int, default=1_000_000)
    p.add_argument("--burners", type=int, default=1, help="spinning processes beside the controller (1)")
    p.add_argument("--arms", default=",".join(ARMS), help=f"a comma list of {', '.join(ARMS)}")
    p.add_argument("--fifo", action="store_true", help="time under SCHED_FIFO (root)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    arms = [name.strip() for name in args.arms.split(",") if name.strip()]
    unknown = [name for name in arms if name not in ARMS]
    if unknown or args.calls < 1 or args.burners < 0:
        p.error(f"--arms {','.join(unknown)}: not one of {', '.join(ARMS)}" if unknown
                else "--calls must be ≥ 1 and --burners ≥ 0")
    controllers = {arm: _controller(arm) for arm in arms}  # build and compile before the burners start
    for c in controllers.values():
        time_calls(c, 2000)  # warm: the entry points and the plant's kernels loaded
    burners = [multiprocessing.get_context("spawn").Process(target=_spin, daemon=True) for _ in range(args.burners)]
    for b in burners:
        b.start()
    results: dict[str, Any] = {"load_before": os.getloadavg()[0], "burners": args.burners, "fifo": args.fifo}
    try:
        if args.fifo:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        time.sleep(1.0)  # the burners spinning
        for arm, c in controllers.items():
            results[arm] = figures(time_calls(c, args.calls, rest=args.fifo))
    finally:
        if args.fifo:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        for b in burners:
            b.terminate()
            b.join()
    results["load_after"] = os.getloadavg()[0]
    if "panda" in results:
        p999 = results["panda"]["p999_us"]
        results["required_ok"] = p999 <= REQUIRED_US
        results["goal_ok"] = p999 <= GOAL_US
    if args.json:
        print(json.dumps(results))
        return 0
    print(f"controller.update, {args.calls} calls per arm beside {args.burners} burner(s)"
          f"{' under SCHED_FIFO' if args.fifo else ''}; load {results['load_before']:.2f} before, "
          f"{results['load_after']:.2f} after ({os.cpu_count()} CPUs)")
    print(f"  {'arm':<11} {'median µs':>10} {'p99 µs':>8} {'p99.9 µs':>9} {'max µs':>9}")
    for arm in controllers:
        r = results[arm]
        print(f"  {arm:<11} {r['median_us']:>10.2f} {r['p99_us']:>8.2f} {r['p999_us']:>9.2f} {r['max_us']:>9.1f}")
    if "panda" in results:
        print(f"  the Panda's p99.9: {results['panda']['p999_us']:.2f} µs; required ≤ {REQUIRED_US:g} µs: "
              f"{'yes' if results['required_ok'] else 'NO'}; goal ≤ {GOAL_US:g} µs: "
              f"{'yes' if results['goal_ok'] else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
