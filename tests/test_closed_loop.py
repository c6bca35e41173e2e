"""The Cartesian FL-PD controller (eq. `controleff`), the closed-loop step, and whole runs.

Oracles: Jᵀ(M_x a + C_x ẋ + G_x − F_ext) built from tests.support.oracles.cartesian_dynamics,
solve_ivp of pinocchio's forward dynamics (ABA) on the same URDF, the paper's
force formula, and the core's acceptance figures on the paper run.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from smrac import arm as dyn
from smrac.config import SimConfig
from smrac.controller import control_torque
from smrac.csv_log import read_hand_csv, write_csv
from smrac.layout import ARM, DM1, GAINS, Q2, QD, Q, T, axis_slot, d_slice, dm_slice, gain_vector
from smrac.sim import RunResult, run
from smrac.step import COL, CSV_COLUMNS, LOG_COLUMNS, OK, external_force, simulate
from smrac.system import System, build
from smrac.urdf import DEFAULT_URDF
from tests.support.oracles import cartesian_dynamics

_REPO = pathlib.Path(__file__).resolve().parent.parent

_TOL_TAU = 1e-9  # [N m] two exact formulas for the same torque (O(100) N m, well-conditioned J)
_TOL_FORCE = 1e-12  # [N] the same closed-form force
_TOL_ARM_STEP = 1e-10  # one RK4 step of the arm against solve_ivp: RK4 local error O(dt⁵)
_TOL_IVP = 1e-12  # solve_ivp rtol = atol for the one-step arm oracle
_TRACKING = 1e-3  # [m] acceptance: the arm tracks x_r within 1 mm
_TORQUE = 40.0  # [N m] acceptance: torques within ±40 N m
_DT_HALVING = 1e-3  # [m] acceptance: halving dt moves the ee trajectory by less than this
_GRAVITY_HOLD = 1e-4  # [m] G(q) changes within a step while τ is held: ee moves by O(dt²)
_SEED = 17
_ISSUE_HEADER = (
    "t,f_x,f_y,dm1_x,dm2_x,d1_x,d2_x,kx1_x,kx2_x,region_x,dm1_y,dm2_y,d1_y,d2_y,kx1_y,kx2_y,"
    "region_y,xr_x,xr_y,ee_x,ee_y,q1,q2,tau1,tau2,hand_x,hand_y,tau_applied1,tau_applied2"
)


@pytest.fixture(scope="module")
def vertical() -> System:
    """The paper system in the vertical plane, so that G ≠ 0 in every formula."""
    return build(SimConfig(plane="vertical"))


def _random_arm_states(n: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 2)
        if abs(math.sin(q[1])) > 0.3:  # away from the singular set
            out.append((q, rng.normal(scale=1.5, size=2)))
    return out


def _cartesian_torque(system: System, q: np.ndarray, qd: np.ndarray, x_r: np.ndarray,
                      xd_r: np.ndarray, xdd_r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """τ = Jᵀ(M_x a + C_x ẋ + G_x − F_ext), a = ẍ_r + K_d(ẋ_r − ẋ) + K_p(x_r − x) (eq. `controleff`)."""
    arm, cfg = system.arm.geometry, system.config
    g = dyn.GRAVITY if cfg.plane == "vertical" else None
    J = dyn.jacobian(arm, q)
    x, xd = dyn.forward_kinematics(arm, q), J @ qd
    a = xdd_r + cfg.kd * (xd_r - xd) + cfg.kp * (x_r - x)
    M_x, C_x, G_x = cartesian_dynamics(arm, q, qd, g)
    return J.T @ (M_x @ a + C_x @ xd + G_x - f)


# --- the controller -----------------------------------------------------------


def test_the_torque_is_the_cartesian_feedback_linearisation(vertical: System) -> None:
    m = vertical.model
    rng = np.random.default_rng(_SEED)
    for q, qd in _random_arm_states(50, rng):
        x_r = dyn.forward_kinematics(vertical.arm.geometry, q) + rng.normal(scale=0.05, size=2)
        xd_r, xdd_r, f = rng.normal(size=2), rng.normal(scale=3.0, size=2), rng.normal(scale=7.0, size=2)
        ours = np.array(control_torque(m, *q, *qd, x_r[0], x_r[1], xd_r[0], xd_r[1],
                                       xdd_r[0], xdd_r[1], f[0], f[1]))
        expected = _cartesian_torque(vertical, q, qd, x_r, xd_r, xdd_r, f)
        assert np.all(np.isfinite(ours))
        np.testing.assert_allclose(ours, expected, rtol=0, atol=_TOL_TAU * max(1.0, np.abs(expected).max()))


def test_the_controller_makes_the_arm_accelerate_as_commanded(vertical: System) -> None:
    """Feedback linearisation: with τ applied, ẍ = J q̈ + J̇ q̇ equals a (pinocchio's ABA for q̈)."""
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    model.gravity.linear = np.array([0.0, -dyn.GRAVITY, 0.0])
    data = model.createData()
    arm, cfg, m = vertical.arm.geometry, vertical.config, vertical.model
    rng = np.random.default_rng(_SEED + 1)
    for q, qd in _random_arm_states(30, rng):
        x_r = dyn.forward_kinematics(arm, q) + rng.normal(scale=0.05, size=2)
        xd_r, xdd_r, f = rng.normal(size=2), rng.normal(scale=3.0, size=2), rng.normal(scale=7.0, size=2)
        tau = np.array(control_torque(m, *q, *qd, *x_r, *xd_r, *xdd_r, *f))
        J = dyn.jacobian(arm, q)
        qdd = pin.aba(model, data, q, qd, tau + J.T @ f)
        xdd = J @ qdd + dyn.jacobian_dot(arm, q, qd) @ qd
        a = xdd_r + cfg.kd * (xd_r - J @ qd) + cfg.kp * (x_r - dyn.forward_kinematics(arm, q))
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(xdd))
        np.testing.assert_allclose(xdd, a, rtol=0, atol=1e-8 * max(1.0, np.abs(a).max()))


