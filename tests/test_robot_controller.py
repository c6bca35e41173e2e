"""The controller object (smrac.realtime_controller): ``smrac run``'s step behind a robot's interface.

Stepped against our own plant (the step's RK4, advanced by the test with the torque the object returns and
the force it logged), it reproduces ``smrac run``'s CSV, written by the command line's own path, in every
column: the paper run, the planar three-link and the Panda under the certified controller. Then what a robot
needs of it: no allocation per call, a first command of zero ramped at the rate limit, the clamp, the torque
without gravity (against MuJoCo's gravity on the same URDF), its clock (missed cycles, a stall) and a
latched stop.
"""

from __future__ import annotations

import gc
import math
import os
import pathlib
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac.cli import build_parser, config_from_args, main
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.plant_step import plant_rk4
from smrac.realtime_controller import (
    CLOCK_JUMP,
    EVENT_CAUGHT_UP,
    EVENT_CLAMPED,
    EVENT_FIRST,
    EVENT_HELD,
    EVENT_RATE_LIMITED,
    EVENT_STOPPED,
    Command,
    Controller,
    RobotConventions,
    uncovered,
)
from smrac.step import OK, OVER_LIMIT

Arr = NDArray[np.float64]

#: The brief's bar; the object runs the run's own compiled step, so it holds in fact bit for bit.
_TOLERANCE = 1e-12
PANDA = ("--arm panda --controller certified --f-max 1.5 --limit 0.1 --accel-limit 3 --brake-decel 3 "
         "--speed-limit 0.5")


def _config(argv: str) -> SimConfig:
    return config_from_args(build_parser().parse_args(["run", *argv.split()]))


def _smrac_run_csv(tmp: pathlib.Path, argv: str) -> Arr:
    out = tmp / "run.csv"
    assert main(["run", *argv.split(), "--out", str(out)]) == 0
    return np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)


def _paper_force(c: Controller) -> Callable[[float, Arr], None]:
    """The paper's force F = (a sin ωt, a cos ωt) as the robot's sensor would read it (the step saturates it)."""
    m = c.system.model

    def force(t: float, f: Arr) -> None:
        f[0], f[1] = m.force_a * math.sin(m.force_b * t), m.force_a * math.cos(m.force_b * t)

    return force


def _drive(c: Controller, steps: int) -> Arr:
    """``steps`` cycles of the object against our plant: each advanced by the step's own RK4 under the torque
    sent and the true force the row logged. The CSV prefix of each row."""
    m, lay = c.system.model, c.layout
    force = _paper_force(c)
    q, qd = c.command.state[lay.Q].copy(), c.command.state[lay.QD].copy()
    f, f_true = np.zeros(3), np.zeros(3)
    f_cols = lay.columns("f")
    rows = np.empty((steps, len(lay.CSV_COLUMNS)))
    q_next, qd_next = np.empty_like(q), np.empty_like(qd)
    for k in range(steps):
        force(k * m.dt, f)
        command = c.update(q, qd, f, m.dt)
        assert command.ok, command.status_text()
        rows[k] = command.row[: rows.shape[1]]
        f_true[: len(f_cols)] = command.row[f_cols]
        plant_rk4(m, c.system.arm.arrays, command.torque, f_true, q, qd, q_next, qd_next)
        q[:], qd[:] = q_next, qd_next
    return rows


@pytest.fixture(scope="module")
def panda() -> Controller:
    return Controller(_config(PANDA), RobotConventions.franka())


@pytest.mark.slow
@pytest.mark.parametrize("argv", ["--scenario paper", "--arm three_link --duration 10", f"{PANDA} --duration 10"],
                         ids=["paper", "three_link", "panda-certified"])
def test_the_object_against_our_plant_reproduces_smrac_run(tmp_path: pathlib.Path, argv: str) -> None:
    reference = _smrac_run_csv(tmp_path, argv)
    c = Controller(_config(argv), RobotConventions.simulation())
    rows = _drive(c, reference.shape[0])
    lay = c.layout
    hand = lay.columns("hand")  # NaN in both: no hand coupled
    assert rows.shape == reference.shape and np.all(np.isnan(rows[:, hand])) and np.all(np.isnan(reference[:, hand]))
    rest = [k for k in range(rows.shape[1]) if k not in hand]
    assert np.all(np.isfinite(rows[:, rest]))
    assert np.abs(rows[:, rest] - reference[:, rest]).max() <= _TOLERANCE
    assert c.command.steps == reference.shape[0]
    # and the run did something: the admittance moved, the torque is not zero
    assert np.abs(reference[:, lay.COL["d1_x"]]).max() > 1e-3
    assert np.abs(reference[:, lay.columns("tau")]).max() > 0.1


