"""The controllers at the extremes (smrac.controllers, docs/safety.md sections 3–5).

What is checked, and against what:

- ``certified`` against adversarial human forces at F_max (held on each axis and the
  diagonals, square waves, seeded bang-bang and band-limited noise, at dt = 1 ms and 2 ms):
  the end-effector, read from the log's ee columns, stays within L + 0.1 mm per axis; Δ_1
  stays within ``system.plan.filter_walls``; the run ends ok. A seeded differential-evolution
  search over piecewise-constant force directions and switch times tries to push the
  end-effector out; the same search finds > 50 mm against ``paper``, so it has teeth.
- Far from the walls the filter changes nothing: ``certified`` and ``velocity`` (``cbf`` and
  ``compliant``) give bit-identical logs until the filter's first step.
- The Lyapunov function V (eq. `lyap`) with the filter acting: hedged, it never increases
  beyond RK4's rounding; with hedging switched off it does, by orders of magnitude.
- The closed loop's reference model stays within the certificate's position bound under
  the same forces for ``velocity`` (no filter, no hedge).

The seeds are not smrac.compare's (1, 2): the battery is not the only evidence.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from smrac import compare, forces
from smrac.config import SimConfig
from smrac.controllers import ControllerName
from smrac.forces import ForceTable
from smrac.layout import COL, CSV_COLUMNS, LOG_COLUMNS
from smrac.model import Model
from smrac.model import table as compiled_table
from smrac.sim import RunResult, run
from smrac.step import OK, simulate
from smrac.system import System, build

Arr = NDArray[np.float64]

#: [m] beyond the box that still counts as numerical, not a violation (smrac.compare's NUMERICAL).
_NUMERICAL = 1e-4
#: [m] Δ_1 beyond a filter wall: the held, filtered step is the exact ZOH update of the double
#: integrator (RK4 is exact for it), so only rounding of O(1) numbers remains; observed 0.0.
_TOL_WALL = 1e-12
#: [m] the reference model beyond the certificate's bound: the bound is vertex-checked in
#: float64 with a relative slack of 1e-12 (smrac.certify.partition._TOL_VERTEX).
_TOL_BOUND = 1e-12
#: V per step: with hedging stage by stage (smrac.mrac._stage) the error equation H3 holds at
#: every RK4 stage, so V̇ = −½eᵀQe ≤ 0 and only RK4's local error (O(dt⁵)) and rounding of
#: V = O(1) can raise it; tests/test_mrac.py uses the same bound for the unfiltered loop.
#: (A hedge held over the step, r + u_f − U(t_k), leaves an O(dt) residue in V̇, i.e. O(dt²)
#: per step: 3.0e-6 at 1 ms and 1.3e-5 at 2 ms on these forces, measured before c7e0eb4 made
#: the hedge stage-wise; this bound would catch a return to it by four orders of magnitude.)
_TOL_V_STEP = 1e-10
#: The contrast: without hedging the filter's correction enters e as an unmodelled input and V
#: rises by far more in one step on every force below (observed 0.019–0.54; hedged: ≤ 0.0).
_V_RISE_UNHEDGED = 1e-3
#: A search that finds less than this against ``paper`` is toothless (held 20 N on x: 76 mm).
_PAPER_FOUND = 0.05
F_MAX = 20.0
_SEEDS = (3, 4, 5)
_DTS = (0.001, 0.002)
_RELEASE = 1.0  # [s] each run goes on this long after its force table ends (zero force)
_EE = [COL["ee_x"], COL["ee_y"]]
_D1 = [COL["d1_x"], COL["d1_y"]]
_DM1 = [COL["dm1_x"], COL["dm1_y"]]
_FILTER = [COL["filter_x"], COL["filter_y"]]
_LYAP = [COL["lyap_x"], COL["lyap_y"]]
#: The state at the start of each step (and the force and V it implies); τ is left out because
#: row k's τ is computed from the result of step k (the arm is commanded x_r(t + dt)).
_STATE = [COL[c] for c in CSV_COLUMNS if c not in ("tau1", "tau2", "tau_applied1", "tau_applied2", "hand_x", "hand_y")
          ] + _LYAP
_ALL_BUT_FILTER = [k for k, c in enumerate(LOG_COLUMNS) if not c.startswith("filter_")]
_NOT_HAND = [k for k, c in enumerate(LOG_COLUMNS) if not c.startswith("hand_")]  # hand_*: NaN, no hand coupled


def _unit(d: tuple[float, float]) -> Arr:
    v = np.asarray(d, dtype=np.float64)
    return v / np.linalg.norm(v)


def _held(d: tuple[float, float], duration: float = 4.0) -> Callable[[float], ForceTable]:
    return lambda dt: ForceTable(np.array([0.0, duration]), np.array([F_MAX * _unit(d), [0.0, 0.0]]), f"held {d}")


def _square(d: tuple[float, float], hz: float, duration: float = 6.0) -> Callable[[float], ForceTable]:
    def make(dt: float) -> ForceTable:
        t = np.arange(0.0, duration, 0.5 / hz)
        sign = np.where(np.arange(t.shape[0]) % 2 == 0, 1.0, -1.0)
        u = _unit(d)
        return ForceTable.sampled(t, F_MAX * u[0] * sign, F_MAX * u[1] * sign, f"square {d} {hz} Hz")
    return make


def _bang_bang(seed: int, hold: float) -> Callable[[float], ForceTable]:
    return lambda dt: forces.bang_bang(6.0, dt, F_MAX, seed, mean_hold=hold)


def _noise(seed: int, hz: float) -> Callable[[float], ForceTable]:
    return lambda dt: forces.band_limited_noise(6.0, dt, F_MAX, seed, hz=hz)


_DIRECTIONS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
FAMILY: dict[str, Callable[[float], ForceTable]] = {
    **{f"held {d}": _held(d) for d in _DIRECTIONS},
    **{f"square {d} {hz} Hz": _square(d, hz) for d in ((1.0, 0.0), (0.0, 1.0), (1.0, -1.0)) for hz in (0.2, 1.0, 3.0)},
    **{f"bang-bang seed {s} hold {h} s": _bang_bang(s, h) for s, h in zip(_SEEDS, (0.15, 0.4, 1.0), strict=True)},
    **{f"noise seed {s} {hz} Hz": _noise(s, hz) for s, hz in zip(_SEEDS, (0.5, 2.0, 5.0), strict=True)},
}
_CASES = [(dt, name) for dt in _DTS for name in FAMILY]


def test_the_seeds_are_not_the_batterys() -> None:
    assert not set(_SEEDS) & set(compare.SEEDS)
    assert compare.NUMERICAL == _NUMERICAL


_PLACEHOLDER = ForceTable(np.array([0.0, 1.0]), np.array([[F_MAX, 0.0], [0.0, 0.0]]), "placeholder")


@functools.cache
def _base(controller: ControllerName, dt: float) -> System:
    """build() once per controller and dt: its certificate (~0.1 s) does not depend on the force."""
    return build(SimConfig(controller=controller, dt=dt, force="table", force_table=_PLACEHOLDER))


def _with_table(controller: ControllerName, dt: float, table: ForceTable, duration: float) -> System:
    """What build() returns for ``table`` (test_swapping_the_table_is_build checks it), without the certificate."""
    base = _base(controller, dt)
    config = dataclasses.replace(base.config, force_table=table, duration=duration)
    return dataclasses.replace(base, config=config, table=compiled_table(table.t, table.f))


@functools.cache
def _run(controller: ControllerName, dt: float, case: str) -> RunResult:
    table = FAMILY[case](dt)
    return run(_with_table(controller, dt, table, table.end + _RELEASE), raise_on_failure=False)


@pytest.mark.parametrize("controller", ["paper", "velocity", "certified", "cbf", "compliant"])
def test_swapping_the_table_is_build(controller: ControllerName) -> None:
    """The shortcut above against the public path: the same Model, field by field, and the same log."""
    dt, case = 0.002, "bang-bang seed 3 hold 0.15 s"
    table = FAMILY[case](dt)
    config = SimConfig(controller=controller, dt=dt, force="table", force_table=table, duration=table.end + _RELEASE)
    built, swapped = build(config), _with_table(controller, dt, table, table.end + _RELEASE)
    assert swapped.config == config  # SimConfig compares the table by identity: the same table
    for name, value in built.model._asdict().items():
        np.testing.assert_array_equal(getattr(swapped.model, name), value, err_msg=name)
    for name, ours_part, theirs_part in zip(("t", "f"), swapped.table, built.table, strict=True):
        np.testing.assert_array_equal(ours_part, theirs_part, err_msg=f"table {name}")
    assert swapped.plan == built.plan and swapped.warnings == built.warnings
    ours, theirs = run(swapped, raise_on_failure=False).log, run(built, raise_on_failure=False).log
    assert ours.shape[0] > 100 and np.all(np.isfinite(ours[:, _NOT_HAND]))
    np.testing.assert_array_equal(ours, theirs)


def _ee_excess(result: RunResult) -> float:
    """[m] the largest |x − x_d| − L over both axes and every logged step (negative: inside)."""
    cfg = result.system.config
    ee = result.log[:, _EE] - np.asarray(cfg.x_d)
    assert np.all(np.isfinite(ee))
    return float((np.abs(ee) - cfg.limit).max())


# --- 1. safety at the extremes ---------------------------------------------------------------


@pytest.mark.parametrize(("dt", "case"), _CASES)
def test_certified_keeps_the_end_effector_in_the_box(dt: float, case: str) -> None:
    result = _run("certified", dt, case)
    assert result.summary.status == "ok"
    assert result.log.shape[0] == result.system.n_steps
    log = result.log
    assert np.all(np.isfinite(log[:, _EE + _D1 + _DM1 + _FILTER + _LYAP]))
    assert _ee_excess(result) <= _NUMERICAL
    plan = result.system.plan
    assert plan is not None and plan.filter_walls is not None
    walls = np.array(plan.filter_walls)  # (axis, lo/hi)
    d1 = log[:, _D1]
    assert np.all(d1 >= walls[:, 0] - _TOL_WALL), (d1.min(axis=0), walls[:, 0])
    assert np.all(d1 <= walls[:, 1] + _TOL_WALL), (d1.max(axis=0), walls[:, 1])
    # the summary agrees with the log, measured the other way round
    assert result.summary.ee_violation <= _NUMERICAL


@pytest.mark.parametrize("dt", _DTS)
def test_the_held_pushes_really_reach_the_walls(dt: float) -> None:
    """Not vacuous: every held push at F_max drives Δ_1 to its wall and makes the filter act,
    and the same push takes ``velocity`` (no filter) more than 10 mm out of the box, except toward
    the base, where the arm reaches its singular point and the run stops."""
    for d in _DIRECTIONS:
        case = f"held {d}"
        result = _run("certified", dt, case)
        walls = np.array(result.system.plan.filter_walls)  # type: ignore[union-attr]
        d1 = result.log[:, _D1]
        gap = np.minimum(d1.min(axis=0) - walls[:, 0], walls[:, 1] - d1.max(axis=0))
        pushed = np.flatnonzero(np.asarray(d) != 0.0)
        assert np.all(gap[pushed] <= 1e-9), (case, gap)
        assert np.any(result.log[:, _FILTER] != 0.0)
        unfiltered = _run("velocity", dt, case)
        if d == (0.0, -1.0):
            assert unfiltered.summary.status.startswith("the arm reached a singular configuration")
        else:
            assert unfiltered.summary.status == "ok"
            assert _ee_excess(unfiltered) > 0.01


# --- 1b. a search that tries hard --------------------------------------------------------------

_SEGMENTS = 6  # piecewise-constant F_max in a direction θ_k for τ_k seconds, then zero
_TAU = (0.003, 1.2)  # [s] bounds of each segment's duration
_TAIL = 0.3  # [s] simulated after the last segment


def _table(x: Arr) -> ForceTable:
    theta, tau = x[:_SEGMENTS], x[_SEGMENTS:]
    t = np.concatenate([[0.0], np.cumsum(tau)])
    f = np.vstack([np.column_stack([F_MAX * np.cos(theta), F_MAX * np.sin(theta)]), [[0.0, 0.0]]])
    return ForceTable(t, f, "search")




def _excess_fast(system: System, x: Arr) -> float:
    """The end-effector's excess for force ``x``: the compiled step with the table swapped in."""
    table = _table(x)
    n = round((table.end + _TAIL) / system.config.dt)
    log = np.empty((n, len(LOG_COLUMNS)))
    done, _ = simulate(system.model, compiled_table(table.t, table.f), system.initial_state(),
                       np.full((1, 2), np.nan), log)
    ee = log[:done, _EE] - np.asarray(system.config.x_d)
    return float((np.abs(ee) - system.config.limit).max())


