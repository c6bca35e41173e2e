"""Start-up time of the fast commands, against the interpreter's own.

Usage::

    python benchmarks/bench_startup.py [--runs 5]

Runs, alternated in one process so that they share the machine's state,
``--runs`` times each: ``python -c pass``, ``smrac --help``, ``smrac run
--duration 0``, ``smrac certify``, ``smrac certify`` at a φ it has not
certified before (a new configuration on the same models: cvxpy's CQLF comes
from the cache, the verdict does not) and ``smrac certify`` with its result
cache off (each as ``python -m smrac ...``, so the same interpreter), and
prints the median wall time of each and its ratio to ``python -c pass``.
One untimed round goes first so that the numba cache, certify's result cache
(smrac/_result_cache.py, in a temporary directory of this run) and the OS's
file cache are warm: the target (the issue tracker's) is ≤ 1.0 s median for
both commands with a warm cache. The cache-off row is what certify costs for
a configuration (or a version of the code) it has not seen.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

COMMANDS: dict[str, list[str]] = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "smrac --help": [sys.executable, "-m", "smrac", "--help"],
    "smrac run --duration 0": [sys.executable, "-m", "smrac", "run", "--duration", "0"],
    "smrac certify": [sys.executable, "-m", "smrac", "certify"],
    "smrac certify, new config": [sys.executable, "-m", "smrac", "certify", "--phi", "{phi}"],
    "smrac certify, cache off": [sys.executable, "-m", "smrac", "certify"],
}
ENV: dict[str, dict[str, str]] = {"smrac certify, cache off": {"SMRAC_NO_RESULT_CACHE": "1"}}
TARGETED = ("smrac run --duration 0", "smrac certify")
TARGET_S = 1.0


_CALLS = [0]


def _time(argv: list[str], env: dict[str, str]) -> float:
    _CALLS[0] += 1  # "{phi}": a φ no call has asked about, so the verdict is new (cvxpy's CQLF is not: same models)
    argv = [a.format(phi=0.2 + 1e-6 * _CALLS[0]) for a in argv]
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False, env=env)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited with {done.returncode}: {done.stderr.strip()}")
    return elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs of each command (5)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = parser.parse_args()
    cache = tempfile.mkdtemp(prefix="smrac-bench-cache-")
    envs = {name: {**os.environ, "SMRAC_NO_RESULT_CACHE": "0", "SMRAC_CACHE_DIR": cache, **ENV.get(name, {})}
            for name in COMMANDS}
    for name, argv in COMMANDS.items():  # warm-up: numba's cache, certify's result cache, the OS's page cache
        _time(argv, envs[name])
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.runs):
        for name, argv in COMMANDS.items():
            times[name].append(_time(argv, envs[name]))
    medians = {name: statistics.median(t) for name, t in times.items()}
    base = medians["python -c pass"]
    if args.json:
        print(json.dumps({"runs": args.runs, "median_s": medians, "times_s": times,
                          "ratio": {name: m / base for name, m in medians.items()}, "target_s": TARGET_S}))
        return 0
    print(f"start-up, median of {args.runs} wall times (after one warm-up round), same run, "
          f"load average {os.getloadavg()[0]:.2f}:")
    for name, median in medians.items():
        verdict = ""
        if name in TARGETED:
            verdict = f"  (target ≤ {TARGET_S:g} s: {'met' if median <= TARGET_S else 'MISSED'})"
        print(f"  {name:<26} {median:7.3f} s  {median / base:6.1f}x python -c pass{verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
