"""A first live run on a machine: another model family compiles in a helper process (smrac.warmup).

The seven built-in controllers share one family; a custom partition of four cells gives the switched
ones another. Run in a process of its own with an empty numba cache, so that nothing is compiled yet:
the loop must start on its own family's compile, and a switch to the other family must load the
helper's kernels from the cache, compiling nothing in the loop's process.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import textwrap

import pytest

from smrac.reference import Cell, Partition
from tests.support.dashboard import poll

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: The seven controllers share one model family (smrac.model.FAMILY). A partition of four cells gives the
#: switched ones (paper here) a family of their own, which the fixed ones (one cell, padded) cannot share.
_T = 0.036
FOUR_CELLS = Partition(cells=(
    Cell(rows=((1.0, 0.0, -_T), (-1.0, 0.0, -_T)), strict=(False, False), model=0),
    Cell(rows=((-1.0, 0.0, _T), (0.0, 1.0, 0.0)), strict=(True, False), model=1),
    Cell(rows=((-1.0, 0.0, _T), (0.0, -1.0, 0.0)), strict=(True, True), model=1),
    Cell(rows=((1.0, 0.0, _T),), strict=(True,), model=1)))

SCRIPT = textwrap.dedent("""
    import json, time
    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop
    from tests.test_warmup import FOUR_CELLS

    loop = RealtimeLoop(SimConfig(partition=FOUR_CELLS), scenario="drag", realtime=True, warm=False)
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