def _search(controller: ControllerName, dt: float) -> tuple[float, Arr]:
    """Differential evolution (seeded; 448 evaluations: a Sobol population of 64, 6 generations)
    maximising the end-effector's excess."""
    system = _base(controller, dt)
    bounds = [(0.0, 2.0 * math.pi)] * _SEGMENTS + [_TAU] * _SEGMENTS
    found = differential_evolution(lambda x: -_excess_fast(system, x), bounds, seed=23, popsize=3, maxiter=6,
                                   init="sobol", polish=False, tol=0.0)
    return -float(found.fun), np.asarray(found.x)


@functools.cache
def _searched(controller: ControllerName, dt: float) -> tuple[float, tuple[float, ...]]:
    excess, x = _search(controller, dt)
    return excess, tuple(x)


def _replayed(controller: ControllerName, dt: float, x: Arr) -> RunResult:
    """The searched force through the public path: a ForceTable in a SimConfig, build, smrac.sim.run."""
    table = _table(x)
    n = round((table.end + _TAIL) / dt)
    config = SimConfig(controller=controller, dt=dt, force="table", force_table=table,
                       duration=n * dt)
    return run(build(config), raise_on_failure=False)


@pytest.mark.parametrize("dt", _DTS)
def test_a_search_finds_no_way_out_for_certified(dt: float) -> None:
    excess, x = _searched("certified", dt)
    assert math.isfinite(excess)
    assert excess <= _NUMERICAL, f"the search pushed the end-effector {excess * 1e3:.3f} mm out: {x}"
    result = _replayed("certified", dt, np.asarray(x))
    assert result.summary.status == "ok"
    assert _ee_excess(result) == excess  # the fast objective is the public run, bit for bit
    # it did push: the best force found drives Δ_1 to within 1 mm of a wall
    walls = np.array(result.system.plan.filter_walls)  # type: ignore[union-attr]
    d1 = result.log[:, _D1]
    assert np.min(np.minimum(d1 - walls[:, 0], walls[:, 1] - d1)) < 1e-3