def _blocks_over(calls: int, update: Callable[[], object]) -> int:
    gc.collect()
    before = sys.getallocatedblocks()
    for _ in range(calls):
        update()
    return sys.getallocatedblocks() - before


def test_a_thousand_calls_allocate_no_python_block(panda: Controller) -> None:
    """After a warm-up, 1000 calls and 10 000 calls leave the same few blocks beyond those of an empty loop
    (one, whatever the count: not per call, where one allocation per call would leave 1000). The least of
    three rounds each: another thread of the process may allocate meanwhile."""
    panda.reset()
    lay = panda.layout
    q, dq, f = panda.command.state[lay.Q].copy(), np.zeros(lay.n_joints), np.zeros(6)

    def update() -> Command:
        return panda.update(q, dq, f, 1e-3)

    def empty() -> Command:
        return panda.command

    _blocks_over(2000, update)
    extra = {calls: min(_blocks_over(calls, update) for _ in range(3)) - min(_blocks_over(calls, empty)
                                                                          for _ in range(3))
             for calls in (1000, 10_000)}
    assert panda.command.ok
    assert extra[1000] <= 2 and extra[10_000] <= extra[1000], extra


_NRT_PROBE = """
import numpy as np
from numba.core.runtime import rtsys
from smrac.bench import robot_controller
from smrac.config import SimConfig
from smrac.step import simulate
from smrac.system import build

def allocations(run):
    before = rtsys.get_allocation_stats().alloc
    run()
    return rtsys.get_allocation_stats().alloc - before

system = build(SimConfig(duration=1.0))
state, hands = system.initial_state(), np.full((1, 3), np.nan)
warm = np.empty((1, len(system.layout.LOG_COLUMNS)))
simulate(system.model, system.table, state.copy(), hands, warm, system.arm.arrays)  # numba's runtime starts
for steps in (1, 1000, 4000):
    log = np.empty((steps, len(system.layout.LOG_COLUMNS)))
    print(allocations(lambda: simulate(system.model, system.table, state.copy(), hands, log, system.arm.arrays)))
c = robot_controller("two_link")
q, dq, f = c.command.state[c.layout.Q].copy(), np.zeros(2), np.zeros(6)
c.update(q, dq, f, 1e-3)
print(allocations(lambda: [c.update(q, dq, f, 1e-3) for _ in range(1000)]))
"""