@pytest.mark.slow
def test_a_cold_start_compiles_the_other_family_beside_the_loop(tmp_path: pathlib.Path) -> None:
    """In the loop's thread (the dashboard's ``warm=False``). The constructor's wait for the same helper
    (``warm=True``) is :func:`test_the_constructor_waits_for_the_helper_and_the_loop_then_needs_none`."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["helpers"] == 1  # cold: the other family went to a helper ...
    assert out["misses_before"] == 1  # this process compiled its own family's loop, once
    assert out["controller"] == "compliant" and out["t"] > 0.05 and out["error"] is None
    assert out["misses_after"] == 1  # ... and not the other's: that came from the helper, through the cache
    assert out["hits"] >= 1
    assert out["helpers_left"] == 0
    assert not any("helper failed" in e for e in out["events"]), out["events"]
    assert not any(e.startswith("behind") for e in out["events"]), out["events"]  # the wait is not a backlog


def _fake_helpers(monkeypatch: pytest.MonkeyPatch, code: str) -> None:
    """The fixed controllers count as a family of their own, every family as uncompiled, and a family's
    helper is ``python -c code`` instead of a compile. (The families are one type, compiled by the loop's
    first compile: the loop's own compile of the "other" is a load from the cache, not a second compile.)"""
    from smrac import batch, realtime, warmup

    monkeypatch.setattr(realtime, "model_family",
                        lambda system: (*batch.model_family(system), system.model.adaptive))

    def fake(config: object) -> warmup.Helper:
        err = tempfile.TemporaryFile()  # noqa: SIM115 (the Helper closes it)
        return warmup.Helper(subprocess.Popen([sys.executable, "-c", code], stderr=err), err)

    monkeypatch.setattr(realtime, "is_compiled", lambda system: False)
    monkeypatch.setattr(realtime, "start_helper", fake)


def test_the_constructor_waits_for_the_helper_and_the_loop_then_needs_none(monkeypatch: pytest.MonkeyPatch,
                                                                          tmp_path: pathlib.Path) -> None:
    """``warm=True`` (every face but the dashboard): the constructor returns once the other family's helper
    (here one that ends 1 s after the loop's own compile) has ended and its kernels are loaded, so the loop
    starts with no helper left and a switch to that family waits for nothing. The helper's real compile,
    and the load of its kernels through the cache, are
    :func:`test_a_cold_start_compiles_the_other_family_beside_the_loop`'s."""
    from smrac import realtime
    from smrac.config import SimConfig

    go, done = tmp_path / "go", tmp_path / "helper-done"
    compile_loop = realtime.compile_loop

    def own_compile_then_go(system: object) -> None:  # the helper finishes only after the loop's own compile
        compile_loop(system)
        go.touch()

    monkeypatch.setattr(realtime, "compile_loop", own_compile_then_go)
    _fake_helpers(monkeypatch, textwrap.dedent(f"""
        import pathlib, time
        go, done = pathlib.Path({str(go)!r}), pathlib.Path({str(done)!r})
        while not go.exists():
            time.sleep(0.01)
        time.sleep(1.0)
        done.touch()
    """))
    loop = realtime.RealtimeLoop(SimConfig(), scenario="drag", realtime=False, warm=True)
    assert done.exists()  # waited for, not stopped: a helper still running on return is killed
    assert loop._helpers == {} and not loop.compiling.is_set()
    loop.start()
    try:
        poll(lambda: loop.snapshot().t > 0.05, 60.0)
        loop.set_controller("compliant")
        poll(lambda: loop.snapshot().controller == "compliant" and loop.snapshot().t > 0.1, 60.0)
        assert loop.compile_seconds is None  # the switch did not wait
        assert loop.snapshot().error is None
        assert not any("helper" in e for _, e in loop.events), list(loop.events)
    finally:
        loop.stop()


def test_a_helper_that_fails_is_named_and_its_family_compiled_in_the_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """A helper that dies (here: one that exits 1 at once) costs a compile in the loop's thread, never the
    switch: the loop runs the other family and its events say why the helper did not help."""
    from smrac import realtime
    from smrac.config import SimConfig

    _fake_helpers(monkeypatch, "import sys; sys.exit('no compiler here')")
    loop = realtime.RealtimeLoop(SimConfig(), scenario="drag", realtime=False, warm=False)
    loop.start()
    try:
        poll(lambda: not loop.compiling.is_set() and loop.snapshot().t > 0.0, 600.0)
        assert len(loop._helpers) == 1
        loop.set_controller("compliant")
        poll(lambda: loop.snapshot().controller == "compliant" and loop.snapshot().t > 0.05
             and not loop.compiling.is_set(), 600.0)
        assert loop.snapshot().error is None
        failed = [e for _, e in loop.events if "helper failed" in e]
        assert failed == ["the compile helper failed: no compiler here (exit status 1)"]
        assert loop._helpers == {}
    finally:
        loop.stop()


def test_the_wait_for_a_helper_is_not_a_backlog(monkeypatch: pytest.MonkeyPatch) -> None:
    """A switch that waits 2.5 s for its family's helper resumes in real time: the paced loop does not
    count the wait as sim time it fell behind on (no "behind" event, no burst of catch-up steps)."""
    from smrac import realtime
    from smrac.config import SimConfig

    _fake_helpers(monkeypatch, "import time; time.sleep(2.5)")
    loop = realtime.RealtimeLoop(SimConfig(), scenario="drag", realtime=True, warm=False)
    loop.start()
    try:
        poll(lambda: not loop.compiling.is_set() and loop.snapshot().t > 0.2, 600.0)
        loop.set_controller("compliant")  # its helper still sleeps: the loop waits for it
        poll(lambda: loop.compiling.is_set(), 60.0)
        poll(lambda: loop.snapshot().controller == "compliant" and not loop.compiling.is_set(), 600.0)
        assert loop.compile_seconds is not None and loop.compile_seconds > 1.0
        poll(lambda: loop.snapshot().t > 0.5, 60.0)
        assert not any(e.startswith("behind") for _, e in loop.events), list(loop.events)
    finally:
        loop.stop()


def test_the_seven_controllers_need_no_helper(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the built-in models and partition every controller is one family (smrac.model.FAMILY): even on
    a machine where nothing counts as compiled, the loop starts no helper, and a switch to a fixed
    controller needs no other specialisation of the loop's kernel (none compiled, none loaded)."""
    from smrac import realtime
    from smrac.config import SimConfig
    from smrac.step import simulate

    started: list[object] = []
    monkeypatch.setattr(realtime, "is_compiled", lambda system: False)
    monkeypatch.setattr(realtime, "start_helper", lambda config: started.append(config))
    loop = realtime.RealtimeLoop(SimConfig(), scenario="drag", realtime=False, warm=False)
    loop.start()
    try:
        poll(lambda: not loop.compiling.is_set() and loop.snapshot().t > 0.0, 600.0)
        kinds = len(simulate.overloads)  # specialisations in this process, compiled or loaded
        loop.set_controller("cbf")
        poll(lambda: loop.snapshot().controller == "cbf" and loop.snapshot().t > 0.05, 60.0)
        assert len(simulate.overloads) == kinds
        assert started == [] and loop._helpers == {}
    finally:
        loop.stop()