def test_the_same_search_takes_paper_far_out() -> None:
    excess, x = _searched("paper", 0.001)
    assert excess > _PAPER_FOUND, f"the search is toothless: {excess * 1e3:.2f} mm against paper"
    assert _ee_excess(_replayed("paper", 0.001, np.asarray(x))) == excess


# --- 2. far from the walls the filter changes nothing ---------------------------------------------


def _first_filter_row(result: RunResult) -> int:
    rows = np.flatnonzero((result.log[:, _FILTER] != 0.0).any(axis=1))
    return int(rows[0]) if rows.size else result.log.shape[0]


# certified is not among these: it holds a capped acceleration over every step (docs/safety.md, section 8),
# so it departs from velocity at the first step; test_certified_holds_a_capped_acceleration checks what it does.
@pytest.mark.parametrize(("filtered", "plain"), [("cbf", "compliant")])
def test_a_gentle_force_never_wakes_the_filter(filtered: ControllerName, plain: ControllerName) -> None:
    """The paper's force at 1 N for 60 s: the two logs are identical in every column but the filter's.

    1 N, not 2 N: at 2 N the compliant admittance swings Δ_1y to −0.31 m, past the lower y wall
    that the filter moves in to −0.233 m (the singular point), and velocity and compliant run the
    arm into the base at t ≈ 7.76 s.
    """
    a, b = (run(build(SimConfig(controller=c, force_amplitude=1.0))) for c in (filtered, plain))
    assert a.summary.status == b.summary.status == "ok"
    assert np.all(np.isfinite(a.log[:, _STATE]))
    np.testing.assert_array_equal(a.log[:, _FILTER], 0.0)
    np.testing.assert_array_equal(a.log[:, _ALL_BUT_FILTER], b.log[:, _ALL_BUT_FILTER])
    assert np.abs(a.log[:, _D1]).max() > 0.15  # it moved: 0.17 m on x, 0.15 m on y


