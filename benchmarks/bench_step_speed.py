"""The compiled step's speed on this tree against another commit's, alternated in one sitting.

Usage::

    python benchmarks/bench_step_speed.py [--against ddcb09c] [--tree .] [--rounds 11] [--steps 60000]
                                          [--chunk 1000] [--arm panda] [--json]

The figure is ``smrac bench``'s compiled one: µs per step of ``smrac.step.simulate`` on the paper run
(the two-link at its defaults: exact plant, ideal actuators and sensor), ``--steps`` steps a run. Each
tree (this checkout or ``--tree``'s, and ``--against``'s, a commit unpacked by ``git archive`` into a
temporary directory, or a checkout's path) runs in a worker process of its own, with its own empty
``NUMBA_CACHE_DIR``; both compile at once and are warm before the first timing. Then each round times one
run in each worker, in turn, so that both see the same noise of a shared machine.

A run is timed ``--chunk`` steps at a time (one ``simulate`` call each, the state carried on). Per tree it
prints the median over the rounds of a run's µs/step, its range and every round's, and the floor: the sum
over chunks of each chunk's fastest round, divided by the steps. A chunk is about a millisecond, so most
chunks of some round ran without being preempted, and the floor is the figure least moved by the other
jobs of a loaded machine. Then the ratios this tree / the other (of the medians, the median of each
round's ratio, and of the floors), and the 1-minute load average at the start, before the timings and
after them.

``--arm panda`` (or three_link) times that arm's closed loop instead (``smrac bench --arm``'s figure: the
paper's force, the default controller), in this tree against ``--against``, which must have that arm.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The worker: builds the run, compiles it, says "ready", then answers each line on stdin with one timing [µs/step].
WORKER = r"""
import json, sys, time
import numpy as np
import smrac
from smrac.step import simulate
arm, steps, chunk = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
if arm == "two_link":
    from smrac.config import SimConfig
    from smrac.step import LOG_COLUMNS
    from smrac.system import build
    system = build(SimConfig(duration=steps * 1e-3))
    hands, log, extra = np.full((1, 2), np.nan), np.empty((steps, len(LOG_COLUMNS))), ()
else:
    import dataclasses
    from smrac.cli import build_parser, config_from_args
    from smrac.system import build
    config = config_from_args(build_parser().parse_args(["run", "--arm", arm]))
    system = build(dataclasses.replace(config, duration=steps * float(config.dt)))
    lay = system.layout
    arrays = system.robot if hasattr(system, "robot") else system.arm.arrays  # a tree before the arm interface
    hands, log, extra = np.full((1, lay.n_axes), np.nan), np.empty((steps, len(lay.LOG_COLUMNS))), (arrays,)
simulate(system.model, system.table, system.initial_state(), hands, log[:10], *extra)
print(json.dumps({"ready": smrac.__file__}), flush=True)
for line in sys.stdin:
    state, times, done = system.initial_state(), [], 0
    for k in range(0, steps, chunk):  # one run, continued chunk by chunk (simulate updates state in place)
        t0 = time.perf_counter()
        n, status = simulate(system.model, system.table, state, hands, log[k:k + chunk], *extra)
        times.append(time.perf_counter() - t0)
        done += int(n)
        if status != 0:
            break
    print(json.dumps({"chunks_s": times, "done": done}), flush=True)
"""


def unpack(rev: str, into: Path) -> Path:
    """``rev``'s tree (``git archive``) in ``into``/tree, once; its path."""
    tree = into / "tree"
    if not (tree / "smrac").is_dir():
        tree.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
        with tempfile.TemporaryFile() as f:
            f.write(archive)
            f.seek(0)
            with tarfile.open(fileobj=f) as tar:
                tar.extractall(tree, filter="data")
    return tree