# --- one step -----------------------------------------------------------------


def _random_loop_state(system: System, rng: np.random.Generator) -> np.ndarray:
    s = system.initial_state()
    s[T] = 1.234
    s[QD] = rng.normal(scale=0.5, size=2)
    for a in range(2):
        s[dm_slice(a)] = rng.normal(scale=0.2, size=2)  # (Δ_m1, Δ_m2), then (Δ_1, Δ_2)
        s[d_slice(a)] = rng.normal(scale=0.2, size=2)
    s[GAINS] = rng.normal(scale=5.0, size=s[GAINS].shape)
    return s


def _one_step(system: System, s: np.ndarray, hand: tuple[float, float] = (math.nan, math.nan),
              ) -> tuple[np.ndarray, np.ndarray]:
    """One step of the loop from ``s`` (left as it is): the next state and the step's log row. Through
    :func:`simulate`, the kernel the product runs (a direct call of ``step`` is a specialisation of its own,
    seconds of compile for this test alone)."""
    out, log = s.copy(), np.empty((1, len(LOG_COLUMNS)))
    assert simulate(system.model, system.table, out, np.array([hand], dtype=float), log, system.arm.arrays) == (1, OK)
    assert np.all(np.isfinite(out))
    return out, log[0]


def test_a_step_applies_the_controller_to_the_advanced_admittance(vertical: System) -> None:
    """Steps 2–4 of the loop: after the admittance step, x_r = x_d + Δ_1, ẋ_r = Δ_2, and
    ẍ_r = Δ̇_2 = (AΔ + B(K_x Δ + r))_2 from the plant's own dynamics; τ from those."""
    m, cfg = vertical.model, vertical.config
    rng = np.random.default_rng(_SEED + 2)
    for _ in range(20):
        s = _random_loop_state(vertical, rng)
        out, row = _one_step(vertical, s)
        q, qd = s[Q], s[QD]
        f = np.array([row[COL["f_x"]], row[COL["f_y"]]])
        x_r, xd_r, xdd_r = np.empty(2), np.empty(2), np.empty(2)
        for a, ax in enumerate("xy"):
            d = out[d_slice(a)]
            g = gain_vector(a, int(row[COL[f"region_{ax}"]]) - 1, m.n_models)
            U = out[g] @ d + f[a]
            x_r[a], xd_r[a] = cfg.x_d[a] + d[0], d[1]
            xdd_r[a] = (np.array(cfg.plant_A) @ d + np.array([0.0, 1.0]) * U)[1]
        expected = _cartesian_torque(vertical, q, qd, x_r, xd_r, xdd_r, f)
        assert np.all(np.isfinite(expected))
        np.testing.assert_allclose([row[COL["tau1"]], row[COL["tau2"]]], expected,
                                   rtol=0, atol=_TOL_TAU * max(1.0, np.abs(expected).max()))