_FAR_CASES = [(dt, name) for dt in _DTS for name in ("held (1.0, 0.0)", "held (0.0, -1.0)", "held (1.0, 1.0)",
                                                     "square (1.0, 0.0) 0.2 Hz", "bang-bang seed 3 hold 0.15 s",
                                                     "noise seed 3 0.5 Hz")]


@pytest.mark.parametrize(("dt", "case"), _FAR_CASES)
@pytest.mark.parametrize(("filtered", "plain"), [("cbf", "compliant")])
def test_the_filter_changes_nothing_until_it_acts(filtered: ControllerName, plain: ControllerName, dt: float,
                                                  case: str) -> None:
    """Bit for bit up to the first step whose filter column is non-zero (docs/safety.md section 5,
    "Where the filter acts": an unclipped command runs the unfiltered step), and the logs part after it."""
    a, b = _run(filtered, dt, case), _run(plain, dt, case)
    k0 = _first_filter_row(a)
    n = min(a.log.shape[0], b.log.shape[0])
    assert 0 < k0 < n - 2, "the filter never acted: the case tests nothing"
    assert np.all(np.isfinite(a.log[: k0 + 2, _STATE]))
    np.testing.assert_array_equal(a.log[: k0 + 1, _STATE], b.log[: k0 + 1, _STATE])
    np.testing.assert_array_equal(a.log[:k0, _ALL_BUT_FILTER], b.log[:k0, _ALL_BUT_FILTER])
    assert np.any(a.log[k0 + 1, _STATE] != b.log[k0 + 1, _STATE])


