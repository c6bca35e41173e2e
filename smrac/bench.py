"""Per-step cost of the full closed loop, compiled versus the plain-numpy formulation; and of a sweep.

The numpy formulation is a speed baseline and a test oracle, not part of the
library: it lives in ``benchmarks/numpy_loop.py`` of the source tree and is
loaded from there. Installed without the source tree, the bench times the
compiled loop alone and says so.

:func:`bench_sweep` (``smrac bench --sweep``) times what a sweep costs: µs per
scenario-step per core of a batch of 1000 scenarios on 1 and 2 threads, the
scaling between them, and the sweep on a local Dask cluster against in-process.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import pathlib
import statistics
import time
from typing import Any

import numpy as np

from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.step import LOG_COLUMNS, simulate
from smrac.sweep import Axis, Sweep, iter_chunks, run_chunk
from smrac.system import System, build

__all__ = ["CONTROLLER_ARMS", "ArmBenchResult", "BenchResult", "SweepBenchResult", "bench", "bench_arm",
           "bench_controller_object", "bench_sweep", "latency_figures", "robot_controller", "time_calls"]

TARGET_US = 15.0  # the core's speed target: at most 15 µs per step
BASELINE = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_loop.py"


def numpy_baseline() -> Any:
    """The ``NumpyLoop`` class of ``benchmarks/numpy_loop.py``, or None outside a source checkout."""
    if not BASELINE.is_file():
        return None
    spec = importlib.util.spec_from_file_location("smrac_numpy_baseline", BASELINE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.NumpyLoop


@dataclasses.dataclass(frozen=True)
class BenchResult:
    compiled_us: float  # median µs per step of the compiled loop
    compiled_runs_us: tuple[float, ...]
    numpy_us: float  # median µs per step of the numpy 2×2 formulation (NaN: not in this install)
    numpy_runs_us: tuple[float, ...]
    ratio: float  # numpy / compiled
    steps_compiled: int
    steps_numpy: int
    paper_run_s: float  # wall time of 60 s of the paper scenario at the compiled speed
    target_us: float = TARGET_US
    run_us: float = math.nan  # median µs per step of sim.run (ours: the compiled plant), same run as mujoco_us
    mujoco_us: float = math.nan  # median µs per step of sim.run with --plant mujoco (NaN: not installed)

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def bench(repeats: int = 5, steps: int = 60_000, numpy_steps: int = 2_000) -> BenchResult:
    """Time the paper scenario's closed loop (both axes, controller, arm) per step."""
    system = build(SimConfig(duration=steps * 1e-3))
    hands = np.full((1, 2), np.nan)
    log = np.empty((steps, len(LOG_COLUMNS)))
    simulate(system.model, system.table, system.initial_state(), hands, log[:10])  # load or compile
    compiled = []
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        simulate(system.model, system.table, state, hands, log)
        compiled.append((time.perf_counter() - t0) / steps * 1e6)
    slow = _time_numpy(system, max(1, repeats // 2), numpy_steps)
    c, s = statistics.median(compiled), statistics.median(slow)
    ours, theirs = _time_plants(max(1, repeats // 2))
    return BenchResult(c, tuple(compiled), s, tuple(slow), s / c, steps, numpy_steps,
                       paper_run_s=c * 60_000 / 1e6, run_us=ours, mujoco_us=theirs)


def _time_plants(repeats: int, duration: float = 2.0) -> tuple[float, float]:
    """Median µs per step of sim.run on 2 s of the paper run, our plant and MuJoCo's, alternated in one run."""
    from smrac.sim import run

    try:
        import mujoco  # noqa: F401
    except ImportError:
        return math.nan, math.nan
    systems = [build(SimConfig(duration=duration, plant=p)) for p in ("smrac", "mujoco")]
    times: list[list[float]] = [[], []]
    for _ in range(repeats):
        for k, system in enumerate(systems):
            result = run(system)
            times[k].append(result.summary.wall_time / result.summary.steps * 1e6)
    return statistics.median(times[0]), statistics.median(times[1])


def _time_numpy(system: System, repeats: int, steps: int) -> list[float]:
    """µs per step of the numpy formulation, per repeat; [NaN] when it is not installed."""
    baseline = numpy_baseline()
    if baseline is None:
        return [math.nan]
    loop = baseline(system)
    times = []
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        for _ in range(steps):
            state = loop.step(state)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return times


# --- any arm: the closed loop against pinocchio's dynamics terms ------------------------------------


@dataclasses.dataclass(frozen=True)
class ArmBenchResult:
    arm: str
    joints: int
    axes: int
    step_us: float  # median µs per closed-loop step (the controller's terms, the admittance, the plant's RK4)
    step_runs_us: tuple[float, ...]
    pinocchio_us: float  # median µs per state of pinocchio's crba + nle + frame Jacobian from Python (NaN: none)
    ratio: float  # step_us / pinocchio_us
    steps: int
    repeats: int

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def bench_arm(config: SimConfig, repeats: int = 5, steps: int = 5_000) -> ArmBenchResult:
    """µs per closed-loop step of ``config``'s arm under the paper's force, and, in the same run on the states
    the loop visited, pinocchio's own ``crba + nonLinearEffects + computeFrameJacobian`` called from Python."""
    system = build(dataclasses.replace(config, duration=steps * float(config.dt)))
    lay = system.layout
    hands = np.full((1, lay.n_axes), np.nan)
    log = np.empty((steps, len(lay.LOG_COLUMNS)))
    simulate(system.model, system.table, system.initial_state(), hands, log[:10], system.arm.arrays)  # load or compile
    ours, theirs = [], []
    q = qd = np.zeros((0, lay.n_joints))
    for _ in range(repeats):
        state = system.initial_state()
        t0 = time.perf_counter()
        done, _ = simulate(system.model, system.table, state, hands, log, system.arm.arrays)
        ours.append((time.perf_counter() - t0) / max(done, 1) * 1e6)
        q = log[:done, lay.columns("q")]
        qd = np.asarray(np.gradient(q, float(config.dt), axis=0)) if done > 1 else np.zeros_like(q)
        theirs.append(_time_pinocchio(system, q, qd))
    step_us, pin_us = statistics.median(ours), statistics.median(theirs)
    return ArmBenchResult(system.arm.name, lay.n_joints, lay.n_axes, step_us, tuple(ours), pin_us, step_us / pin_us,
                          steps, repeats)


def _time_pinocchio(system: System, q: np.ndarray, qd: np.ndarray) -> float:
    """µs per state of pinocchio's dynamics terms on ``q``, ``qd`` (NaN without pinocchio)."""
    try:
        import pinocchio as pin
    except ImportError:
        return math.nan
    arm = system.arm
    model = pin.buildModelFromUrdf(str(arm.urdf))
    off = [model.getJointId(n) for n in model.names[1:] if n not in arm.joint_names]
    if off:
        model = pin.buildReducedModel(model, off, pin.neutral(model))
    ee = arm.ee_frame
    data, frame, world = model.createData(), model.getFrameId(ee), pin.LOCAL_WORLD_ALIGNED
    rows = [np.ascontiguousarray(v) for v in q[::max(1, q.shape[0] // 2000)]]
    rates = [np.ascontiguousarray(v) for v in qd[::max(1, q.shape[0] // 2000)]]
    t0 = time.perf_counter()
    for a, b in zip(rows, rates, strict=True):
        pin.crba(model, data, a)
        pin.nonLinearEffects(model, data, a, b)
        pin.computeFrameJacobian(model, data, a, frame, world)
    return (time.perf_counter() - t0) / max(len(rows), 1) * 1e6


# --- the sweep: many scenarios per core, threads, and Dask ----------------------------------------

SWEEP_TARGET_US = 0.5  # at most 0.5 µs per scenario-step per core, in a batch of B = 1000
SCALING_TARGET = 1.8  # at least 1.8x from 1 thread to 2
DASK_TARGET_PCT = 15.0  # the sweep on Dask at most 15 % slower than in-process on as many cores
DASK_SETUP = "LocalCluster of 2 worker processes x 1 thread against in-process on 2 threads"


@dataclasses.dataclass(frozen=True)
class SweepBenchResult:
    """One ``smrac bench --sweep``: each figure a median over ``repeats``, all measured in the same run.

    µs per scenario-step per core is wall time × threads / scenario-steps taken. The Dask
    overhead compares the whole sweep (each chunk's set-up of its scenarios, its batch and
    its rows) on the cluster against the same chunks in this process; the cluster's
    start-up and each worker's first load (import, kernels) are left out, and given apart.
    The Dask figures are None where Dask is not installed.
    """

    scenarios: int
    steps: int  # scenario-steps of one batch: B × duration / dt, less those of scenarios that stopped
    duration_s: float
    repeats: int
    us_1_thread: float  # µs per scenario-step per core: run_batch on 1 thread
    us_2_threads: float  # the same on 2 threads
    scaling: float  # wall time on 1 thread / on 2 threads
    runs_1_thread_s: tuple[float, ...]
    runs_2_threads_s: tuple[float, ...]
    cores_2_threads: float  # CPU time / wall time of the 2-thread runs: below 2, the machine lent fewer cores
    load_average: float  # of the machine over the minute before: a shared machine's noise
    dask_scenarios: int  # of the sweep that the Dask comparison runs
    dask_duration_s: float
    chunks: int
    dask_overhead_pct: float | None = None  # (Dask / in-process − 1) × 100, of the median wall times
    dask_s: float | None = None
    in_process_s: float | None = None
    dask_runs_s: tuple[float, ...] = ()
    in_process_runs_s: tuple[float, ...] = ()
    dask_start_s: float | None = None  # the cluster's start-up: not counted
    dask_first_load_s: float | None = None  # both workers' first chunk (of one scenario), at once: not counted
    dask: str = DASK_SETUP
    target_us: float = SWEEP_TARGET_US
    target_scaling: float = SCALING_TARGET
    target_dask_pct: float = DASK_TARGET_PCT

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def bench_sweep(scenarios: int = 1000, duration: float = 2.0, repeats: int = 5, dask: bool = True,
                dask_scenarios: int = 200, dask_duration: float = 20.0) -> SweepBenchResult:
    """Time a batch of ``scenarios`` paper scenarios on 1 and 2 threads, and a sweep on Dask and in-process.

    The scenarios differ in force_amplitude only (7 to 8 N), so that each is a system of
    its own and all cost about the same. ``dask``: also the Dask comparison, if installed,
    on a sweep of ``dask_scenarios`` × ``dask_duration`` s: scenarios as long as a real
    sweep's, because each costs ~0.35 ms of Python to set up, serial in one process and
    parallel over the workers, which at 2 s is 40 % of its compiled steps and at 20 s 4 %.
    """
    from smrac.batch import run_batch

    if scenarios < 1:
        raise ConfigError("scenarios", scenarios, "must be at least 1")
    if repeats < 1:
        raise ConfigError("repeats", repeats, "must be at least 1")
    load = os.getloadavg()[0]
    amplitudes = tuple(float(a) for a in np.linspace(7.0, 8.0, scenarios)) if scenarios > 1 else (7.5,)
    sweep = Sweep(base=SimConfig(), grid=(Axis("force_amplitude", amplitudes),), duration=duration)
    systems = [build(sweep.config(i)) for i in range(scenarios)]
    run_batch(systems[:2], threads=2)  # load or compile
    walls: dict[int, list[float]] = {1: [], 2: []}
    cores: list[float] = []
    steps = 0
    for _ in range(repeats):
        for threads in (1, 2):  # alternated, so that both see the same noise
            t0, c0 = time.perf_counter(), time.process_time()
            result = run_batch(systems, threads=threads)
            wall = time.perf_counter() - t0
            walls[threads].append(wall)
            if threads == 2:
                cores.append((time.process_time() - c0) / wall)
            steps = int(result.steps.sum())
    one, two = statistics.median(walls[1]), statistics.median(walls[2])
    if dask_scenarios < 1:
        raise ConfigError("dask_scenarios", dask_scenarios, "must be at least 1")
    dask_amplitudes = tuple(float(a) for a in np.linspace(7.0, 8.0, dask_scenarios)) if dask_scenarios > 1 else (7.5,)
    dask_sweep = Sweep(base=SimConfig(), grid=(Axis("force_amplitude", dask_amplitudes),), duration=dask_duration,
                       chunk=math.ceil(dask_scenarios / 4))  # 4 chunks: 2 for each of 2 workers
    on_dask = _dask_overhead(dask_sweep, repeats) if dask and importlib.util.find_spec("distributed") else {}
    return SweepBenchResult(
        scenarios=scenarios, steps=steps, duration_s=duration, repeats=repeats,
        us_1_thread=one / max(steps, 1) * 1e6, us_2_threads=2 * two / max(steps, 1) * 1e6, scaling=one / two,
        runs_1_thread_s=tuple(walls[1]), runs_2_threads_s=tuple(walls[2]), cores_2_threads=statistics.median(cores),
        load_average=load, dask_scenarios=dask_scenarios, dask_duration_s=dask_duration,
        chunks=len(dask_sweep.chunks()), **on_dask)


def _dask_overhead(sweep: Sweep, repeats: int) -> dict[str, Any]:
    """The Dask fields of :class:`SweepBenchResult`: ``sweep`` on a LocalCluster of 2 × 1 and here on 2 threads."""
    from distributed import Client

    from smrac.distributed import local_cluster, run_on

    todo = range(len(sweep.chunks()))
    run_chunk(sweep, 0, 1, threads=2)  # this process's first load (the certificate of the sweep's base)
    t0 = time.perf_counter()
    cluster = local_cluster(2, 1)
    try:
        client = Client(cluster, set_as_default=False)
        started = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()  # each worker's first chunk loads smrac and the kernels
            client.gather([client.submit(run_chunk, sweep, 0, 1, 1, workers=[w], pure=False)
                           for w in client.scheduler_info()["workers"]])
            first = time.perf_counter() - t0
            on_dask, in_process = [], []
            for _ in range(repeats):  # alternated
                t0 = time.perf_counter()
                list(run_on(client, sweep, todo))
                on_dask.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                list(iter_chunks(sweep, todo, threads=2))
                in_process.append(time.perf_counter() - t0)
        finally:
            client.close()
    finally:
        cluster.close()
    d, p = statistics.median(on_dask), statistics.median(in_process)
    return {"dask_overhead_pct": (d / p - 1) * 100, "dask_s": d, "in_process_s": p, "dask_runs_s": tuple(on_dask),
            "in_process_runs_s": tuple(in_process), "dask_start_s": started, "dask_first_load_s": first}


# --- the controller object's latency (smrac bench --controller-object) ----------------------------------------

#: The arms timed, each in a configuration that builds (the Panda's certifies: the README's caps).
CONTROLLER_ARMS: dict[str, dict[str, Any]] = {
    "two_link": {},
    "three_link": {"arm": "three_link"},
    "panda": {"arm": "panda", "controller": "certified", "f_max": 1.5, "limit": 0.1, "accel_limit": 3.0,
              "brake_decel": 3.0, "speed_limit": 0.5},
}
#: [µs] the Panda's p99.9 per call: required (issue 26), and the goal.
CONTROLLER_REQUIRED_US, CONTROLLER_GOAL_US = 100.0, 20.0
#: Under SCHED_FIFO, a rest of _REST_S after every _REST_EVERY calls (untimed): a FIFO task that runs for
#: 0.95 s of a second is throttled for the rest of it by the kernel (sched_rt_runtime_us), a 50 ms stall
#: that is the kernel's, not the controller's. A robot's loop waits for each packet anyway.
_REST_EVERY, _REST_S = 2000, 0.02


def _spin() -> None:  # pragma: no cover - a burner process
    while True:
        pass


def robot_controller(arm: str) -> Any:
    """The controller object of ``arm`` (a key of CONTROLLER_ARMS) with a Franka's conventions, built and compiled."""
    from smrac.realtime_controller import Controller, RobotConventions

    if arm not in CONTROLLER_ARMS:
        raise ConfigError("arm", arm, f"must be one of {', '.join(CONTROLLER_ARMS)}")
    return Controller(SimConfig(**CONTROLLER_ARMS[arm]), RobotConventions.franka())


def time_calls(c: Any, calls: int, rest: bool = False) -> np.ndarray:
    """ns per ``update`` (int64, (calls,)): ``calls`` of them against our plant (the step's RK4, advanced between
    the calls, untimed) under the paper's force, the garbage collector off, as a robot's loop would run it;
    ``rest``: a pause of _REST_S every _REST_EVERY calls (under SCHED_FIFO)."""
    import gc

    from smrac.plant_step import plant_rk4
    from smrac.robot.dynamics import ABA_COLUMNS

    m, lay = c.system.model, c.layout
    c.reset()
    q, qd = c.command.state[lay.Q].copy(), c.command.state[lay.QD].copy()
    f, f_true = np.zeros(6), np.zeros(3)
    f_cols = lay.columns("f")
    arm = c.system.arm.arrays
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
            f_true[: len(f_cols)] = command.row[f_cols]
            plant_rk4(m, arm, applied, f_true, q, qd, q_next, qd_next, work, stages)
            q[:], qd[:] = q_next, qd_next
    finally:
        if gc_was:
            gc.enable()
    return ns


def latency_figures(ns: np.ndarray) -> dict[str, float]:
    """Median, p99, p99.9 and the worst [µs] of per-call times [ns], and the number of calls."""
    us = ns / 1e3
    p50, p99, p999 = np.percentile(us, [50.0, 99.0, 99.9])
    return {"median_us": float(p50), "p99_us": float(p99), "p999_us": float(p999), "max_us": float(us.max()),
            "calls": int(ns.size)}


def bench_controller_object(arms: tuple[str, ...] = tuple(CONTROLLER_ARMS), calls: int = 1_000_000,
                            burners: int = 1, fifo: bool = False,
                            progress: Any = None) -> dict[str, Any]:
    """The controller object's latency per call, per arm, beside ``burners`` spinning processes (so that it shares
    its core as on a loaded robot PC); ``fifo``: the timed loop under SCHED_FIFO (root). Every controller is built
    and warmed before the burners start. Returns the figures per arm, the 1-minute load before and after, and the
    Panda's verdict against CONTROLLER_REQUIRED_US and CONTROLLER_GOAL_US. ``progress(arm)`` is called before
    each arm's timing."""
    import multiprocessing

    if calls < 1:
        raise ConfigError("calls", calls, "must be >= 1")
    if burners < 0:
        raise ConfigError("burners", burners, "must be >= 0")
    controllers = {arm: robot_controller(arm) for arm in arms}
    for c in controllers.values():
        time_calls(c, 2000)  # warm: the entry points and the plant's kernels loaded
    spinning = [multiprocessing.get_context("spawn").Process(target=_spin, daemon=True) for _ in range(burners)]
    for b in spinning:
        b.start()
    results: dict[str, Any] = {"load_before": os.getloadavg()[0], "burners": burners, "fifo": fifo,
                               "cpus": os.cpu_count()}
    try:
        if fifo:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        time.sleep(1.0)  # the burners spinning
        for arm, c in controllers.items():
            if progress is not None:
                progress(arm)
            results[arm] = latency_figures(time_calls(c, calls, rest=fifo))
    finally:
        if fifo:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        for b in spinning:
            b.terminate()
            b.join()
    results["load_after"] = os.getloadavg()[0]
    if "panda" in results:
        p999 = results["panda"]["p999_us"]
        results["required_ok"] = p999 <= CONTROLLER_REQUIRED_US
        results["goal_ok"] = p999 <= CONTROLLER_GOAL_US
    return results