def test_a_step_integrates_the_arm_like_solve_ivp_of_pinocchio(vertical: System) -> None:
    """Step 5: the arm under the held τ and τ_ext = Jᵀ(q) F_ext, against ABA integrated by solve_ivp."""
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    model.gravity.linear = np.array([0.0, -dyn.GRAVITY, 0.0])
    data = model.createData()
    m, arm = vertical.model, vertical.arm.geometry
    rng = np.random.default_rng(_SEED + 3)
    for _ in range(10):
        s = _random_loop_state(vertical, rng)
        out, row = _one_step(vertical, s)
        # the plant gets the command saturated at the URDF's effort (random states ask for more)
        tau = np.array([row[COL["tau_applied1"]], row[COL["tau_applied2"]]])
        effort = np.array(vertical.arm.geometry.effort)
        np.testing.assert_array_equal(tau, np.clip([row[COL["tau1"]], row[COL["tau2"]]], -effort, effort))
        f = np.array([row[COL["f_x"]], row[COL["f_y"]]])

        def rhs(_t: float, y: np.ndarray, tau: np.ndarray = tau, f: np.ndarray = f) -> np.ndarray:
            q, qd = y[:2], y[2:]
            return np.concatenate([qd, pin.aba(model, data, q, qd, tau + dyn.jacobian(arm, q).T @ f)])

        sol = solve_ivp(rhs, (0.0, m.dt), s[ARM], method="DOP853", rtol=_TOL_IVP, atol=_TOL_IVP)
        np.testing.assert_allclose(out[ARM], sol.y[:, -1], rtol=0, atol=_TOL_ARM_STEP)
        assert out[T] == pytest.approx(s[T] + m.dt, abs=1e-15)


def test_only_the_active_models_gains_move(vertical: System) -> None:
    m = vertical.model
    rng = np.random.default_rng(_SEED + 4)
    s = _random_loop_state(vertical, rng)
    s[axis_slot(0) + DM1] = 0.5  # Δ_m1 inside the threshold on x: model 1 active
    s[axis_slot(1) + DM1] = -1.2  # beyond it on y: model 2 active
    out, row = _one_step(vertical, s)
    assert (row[COL["region_x"]], row[COL["region_y"]]) == (1.0, 2.0)
    for a, active in ((0, 0), (1, 1)):
        for i in range(m.n_models):
            g = gain_vector(a, i, m.n_models)
            if i == active:
                assert np.abs(out[g] - s[g]).max() > 1e-6
            else:
                np.testing.assert_array_equal(out[g], s[g])