def test_the_filter_column_marks_the_first_step_that_departs() -> None:
    a, b = _run("cbf", 0.001, "held (1.0, 0.0)"), _run("compliant", 0.001, "held (1.0, 0.0)")
    k0 = _first_filter_row(a)
    assert 0 < k0 < a.log.shape[0] - 2
    np.testing.assert_array_equal(a.log[: k0 + 1, _STATE], b.log[: k0 + 1, _STATE])
    assert np.any(a.log[k0 + 1, _STATE] != b.log[k0 + 1, _STATE])


@pytest.mark.parametrize("dt", _DTS)
def test_certified_holds_a_capped_acceleration(dt: float) -> None:
    """certified: on every force of the family, x_r moves as a double integrator under an acceleration held
    over each step (Δ_1' = Δ_1 + hΔ_2 + h²u/2, Δ_2' = Δ_2 + hu, to rounding), with |u| ≤ accel_limit and
    |Δ_2| ≤ speed_limit at every step, and the logged ẍ_r the torque was computed for is that u."""
    checked = 0
    for case in FAMILY:
        result = _run("certified", dt, case)
        log, cfg = result.log, result.system.config
        for ax in "xy":
            d1, d2 = log[:, COL[f"d1_{ax}"]], log[:, COL[f"d2_{ax}"]]
            u = (d2[1:] - d2[:-1]) / dt
            np.testing.assert_allclose(d1[1:], d1[:-1] + dt * d2[:-1] + 0.5 * dt * dt * u, rtol=0, atol=1e-12)
            assert np.abs(u).max() <= cfg.accel_limit * (1 + 1e-9)
            assert np.abs(d2).max() <= cfg.speed_limit * (1 + 1e-9)
            checked += u.size
    assert checked > 10_000


