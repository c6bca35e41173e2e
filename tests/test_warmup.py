"""A first live run on a machine: the other model family compiles in a helper process (smrac.warmup).

Run in a process of its own with an empty numba cache, so that nothing is compiled yet: the loop must
start on its own family's compile, and a switch to the other family must load the helper's kernels
from the cache, compiling nothing in the loop's process.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import textwrap

ROOT = pathlib.Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import json, time
    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop
    from smrac import warmup
    from smrac.system import build
    import dataclasses

    loop = RealtimeLoop(SimConfig(), scenario="drag", realtime=True, warm=False)
    other = build(dataclasses.replace(loop.system.config, controller="compliant"))
    loop.start()
    while loop.compiling.is_set():
        time.sleep(0.05)
    helpers = len(loop._helpers)
    from smrac.step import simulate
    misses_before = sum(simulate.stats.cache_misses.values())
    loop.set_controller("compliant")
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        snap = loop.snapshot()
        if snap.controller == "compliant" and snap.t > 0.05 and not loop.compiling.is_set():
            break
        time.sleep(0.05)
    out = {"helpers": helpers, "misses_before": misses_before,
           "misses_after": sum(simulate.stats.cache_misses.values()),
           "hits": sum(simulate.stats.cache_hits.values()), "t": loop.snapshot().t,
           "controller": loop.snapshot().controller, "events": [e for _, e in loop.events],
           "error": loop.snapshot().error, "helpers_left": len(loop._helpers)}
    loop.stop()
    print(json.dumps(out))
""")


def test_a_cold_start_compiles_the_other_family_beside_the_loop(tmp_path: pathlib.Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=tmp_path, capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["helpers"] == 1  # cold: the other family went to a helper
    assert out["misses_before"] == 1  # this process compiled its own family's loop, once
    assert out["controller"] == "compliant" and out["t"] > 0.05 and out["error"] is None
    assert out["misses_after"] == 1  # ... and not the other's: that came from the helper, through the cache
    assert out["hits"] >= 1
    assert out["helpers_left"] == 0
    assert not any("helper failed" in e for e in out["events"]), out["events"]