class Worker:
    """One tree's timing process."""

    def __init__(self, tree: Path, cache: Path, arm: str, steps: int, chunk: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, arm, str(steps), str(chunk)], cwd=tree,
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.tree = tree

    def ready(self) -> str:
        line = self._read()
        return str(json.loads(line)["ready"])

    def time(self) -> tuple[list[float], int]:
        """One run: each chunk's wall time [s], and the steps done."""
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        answer = json.loads(self._read())
        return [float(t) for t in answer["chunks_s"]], int(answer["done"])

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker of {self.tree} ended (exit {self.proc.wait()})")
        return line

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_step_speed", description=__doc__.split("\n\n")[0])
    p.add_argument("--against", default="ddcb09c", help="the commit to compare with (ddcb09c), or a checkout's path")
    p.add_argument("--tree", type=Path, default=ROOT, help="the checkout to time against it (this one)")
    p.add_argument("--rounds", type=int, default=11)
    p.add_argument("--steps", type=int, default=60_000, help="steps of one run (60000, smrac bench's)")
    p.add_argument("--chunk", type=int, default=1000, help="steps of one simulate call within a run (1000)")
    p.add_argument("--arm", default="two_link", help="two_link (default), three_link or panda")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.steps < 10 or args.chunk < 1:
        p.error("--rounds and --chunk must be ≥ 1, --steps ≥ 10")
    if not Path(args.tree, "smrac").is_dir():
        p.error(f"--tree {args.tree}: no smrac/ in it")
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="smrac-step-speed-") as tmp:
        base = Path(tmp)
        against = Path(args.against) if Path(args.against, "smrac").is_dir() else unpack(args.against, base / "other")
        names = ("this tree", str(args.against))
        trees = dict(zip(names, (args.tree.resolve(), against.resolve()), strict=True))
        workers = {name: Worker(tree, base / f"cache-{k}", args.arm, args.steps, args.chunk)
                   for k, (name, tree) in enumerate(trees.items())}
        try:
            loaded = {name: w.ready() for name, w in workers.items()}  # both compile at once, then time in turn
            load_before = os.getloadavg()[0]
            t0 = time.perf_counter()
            chunks: dict[str, list[list[float]]] = {name: [] for name in workers}
            done: dict[str, int] = {}
            for _ in range(args.rounds):
                for name, w in workers.items():
                    times, done[name] = w.time()
                    chunks[name].append(times)
            wall = time.perf_counter() - t0
            load_after = os.getloadavg()[0]
        finally:
            for w in workers.values():
                w.close()
    runs = {name: [sum(c) / done[name] * 1e6 for c in rounds] for name, rounds in chunks.items()}
    floors = {name: sum(min(col) for col in zip(*rounds, strict=True)) / done[name] * 1e6
              for name, rounds in chunks.items()}
    medians = {name: statistics.median(r) for name, r in runs.items()}
    this, other = names
    paired = statistics.median(a / b for a, b in zip(runs[this], runs[other], strict=True))
    result = {"arm": args.arm, "against": args.against, "rounds": args.rounds, "steps": args.steps,
              "chunk": args.chunk, "steps_done": done, "median_us": medians, "floor_us": floors, "runs_us": runs,
              "ratio": medians[this] / medians[other], "paired_ratio": paired,
              "floor_ratio": floors[this] / floors[other], "load_start": load_start, "load_before": load_before,
              "load_after": load_after, "wall_s": wall, "cpus": os.cpu_count(), "loaded_from": loaded}
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{args.arm}, compiled step, {args.rounds} alternated rounds of {args.steps} steps in chunks of "
          f"{args.chunk}; load {load_start:.2f} at the start, {load_before:.2f} before the timings, "
          f"{load_after:.2f} after ({os.cpu_count()} CPUs)")
    for name, r in runs.items():
        short = "" if done[name] == args.steps else f" (stopped after {done[name]} steps)"
        print(f"  {name}: median {medians[name]:.3f} µs/step (range {min(r):.3f}-{max(r):.3f}), floor "
              f"{floors[name]:.3f}{short}: " + " ".join(f"{v:.3f}" for v in r))
    print(f"  ratio this tree / {other}: {result['ratio']:.3f} of the medians, {paired:.3f} the median of "
          f"each round's, {result['floor_ratio']:.3f} of the floors")
    return 0


if __name__ == "__main__":
    sys.exit(main())