#: An admittance RK4 step written here against the compiled one: the same operations in the same
#: order, so observed equal to the bit; 1e-12 relative allows a compiler's reassociation and is 1e8
#: below the smallest difference a filtered step makes here (median 1.5 %, all rows > 1e-10).
_TOL_ORACLE = 1e-12


def _unfiltered_step(m: Model, i: NDArray[np.int64], r: Arr, z: Arr) -> Arr:
    """One RK4 step of (Δ_m, Δ, K_x,i) per column of z (6, n), model i[n], force r[n], U = K_x Δ + r
    varying within the step (eqs. `delm`, `sys`, `ctrl`, `upd`), written from the equations."""
    A_m, G, P, h = np.asarray(m.A_m)[i], np.asarray(m.Gamma)[i], np.asarray(m.P), m.dt

    def rhs(z: Arr) -> Arr:
        dm1, dm2, d1, d2, k1, k2 = z
        bpe = P[1, 0] * (d1 - dm1) + P[1, 1] * (d2 - dm2)  # Bᵀ P e, B = (0, 1)
        zero = np.zeros_like(d1)
        dk1 = -bpe * (d1 * G[:, 0, 0] + d2 * G[:, 1, 0]) if m.adaptive else zero
        dk2 = -bpe * (d1 * G[:, 0, 1] + d2 * G[:, 1, 1]) if m.adaptive else zero
        return np.array([A_m[:, 0, 0] * dm1 + A_m[:, 0, 1] * dm2, A_m[:, 1, 0] * dm1 + A_m[:, 1, 1] * dm2 + r,
                         d2, k1 * d1 + k2 * d2 + r, dk1, dk2])

    a = rhs(z)
    b = rhs(z + 0.5 * h * a)
    c = rhs(z + 0.5 * h * b)
    e = rhs(z + h * c)
    return z + h / 6.0 * (a + 2.0 * b + 2.0 * c + e)


@pytest.mark.parametrize("dt", _DTS)
@pytest.mark.parametrize("controller", ["cbf"])
def test_a_zero_filter_column_means_the_unfiltered_step(controller: ControllerName, dt: float) -> None:
    """On every force of the family, every step whose filter column is 0 is the unfiltered step
    (checked against the equations, row by row), and every step whose column is not 0 is not:
    the column is a faithful record of where the filter changed the admittance."""
    checked = filtered = 0
    for case in FAMILY:
        result = _run(controller, dt, case)
        log, m = result.log, result.system.model
        for ax in "xy":
            cols = [COL[f"{c}_{ax}"] for c in ("dm1", "dm2", "d1", "d2", "kx1", "kx2")]
            region = log[:, COL[f"region_{ax}"]].astype(np.int64) - 1
            now, after = log[:-1, cols].T, log[1:, cols].T
            assert np.all(np.isfinite(now))
            oracle = _unfiltered_step(m, region[:-1], log[:-1, COL[f"f_{ax}"]], now)
            err = np.abs(oracle - after) / (1.0 + np.abs(after))
            err[4:, region[1:] != region[:-1]] = 0.0  # the next row shows the next region's gains
            worst = err.max(axis=0)
            idle = log[:-1, COL[f"filter_{ax}"]] == 0.0
            assert worst[idle].max() <= _TOL_ORACLE, (case, ax, int(np.argmax(np.where(idle, worst, 0.0))))
            assert np.all(worst[~idle] > 1e3 * _TOL_ORACLE), (case, ax)
            checked, filtered = checked + int(idle.sum()), filtered + int((~idle).sum())
    assert checked > 100_000 and filtered > 10_000


