"""Compile the closed loop for another model family in a helper process, beside this one.

A first run on a machine compiles :func:`smrac.step.simulate` once per model family
(:func:`smrac.batch.model_family`: the Model's tuples make each family a type of its own). numba
compiles under one lock per process, so a live loop that wants both families ready compiled them one
after the other. A helper process compiles the other family into numba's disk cache on the other
core meanwhile, and the loop loads it from there when it first needs it.

The helper runs :func:`main`, given the family's pickled :class:`~smrac.config.SimConfig`
on its standard input; it builds the system, steps it once (which compiles and caches its kernels)
and exits. Nothing is shared with it but the cache's files.
"""

from __future__ import annotations

import os
import pathlib
import pickle
import subprocess
import sys
import tempfile
from typing import IO, Any

import numpy as np

from smrac._jit import load_cached
from smrac.config import SimConfig
from smrac.step import simulate
from smrac.system import System, build

__all__ = ["Helper", "compile_loop", "is_compiled", "main", "start_helper"]


def _one_step(system: System) -> tuple[Any, ...]:
    """The arguments of one :func:`simulate` step of ``system`` (from rest, no hand)."""
    width = len(system.layout.LOG_COLUMNS)
    hands = np.full((1, system.model.n_axes), np.nan)
    return (system.model, system.table, system.initial_state(), hands, np.empty((1, width)), system.arm.arrays)


def is_compiled(system: System) -> bool:
    """Whether ``system``'s closed loop is compiled here or in numba's disk cache (loaded if so)."""
    return load_cached(simulate, *_one_step(system))


def compile_loop(system: System) -> None:
    """Compile (or load) ``system``'s closed loop: one step of :func:`simulate`."""
    simulate(*_one_step(system))


class Helper:
    """A helper process compiling one family's closed loop (:func:`start_helper`)."""

    def __init__(self, process: subprocess.Popen[bytes], err: IO[bytes]) -> None:
        self._process = process
        self._err = err
        self._stopped = False

    def done(self) -> bool:
        return self._process.poll() is not None

    def wait(self, timeout: float) -> bool:
        """Wait at most ``timeout`` s; whether it has ended."""
        try:
            self._process.wait(timeout)
        except subprocess.TimeoutExpired:
            return False
        return True

    def failure(self) -> str | None:
        """Once ended: None if it compiled (or was stopped), else why not (the last line it wrote, and its
        exit status)."""
        if self._stopped or self._process.poll() in (None, 0):
            return None
        self._err.seek(0)
        lines = [line for line in self._err.read().decode(errors="replace").splitlines() if line.strip()]
        return f"{lines[-1] if lines else 'no message'} (exit status {self._process.returncode})"

    def stop(self) -> None:
        """Kill it if it still runs; close its files. Idempotent."""
        self._stopped = True
        if self._process.poll() is None:
            self._process.kill()
            self._process.wait()
        self._err.close()


def start_helper(config: SimConfig) -> Helper:
    """A helper process that compiles the closed loop of ``config`` into numba's disk cache."""
    env = dict(os.environ)
    here = str(pathlib.Path(__file__).resolve().parents[1])  # the same smrac as this process
    env["PYTHONPATH"] = os.pathsep.join([here, *filter(None, [env.get("PYTHONPATH")])])
    payload = pickle.dumps(config)  # first: a config that does not pickle leaves no child behind
    err = tempfile.TemporaryFile()  # noqa: SIM115 (the Helper closes it) a file, not a pipe: a chatty helper never blocks
    try:
        process = subprocess.Popen([sys.executable, "-c", "import smrac.warmup as w; w.main()"],
                                   stdin=subprocess.PIPE,
                                   stdout=subprocess.DEVNULL, stderr=err, env=env)
    except OSError:
        err.close()
        raise
    assert process.stdin is not None
    try:
        process.stdin.write(payload)
        process.stdin.close()
    except OSError:  # it died at once; its exit status says so
        pass
    return Helper(process, err)


def main() -> None:
    """The helper: compile the closed loop of the SimConfig pickled on standard input."""
    config = pickle.loads(sys.stdin.buffer.read())  # from start_helper, over our own pipe
    compile_loop(build(config))
