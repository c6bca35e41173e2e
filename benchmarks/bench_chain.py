"""The cost of one ``chain_terms`` call (p, R, J, J̇q̇, M, h) against pinocchio's own, per arm.

Usage::

    python -m benchmarks.bench_chain [--states 1000] [--rounds 21]

For each arm (two_link, three_link, panda) and the same seeded states, in alternating rounds so that they
share the machine's state, it times:

- ``chain_terms`` called from Python (numba's dispatch included);
- ``chain_terms`` called from compiled code (a numba loop over the states: what the closed-loop step pays);
- pinocchio from Python: ``crba + nonLinearEffects + computeFrameJacobian`` (the target's yardstick), and
  the same plus ``forwardKinematics(q, v, 0) + updateFramePlacement + getFrameClassicalAcceleration``, which
  adds J̇q̇ so that both compute the same six terms;
- the plant's forward dynamics: ``chain_aba`` from compiled code (what each of the plant's four RK4 stages
  pays) against pinocchio's ``aba`` from Python.

It prints the median µs per call over the rounds, the ratios to pinocchio's and the load average. One
untimed round first warms the caches (and compiles on a cold numba cache). The target for the Panda:
``chain_terms`` from Python ≤ 10 µs and no slower than pinocchio's three calls (ratio ≤ 1.0).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smrac._jit import load_numba
from smrac.robot import Chain, ChainArrays, chain_terms, load_chain, resolve_arm
from smrac.robot.dynamics import ABA_COLUMNS, TERMS_COLUMNS, chain_aba

ARMS = ("two_link", "three_link", "panda")
TARGET_US = 10.0

Arr = NDArray[np.float64]


def _loop(c: ChainArrays, Q: Arr, QD: Arr, gravity: Arr, p: Arr, R: Arr, J: Arr, jdqd: Arr, M: Arr, h: Arr,
          work: Arr) -> None:
    for k in range(Q.shape[0]):
        chain_terms(c, Q[k], QD[k], gravity, p, R, J, jdqd, M, h, work)


def _aba_loop(c: ChainArrays, Q: Arr, QD: Arr, TAU: Arr, gravity: Arr, f: Arr, qdd: Arr, work: Arr) -> None:
    for k in range(Q.shape[0]):
        chain_aba(c, Q[k], QD[k], TAU[k], gravity, f, 0.0, qdd, work)


def _compiled(loop: Callable[..., None]) -> Any:
    """``loop`` compiled without numba's disk cache: numba would keep, in a cached copy, the kernels of
    when it was cached (it keys a file's cache on that file alone, smrac._jit)."""
    return load_numba().njit(nogil=True)(loop)


def _pinocchio(chain: Chain) -> tuple[Any, Any, int]:
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(chain.path))
    others = [i for i in range(1, model.njoints) if model.names[i] not in chain.joint_names]
    if others:  # the Panda's fingers, locked as the chain takes them
        model = pin.buildReducedModel(model, others, pin.neutral(model))
    if model.nq != chain.n:
        raise SystemExit(f"{chain.path}: pinocchio's nq = {model.nq} (continuous joints?), chain n = {chain.n}")
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    return model, model.createData(), model.getFrameId(chain.ee_frame)


def _per_call_us(run: Callable[[], None], calls: int) -> float:
    t0 = time.perf_counter()
    run()
    return (time.perf_counter() - t0) / calls * 1e6