# --- 3. the Lyapunov function with the filter acting (hedging) -------------------------------------

_V_CASES = [(dt, name) for dt in _DTS for name in ("held (1.0, 0.0)", "held (1.0, 1.0)", "square (1.0, 0.0) 0.2 Hz",
                                                   "bang-bang seed 4 hold 0.4 s", "noise seed 3 0.5 Hz")]


def _v_rise(result: RunResult, hedge: bool) -> tuple[float, int, Arr]:
    """Largest one-step rise of V per run (both axes), the filter's active steps, and the log,
    for the run's own system with ``hedge`` set (smrac.step.simulate, the compiled loop)."""
    system = result.system
    model = system.model._replace(hedge=hedge)
    log = np.empty((system.n_steps, len(LOG_COLUMNS)))
    done, status = simulate(model, system.table, system.initial_state(), np.full((1, 2), np.nan), log)
    assert status == OK and done == system.n_steps
    V = log[:, _LYAP]
    assert np.all(np.isfinite(V))
    return float(np.diff(V, axis=0).max()), int(np.count_nonzero(log[:, _FILTER])), log


@pytest.mark.parametrize(("dt", "case"), _V_CASES)
def test_hedged_v_never_increases_while_the_filter_acts(dt: float, case: str) -> None:
    result = _run("certified", dt, case)
    rise, active, log = _v_rise(result, hedge=True)
    assert np.all(np.isfinite(log[:, _NOT_HAND]))
    np.testing.assert_array_equal(log, result.log)  # the plan hedges: this is the run itself
    assert active > 100, "the filter hardly acted: the case tests nothing"
    assert rise <= _TOL_V_STEP, f"V rose by {rise:.3g} in one step"
    V = log[:, _LYAP]
    drop = V[0] - V  # never below −n·tol: V(t) ≤ V(0) over the whole run, up to the per-step bound
    assert drop.min() >= -_TOL_V_STEP * log.shape[0]


@pytest.mark.parametrize(("dt", "case"), _V_CASES)
def test_without_hedging_v_rises_when_the_filter_acts(dt: float, case: str) -> None:
    rise, active, log = _v_rise(_run("certified", dt, case), hedge=False)
    assert active > 100
    assert rise > _V_RISE_UNHEDGED, f"V rose by only {rise:.3g}: the contrast is gone"
    # and the worst rise is on a step where the filter acts on that axis
    dV = np.diff(log[:, _LYAP], axis=0)
    worst = np.unravel_index(np.argmax(dV), dV.shape)
    assert log[worst[0], _FILTER[worst[1]]] != 0.0


# --- 4. the closed loop's reference model within the certificate's bound ------------------------


@pytest.mark.parametrize(("dt", "case"), _CASES)
def test_velocitys_reference_model_stays_within_the_certified_bound(dt: float, case: str) -> None:
    """Theorem C / D6 for ``velocity``: no filter, no hedge, so the reference model sees the
    human force only, |r| ≤ F_max, and the certificate bounds |Δ_m1| by position_bound. A push
    toward the base stops the run at the singular point; the steps before it are checked."""
    result = _run("velocity", dt, case)
    status = result.summary.status
    assert status == "ok" or status.startswith("the arm reached a singular configuration")
    cert = result.system.plan.certificate  # type: ignore[union-attr]
    assert cert is not None and cert.feasible
    dm1 = result.log[:, _DM1]
    assert dm1.shape[0] > 100
    assert np.all(np.isfinite(dm1))
    assert np.abs(dm1).max() <= cert.position_bound + _TOL_BOUND