def test_the_external_force_sources() -> None:
    paper = build(SimConfig())
    for t in (0.0, 1.3, 17.0):
        f = external_force(paper.model, paper.table, t, 0.1, 0.3, 0.0, 0.0, 0.0, 0.0,
                           math.nan, math.nan, math.nan)[:2]
        np.testing.assert_allclose(f, (7.5 * math.sin(0.5 * t), 7.5 * math.cos(0.5 * t)),
                                   rtol=0, atol=_TOL_FORCE)
    const = build(SimConfig(force="constant", constant_force=(3.0, -4.0), step_time=2.0))
    off = (math.nan, math.nan, math.nan)
    assert external_force(const.model, const.table, 1.999, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, *off)[:2] == (0.0, 0.0)
    assert external_force(const.model, const.table, 2.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, *off)[:2] == (3.0, -4.0)
    spring = build(SimConfig(force="off", spring_k=40.0, spring_d=2.0, f_max=20.0))
    # k_s (p − x) − d_s ẋ = 40 (0.1, 0.05) − 2 (0.5, −1) = (3, 4): 5 N, below F_max.
    f = external_force(spring.model, spring.table, 0.0, 0.0, 0.3, 0.0, 0.5, -1.0, 0.0, 0.1, 0.35, math.nan)[:2]
    np.testing.assert_allclose(f, (3.0, 4.0), rtol=0, atol=_TOL_FORCE)
    # 40 (0.6, 0.8) = (24, 32): 40 N, saturated in norm to F_max = 20 N along the same direction.
    f = external_force(spring.model, spring.table, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.6, 1.1, math.nan)[:2]
    np.testing.assert_allclose(f, (12.0, 16.0), rtol=0, atol=_TOL_FORCE)


# --- the paper run ----------------------------------------------------------------


def test_the_paper_run_logs_the_papers_force(paper_run: RunResult) -> None:
    t = paper_run.column("t")
    assert len(t) == 60_000
    np.testing.assert_array_equal(t, np.arange(60_000) * 0.001)
    np.testing.assert_allclose(paper_run.column("f_x"), 7.5 * np.sin(0.5 * t), rtol=0, atol=_TOL_FORCE)
    np.testing.assert_allclose(paper_run.column("f_y"), 7.5 * np.cos(0.5 * t), rtol=0, atol=_TOL_FORCE)
    assert np.all(np.isfinite(paper_run.log[:, : CSV_COLUMNS.index("hand_x")]))
    assert np.all(np.isnan(paper_run.column("hand_x")))  # no hand coupled


@pytest.mark.parametrize("ax", ["x", "y"])
def test_a_velocity_aware_partition_keeps_the_reference_within_the_threshold_plus_one_step(ax: str) -> None:
    """The core's bound, honestly: it cannot hold for the paper's position-only surface (Δ_m crosses
    (1−φ)L at 0.30 m/s, the stiff model needs ~19 ms to stop it, and even the continuous-time model
    peaks 2.6 mm past the threshold: test_reference.py checks that peak against an event-located
    solution). With the surface derived from F_max (controller velocity) it holds on the paper run."""
    result = run(build(SimConfig(controller="velocity")))
    dm1, dm2 = result.column(f"dm1_{ax}"), result.column(f"dm2_{ax}")
    assert np.all(np.isfinite(dm1)) and np.all(np.isfinite(dm2))
    assert result.summary.switches[0 if ax == "x" else 1] > 100  # it does reach the surface, and slides
    assert np.abs(dm1).max() <= result.system.threshold + np.abs(dm2).max() * result.system.config.dt


def test_the_paper_runs_reference_reaches_the_threshold_and_stays_within_3_mm_of_l(
    paper_run: RunResult,
) -> None:
    """What does hold on the paper run: Δ_m reaches the threshold on both axes, never passes L
    by more than the stiff model's stopping distance (3 mm), and the summary says so."""
    cfg, summary = paper_run.system.config, paper_run.summary
    for a, ax in enumerate("xy"):
        dm1 = np.abs(paper_run.column(f"dm1_{ax}"))
        assert dm1.max() > cfg.threshold
        assert dm1.max() < cfg.limit + 3e-3
        assert summary.max_abs_dm1[a] == dm1.max()
        assert summary.switches[a] == np.count_nonzero(np.diff(paper_run.column(f"region_{ax}")))
    assert summary.ref_violation == pytest.approx(
        max(np.abs(paper_run.column(f"dm1_{ax}")).max() for ax in "xy") - cfg.threshold, abs=1e-15)


def test_the_arm_tracks_the_reference_within_1_mm(paper_run: RunResult) -> None:
    err = np.hypot(paper_run.column("xr_x") - paper_run.column("ee_x"),
                   paper_run.column("xr_y") - paper_run.column("ee_y"))
    assert np.all(np.isfinite(err))
    assert err.max() < _TRACKING
    assert paper_run.summary.max_tracking_error == err.max()
    # x_r really moves: the check is not about a parked arm
    assert np.ptp(paper_run.column("xr_x")) > 1.5 and np.ptp(paper_run.column("xr_y")) > 1.5