def test_the_compiled_step_allocates_nothing_per_step() -> None:
    """numba's own allocator, counted (NUMBA_NRT_STATS=1, in a process of its own): ``simulate`` allocates its
    work arrays once per call, whatever its length (the step's next x_r had been a new array every step: 1 022
    allocations in 1 000 steps), and a Controller.update no more than numba's wrappers of its three input
    arrays (it was four: the step's array too). The Python-block count above cannot see these."""
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(pathlib.Path(__file__).resolve().parents[1])}
    proc = subprocess.run([sys.executable, "-c", _NRT_PROBE], capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr
    one, thousand, four_thousand, calls = (int(v) for v in proc.stdout.split())
    assert one == thousand == four_thousand, (one, thousand, four_thousand)
    assert calls <= 3 * 1000, calls


def test_the_first_command_is_zero_then_ramped_at_the_rate_limit(panda: Controller) -> None:
    panda.reset()
    lay, dt = panda.layout, 1e-3
    q, dq, f = panda.command.state[lay.Q].copy(), np.zeros(lay.n_joints), np.zeros(6)
    q[1] += 0.05  # off x_d: the PD asks for a torque at once
    first = panda.update(q, dq, f, 0.0)
    assert first.events & EVENT_FIRST and np.all(first.torque == 0.0) and np.abs(first.model_torque).max() > 1.0
    last = first.torque.copy()
    limited = 0
    for _ in range(50):
        command = panda.update(q, dq, f, dt)
        assert np.abs(command.torque - last).max() <= (1000.0 - 1e-3) * dt * (1 + 1e-12)  # libfranka's limitRate
        limited += bool(command.events & EVENT_RATE_LIMITED)
        last = command.torque.copy()
    assert limited > 0  # the ramp acted


def test_a_rate_limit_below_the_certificates_rate_bound_is_named_as_not_covered(panda: Controller) -> None:
    """The certificate bounds the law's own torque; a robot's rate limiter applies another wherever the law jumps
    faster, so a certified controller under a Franka's 1000 N·m/s says so, with both figures; without a rate
    limit, or for a controller that certifies nothing, there is nothing to say."""
    tracking = panda.system.plan.tracking
    assert tracking is not None and tracking.holds and tracking.rate_bound > 1000.0
    assert panda.notes == (f"not covered: the certified commands may change by up to {tracking.rate_bound:.3g} "
                           "N·m/s and the robot's rate limit of 1000 N·m/s changes them where they do; the "
                           f"end-effector's margin ({tracking.margin * 1e3:.3g} mm) is derived for the law's own "
                           "torque",)
    assert uncovered(panda.system, RobotConventions.simulation()) == ()
    assert uncovered(panda.system, RobotConventions(rate_limit=2.0 * tracking.rate_bound)) == ()
    assert Controller(_config("--arm panda --controller compliant"), RobotConventions.franka()).notes == ()


def test_the_torque_without_gravity_is_the_model_torque_less_mujocos_gravity(panda: Controller) -> None:
    mujoco = pytest.importorskip("mujoco")
    from smrac.mujoco_plant import MujocoPlant

    panda.reset()
    lay = panda.layout
    q = panda.command.state[lay.Q].copy()
    q += np.random.default_rng(26).uniform(-0.05, 0.05, q.shape)
    panda.update(q, np.zeros(lay.n_joints), np.zeros(6), 0.0)
    plant = MujocoPlant(panda.system)
    d = plant.data
    d.qpos[plant._qpos], d.qvel[:] = q, 0.0
    mujoco.mj_forward(plant.model, d)
    g_mujoco = d.qfrc_bias[plant._qvel]
    assert np.abs(g_mujoco).max() > 1.0
    assert np.abs(panda.command.gravity - g_mujoco).max() <= 1e-9 * np.abs(g_mujoco).max()
    for _ in range(200):  # past the ramp: what is sent is the model's torque less g(q)
        command = panda.update(q, np.zeros(lay.n_joints), np.zeros(6), 1e-3)
    assert command.ok and command.events == 0
    assert np.array_equal(command.torque, command.model_torque - command.gravity)


def test_the_clamp_holds_the_limits() -> None:
    c = Controller(SimConfig(), RobotConventions(torque_limits=(1.0, 0.5), rate_limit=math.inf, start_at_zero=False))
    lay = c.layout
    q, dq = c.command.state[lay.Q].copy(), np.zeros(2)
    q[0] += 0.2
    command = c.update(q, dq, np.zeros(3), 0.0)
    assert command.events & EVENT_CLAMPED
    assert np.array_equal(np.abs(command.torque), [1.0, 0.5]) and np.all(np.abs(command.model_torque) > [1.0, 0.5])


def test_the_estimate_is_the_negative_of_the_humans_force() -> None:
    sensor = Controller(SimConfig(), RobotConventions.simulation())
    estimate = Controller(SimConfig(), RobotConventions(rate_limit=math.inf, start_at_zero=False, clamp=False,
                                                        force_source="estimate"))
    lay = sensor.layout
    q, dq = sensor.command.state[lay.Q].copy(), np.zeros(2)
    wrench = np.array([3.0, -2.0, 0.0, 0.1, 0.2, 0.3])
    for _ in range(20):
        a, b = sensor.update(q, dq, -wrench, 1e-3), estimate.update(q, dq, wrench, 1e-3)
    assert a.row[lay.COL["f_x"]] == -wrench[0] and np.array_equal(a.row, b.row, equal_nan=True)
    assert np.array_equal(a.torque, b.torque)


def test_the_robots_clock_missed_cycles_a_faster_robot_and_a_stall() -> None:
    c = Controller(SimConfig(), RobotConventions.simulation())
    lay = c.layout
    q, dq, f = c.command.state[lay.Q].copy(), np.zeros(2), np.array([1.0, 0.0, 0.0])
    c.update(q, dq, f, 0.0)
    assert c.command.steps == 1
    c.update(q, dq, f, 3e-3)  # two cycles missed: three steps on this measurement
    assert c.command.steps == 4 and c.command.events & EVENT_CAUGHT_UP
    c.update(q, dq, f, 0.4e-3)  # a robot faster than dt: no step due, the torque held
    held = c.command.torque.copy()
    assert c.command.steps == 4 and c.command.events & EVENT_HELD
    c.update(q, dq, f, 0.6e-3)  # now one is
    assert c.command.steps == 5 and c.command.ok
    assert math.isclose(c.command.time, 4e-3) and not np.array_equal(held, c.command.torque)
    c.update(q, dq, f, 0.2)  # a stall of 200 steps: a stop, latched
    assert c.command.status == CLOCK_JUMP and "clock jumped" in c.command.status_text()
    assert c.command.steps == 5 and c.command.events & EVENT_STOPPED and np.all(c.command.torque == 0.0)


def test_a_stop_of_the_step_is_latched_and_the_command_ramps_to_zero(panda: Controller) -> None:
    """The certified controller's torque monitor: the arm held still while x_r moves away asks the PD for
    more than a joint's limit, and the step stops before commanding it."""
    panda.reset()
    lay = panda.layout
    q, dq, f = panda.command.state[lay.Q].copy(), np.zeros(lay.n_joints), np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    status = OK
    for _ in range(5000):
        status = panda.update(q, dq, f, 1e-3).status
        if status != OK:
            break
    assert status == OVER_LIMIT and "torque limit" in panda.command.status_text()
    steps, last = panda.command.steps, np.abs(panda.command.torque).max()
    for _ in range(200):
        command = panda.update(q, dq, f, 1e-3)
        assert command.status == OVER_LIMIT and command.events & EVENT_STOPPED and command.steps == steps
        assert np.abs(command.torque).max() <= max(last - 0.999999 + 1e-9, 0.0)  # 999.999 N·m/s × 1 ms less each call
        last = np.abs(command.torque).max()
    assert last == 0.0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"rate_limit": 0.0}, "rate_limit = 0.0: must be > 0 N·m/s (inf: none)"),
    ({"rate_limit": math.inf}, "start_at_zero = True: needs a finite rate_limit to ramp the first zero command up"),
    ({"force_source": "hand"}, "force_source = 'hand': must be 'sensor', 'estimate' or 'observer'"),
    ({"torque_limits": (1.0, -1.0)}, "torque_limits = (1.0, -1.0): must be numbers > 0 N·m, one per joint"),
])
def test_conventions_refuse_bad_values(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        RobotConventions(**kwargs)  # type: ignore[arg-type]
    assert str(caught.value) == message


def test_torque_limits_need_one_per_joint() -> None:
    with pytest.raises(ConfigError, match=r"^torque_limits = \(1.0,\): needs one per joint \(2\)$"):
        Controller(SimConfig(), RobotConventions(torque_limits=(1.0,)))


@pytest.mark.parametrize(("q", "message"), [
    (np.zeros(2, dtype=np.int64), "q = 'ndarray int64 (2,)': must be a contiguous 1-D float64 array of 2 or more"),
    (np.zeros((1, 2)), "q = 'ndarray float64 (1, 2)': must be a contiguous 1-D float64 array of 2 or more"),
    (np.zeros(4)[::2], "q = 'ndarray float64 (2,)': must be a contiguous 1-D float64 array of 2 or more"),
    ([0.0, 0.0], "q = 'list': must be a contiguous 1-D float64 array of 2 or more"),
    (np.zeros(1), "q = 'ndarray float64 (1,)': must be a contiguous 1-D float64 array of 2 or more"),
], ids=["int64", "2-D", "strided", "list", "short"])
def test_an_input_the_entry_point_would_misread_is_refused(q: object, message: str) -> None:
    """The compiled entry point checks no types (an int64 array read as floats, a 2-D one a crash): update does,
    once per new array object."""
    c = Controller(SimConfig(), RobotConventions.simulation())
    with pytest.raises(ConfigError) as caught:
        c.update(q, np.zeros(2), np.zeros(3), 1e-3)  # type: ignore[arg-type]
    assert str(caught.value) == message
    assert c.command.steps == 0  # nothing ran