def bench(name: str, states: int, rounds: int) -> dict[str, float]:
    import pinocchio as pin

    source = resolve_arm(name)
    chain = load_chain(source.urdf, source.ee_frame)
    n, c = chain.n, chain.arrays
    rng = np.random.default_rng(0)
    Q = np.ascontiguousarray(rng.uniform(-np.pi, np.pi, (states, n)))
    QD = np.ascontiguousarray(rng.normal(0.0, 1.0, (states, n)))
    TAU = np.ascontiguousarray(rng.normal(0.0, 10.0, (states, n)))
    g = np.array([0.0, 0.0, -9.81])
    p, R, J, jdqd, M, h = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6), np.empty((n, n)), np.empty(n)
    qs, qds, taus = list(Q), list(QD), list(TAU)
    work, aba_work, qdd, f = np.empty((n, TERMS_COLUMNS)), np.empty((n, ABA_COLUMNS)), np.empty(n), np.zeros(3)
    model, data, frame = _pinocchio(chain)
    world = pin.LOCAL_WORLD_ALIGNED
    zero = np.zeros(n)

    def ours_python() -> None:
        for q, qd in zip(qs, qds, strict=True):
            chain_terms(c, q, qd, g, p, R, J, jdqd, M, h, work)

    loop, aba_loop = _compiled(_loop), _compiled(_aba_loop)

    def ours_compiled() -> None:
        loop(c, Q, QD, g, p, R, J, jdqd, M, h, work)

    def ours_aba() -> None:
        aba_loop(c, Q, QD, TAU, g, f, qdd, aba_work)

    def pin_aba() -> None:
        for q, qd, tau in zip(qs, qds, taus, strict=True):
            pin.aba(model, data, q, qd, tau)

    def pin_three() -> None:
        for q, qd in zip(qs, qds, strict=True):
            pin.crba(model, data, q)
            pin.nonLinearEffects(model, data, q, qd)
            pin.computeFrameJacobian(model, data, q, frame, world)

    def pin_six() -> None:
        for q, qd in zip(qs, qds, strict=True):
            pin.forwardKinematics(model, data, q, qd, zero)
            pin.updateFramePlacement(model, data, frame)
            pin.getFrameClassicalAcceleration(model, data, frame, world)
            pin.crba(model, data, q)
            pin.nonLinearEffects(model, data, q, qd)
            pin.computeFrameJacobian(model, data, q, frame, world)

    runs = {"ours_python": ours_python, "ours_compiled": ours_compiled, "pin_three": pin_three, "pin_six": pin_six,
            "ours_aba": ours_aba, "pin_aba": pin_aba}
    for run in runs.values():  # warm-up (and a compile on a cold cache)
        run()
    times: dict[str, list[float]] = {key: [] for key in runs}
    for _ in range(rounds):
        for key, run in runs.items():
            times[key].append(_per_call_us(run, states))
    return {key: statistics.median(values) for key, values in times.items()} | {"n": float(n)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=int, default=1000, help="seeded random states per round")
    parser.add_argument("--rounds", type=int, default=21, help="timed rounds (the median is printed)")
    args = parser.parse_args(argv)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'arm':<11} {'n':>2}  {'chain_terms':>11}  {'compiled':>9}  {'pin 3 calls':>11}  {'ratio':>5}  "
          f"{'pin 6 calls':>11}  {'ratio':>5}  {'aba':>5}  {'pin aba':>7}   (median µs per call)")
    results = {}
    for name in ARMS:
        r = results[name] = bench(name, args.states, args.rounds)
        print(f"{name:<11} {int(r['n']):>2}  {r['ours_python']:>11.2f}  {r['ours_compiled']:>9.2f}  "
              f"{r['pin_three']:>11.2f}  {r['ours_python'] / r['pin_three']:>5.2f}  "
              f"{r['pin_six']:>11.2f}  {r['ours_python'] / r['pin_six']:>5.2f}  {r['ours_aba']:>5.2f}  "
              f"{r['pin_aba']:>7.2f}")
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    panda = results["panda"]
    met = panda["ours_python"] <= TARGET_US and panda["ours_python"] <= panda["pin_three"]
    print(f"panda target (≤ {TARGET_US:g} µs and ratio ≤ 1.0 against pinocchio's 3 calls): "
          f"{'met' if met else 'NOT met'}")


if __name__ == "__main__":
    main()