def test_the_torques_stay_within_40_nm(paper_run: RunResult) -> None:
    tau = np.column_stack([paper_run.column("tau1"), paper_run.column("tau2")])
    assert np.all(np.isfinite(tau))
    assert np.abs(tau).max() < _TORQUE
    assert paper_run.summary.max_abs_tau == tuple(np.abs(tau).max(axis=0))
    assert np.abs(tau).max() > 10.0  # of the order of the paper's "30", not idle


def test_gravity_is_compensated_in_the_vertical_plane() -> None:
    """Same run in both planes: τ differs by G, the motion only by G's change within a held step."""
    flat = run(build(SimConfig(duration=10.0)))
    upright = run(build(SimConfig(duration=10.0, plane="vertical")))
    ee = [np.column_stack([r.column("ee_x"), r.column("ee_y")]) for r in (flat, upright)]
    assert np.all(np.isfinite(ee[1]))
    assert np.abs(ee[0] - ee[1]).max() < _GRAVITY_HOLD
    assert np.abs(flat.column("tau1") - upright.column("tau1")).max() > 5.0


def _ee(result: RunResult) -> np.ndarray:
    return np.column_stack([result.column("ee_x"), result.column("ee_y")])


def _halving_gap(config: SimConfig) -> float:
    """max ‖x(t_k; dt) − x(t_k; dt/2)‖ over the common times of the two runs."""
    coarse = run(build(config))
    fine = run(build(dataclasses.replace(config, dt=config.dt / 2)))
    np.testing.assert_array_equal(coarse.column("t"), fine.column("t")[::2])
    a, b = _ee(coarse), _ee(fine)[::2]
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    return float(np.abs(a - b).max())


def test_halving_dt_changes_a_switch_free_trajectory_by_less_than_1_mm() -> None:
    """The paper's loop with a 3 N force, which never reaches the threshold.

    (With switching, the region is sampled once per step, so Δ_m's bounces off the threshold
    settle differently at dt and dt/2 and the paper run moves by 3.3 mm: dt convergence is a
    property of the switch-free loop, measured here.)

    The force and τ are held over each step, so the loop is first order in dt:
    the gap halves with dt as well.
    """
    config = SimConfig(force_amplitude=3.0, duration=30.0)
    gaps = [_halving_gap(config), _halving_gap(dataclasses.replace(config, dt=0.0005))]
    assert gaps[0] < _DT_HALVING
    assert 1.6 < gaps[0] / gaps[1] < 2.4


def test_two_runs_give_byte_identical_csvs(paper_run: RunResult, tmp_path: pathlib.Path) -> None:
    first, second = tmp_path / "first.csv", tmp_path / "second.csv"
    write_csv(first, paper_run.log)
    write_csv(second, run(build(SimConfig())).log)
    data = first.read_bytes()
    assert data == second.read_bytes()
    lines = data.decode("ascii").splitlines()
    assert lines[0] == _ISSUE_HEADER == ",".join(CSV_COLUMNS)
    assert len(lines) == 1 + 60_000
    assert lines[1].split(",")[0] == "0"


def _spring_hand_run(hands: np.ndarray | None, duration: float) -> RunResult:
    return run(build(SimConfig(force="off", duration=duration)), hands=hands)


def test_a_replay_of_recorded_hands_reproduces_the_run(tmp_path: pathlib.Path) -> None:
    """Record a spring-hand run, read its hand column back, run again: the same CSV, byte for byte."""
    dt, duration = 0.001, 4.0
    n = round(duration / dt)
    t = np.arange(n) * dt
    hands = np.column_stack([0.25 * np.sin(1.5 * t), 0.3 + 0.2 * (1.0 - np.cos(1.5 * t))])
    hands[:300] = np.nan  # the hand grabs the arm after 0.3 s
    recorded = _spring_hand_run(hands, duration)
    f = np.hypot(recorded.column("f_x"), recorded.column("f_y"))
    assert np.all(f[:300] == 0.0) and f[300:].max() > 2.0  # the hand really pulls
    first = tmp_path / "recorded.csv"
    write_csv(first, recorded.log)

    replayed_hands = read_hand_csv(first, dt)
    assert replayed_hands.shape == (n, 2)
    assert np.all(np.isnan(replayed_hands[:300])) and np.all(np.isfinite(replayed_hands[300:]))
    np.testing.assert_array_equal(replayed_hands, hands)  # NaN where NaN, exact elsewhere
    second = tmp_path / "replayed.csv"
    write_csv(second, _spring_hand_run(replayed_hands, duration).log)
    assert first.read_bytes() == second.read_bytes()
    # and the hand mattered: without it the arm stays put
    idle = _spring_hand_run(None, duration)
    assert np.abs(_ee(idle) - _ee(recorded)).max() > 0.05


# --- the compiled kernels follow their sources ------------------------------------

_PROBE = """
from smrac.config import SimConfig
from smrac.controller import control_torque
from smrac.system import build
m = build(SimConfig()).model
print(repr(control_torque(m, 0.3, 1.2, 0.1, -0.2, 0.5, 0.6, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0)))
"""


def test_an_edited_arm_kernel_reaches_the_cached_controller(tmp_path: pathlib.Path) -> None:
    """numba's on-disk cache (smrac._jit, cache=True) is keyed on each kernel's own file only.

    In a private copy of the package: run the controller (compiling and caching it),
    double p1 = m2 l2² in arm.py's mass matrix, run again. The new torque must be
    τ + ΔM v with ΔM = p1 [[1, 1], [1, 1]] and v = J⁻¹(a − J̇ q̇); a stale cache of
    controller.py would keep the old one.
    """
    shutil.copytree(_REPO / "smrac", tmp_path / "smrac", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(_REPO / "urdf", tmp_path / "urdf")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tmp_path)

    def probe() -> np.ndarray:
        out = subprocess.run([sys.executable, "-c", _PROBE], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=120, check=True)
        return np.array(ast.literal_eval(out.stdout.strip()))  # a tuple of two floats

    before = probe()
    arm_py = tmp_path / "smrac" / "arm.py"
    source = arm_py.read_text(encoding="utf-8")
    assert "    p1 = m2 * l2 * l2\n" in source
    arm_py.write_text(source.replace("    p1 = m2 * l2 * l2\n", "    p1 = 2.0 * m2 * l2 * l2\n"), encoding="utf-8")
    after = probe()

    system = build(SimConfig())
    arm, cfg = system.arm.geometry, system.config
    q, qd = np.array([0.3, 1.2]), np.array([0.1, -0.2])
    J = dyn.jacobian(arm, q)
    a = cfg.kp * (np.array([0.5, 0.6]) - dyn.forward_kinematics(arm, q)) - cfg.kd * (J @ qd)
    v = np.linalg.solve(J, a - dyn.jacobian_dot(arm, q, qd) @ qd)
    expected = before + arm.m2 * arm.l2**2 * np.ones((2, 2)) @ v
    assert np.all(np.isfinite(after))
    np.testing.assert_allclose(after, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_a_hand_through_the_base_stops_the_run_as_singular() -> None:
    """A hand behind the base drags the tip through the singular point (det J = 0 there):
    the run stops with a SINGULAR status instead of reporting kN·m torques as "ok"."""
    from smrac.step import MIN_DET_J, SINGULAR, STATUS

    system = build(SimConfig(force="off", duration=5.0))
    hands = np.tile([0.0, -0.6], (system.n_steps, 1))
    result = run(system, hands=hands, raise_on_failure=False)
    assert result.summary.status.startswith(STATUS[SINGULAR])
    assert result.log.shape[0] < system.n_steps
    q2 = result.state[Q2]
    assert abs(system.arm.geometry.l1 * system.arm.geometry.l2 * np.sin(q2)) < 2 * MIN_DET_J  # stopped near it
    assert np.all(np.isfinite(result.log[:, : CSV_COLUMNS.index("hand_x")]))
