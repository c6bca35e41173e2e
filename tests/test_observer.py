"""The momentum observer (smrac.observer) and the controller object that runs it (force_source "observer").

Against oracles: the discrete observer's closed form r_k = τ_ext (1 − e^{−K_O t_k}) for a step of τ_ext, on
an arm held at rest (exact) and on one moving under a tight ODE solve of its equations (scipy); the task force
against numpy's pseudo-inverse; the controller stepped against our plant (the step's RK4) under a known
human force: the step's time constant 1/K_O, the ramp's lag Ḟ dt / (1 − e^{−K_O dt}), and under a payload and
heavier links the steady error J^{−T} (g_model − g_plant) of the closed forms; and MuJoCo's Panda, pushed
through ``xfrc_applied`` at its end-effector. Then the bad inputs, each refused in one line.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import sys

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac import arm
from smrac.cli import build_parser, config_from_args
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.observer import (
    OBSERVER_SIGMA,
    ROW_R,
    discrete_factor,
    force_work,
    observer_start,
    observer_state,
    observer_update,
    task_force,
)
from smrac.realtime_controller import Controller, RobotConventions
from smrac.step import arm_rk4

Arr = NDArray[np.float64]

K_O, DT = 50.0, 1e-3
#: The observer in simulation's conventions (the step's own torque, no rate limit, no clamp, no zero start).
OBSERVED = dataclasses.replace(RobotConventions.simulation(), force_source="observer")
#: ... and with gravity left to the robot (the test's plant adds the model's g(q) to what is sent).
OBSERVED_WITHOUT_GRAVITY = dataclasses.replace(OBSERVED, without_gravity=True)
#: [N·m] the moving arm's quadrature error: the trapezoid on M and h over a 1 ms interval, O(dt²) of their
#: change (measured 2.4e-4 with the arm at up to 1.4 rad/s; the closed form's own values are 0.8 N·m).
_QUADRATURE = 1e-3
#: [N] the error beyond the heavier plant's closed form after 12 s: the arm still creeps (|q̇| ~ 1e-4 rad/s),
#: and the heavier links' (M_model − M_plant) q̈ shows (measured 2.7e-3 N with the links 1.2×, 1e-5 N without).
_SETTLED = 5e-3


def _config(argv: str) -> SimConfig:
    return config_from_args(build_parser().parse_args(["run", *argv.split()]))


def _two_link(plane: str = "vertical", **kwargs: object) -> SimConfig:
    """The paper's arm, stiff admittance (it settles), no force of its own: the test applies the human's."""
    return SimConfig(plane=plane, controller="stiff", force="constant", constant_force=(0.0, 0.0), **kwargs)  # type: ignore[arg-type]


def _terms(m: object, q: Arr, qd: Arr) -> tuple[Arr, Arr, Arr, Arr]:
    """The two-link's M (2, 2), h = C q̇ + G (2,), G (2,) and J (2, 2) of the model's masses (smrac.arm)."""
    M11, M12, M22 = arm.mass_terms(m.l1, m.l2, m.m1, m.m2, q[1])  # type: ignore[attr-defined]
    C11, C12, C21, C22 = arm.coriolis_terms(m.l1, m.l2, m.m2, q[1], qd[0], qd[1])  # type: ignore[attr-defined]
    G = np.array(arm.gravity_terms(m.l1, m.l2, m.m1, m.m2, m.g, q[0], q[1]))  # type: ignore[attr-defined]
    J = np.array(arm.jacobian_terms(m.l1, m.l2, q[0], q[1])).reshape(2, 2)  # type: ignore[attr-defined]
    M = np.array([[M11, M12], [M12, M22]])
    return M, np.array([C11 * qd[0] + C12 * qd[1], C21 * qd[0] + C22 * qd[1]]) + G, G, J


def test_a_step_of_the_external_torque_on_an_arm_at_rest_is_the_closed_form() -> None:
    """The arm held still against τ_ext (τ = g − τ_ext): r_k = τ_ext (1 − e^{−K_O t_k}), to rounding."""
    m = Controller(_two_link(), OBSERVED).system.model
    q, qd = np.array([0.3, 1.1]), np.zeros(2)
    M, h, G, _ = _terms(m, q, qd)
    tau_ext = np.array([0.8, -0.5])
    O = observer_state(2)
    observer_start(qd, M, h, O)
    for k in range(1, 201):
        observer_update(K_O, DT, qd, G - tau_ext, M, h, O)
        expected = tau_ext * (1.0 - math.exp(-K_O * k * DT))
        assert np.abs(O[ROW_R, :2] - expected).max() <= 1e-13


def test_a_step_of_the_external_torque_on_a_moving_arm_is_the_closed_form_to_the_quadrature() -> None:
    """The two-link's equations M q̈ + C q̇ + G = τ + τ_ext solved to 1e-12 (DOP853) over each 1 ms interval,
    τ a joint PD held over it, τ_ext a step at t = 0: r_k against τ_ext (1 − e^{−K_O t_k})."""
    integrate = pytest.importorskip("scipy.integrate")
    m = Controller(_two_link(), OBSERVED).system.model
    tau_ext = np.array([0.8, -0.5])
    q, qd = np.array([0.3, 1.1]), np.zeros(2)
    q_home = q.copy()

    def rhs(_t: float, y: Arr, tau: Arr) -> Arr:
        M, h, _, _ = _terms(m, y[:2], y[2:])
        return np.concatenate([y[2:], np.linalg.solve(M, tau + tau_ext - h)])

    O = observer_state(2)
    M, h, G, _ = _terms(m, q, qd)
    observer_start(qd, M, h, O)
    worst, fastest = 0.0, 0.0
    for k in range(1, 301):
        t = (k - 1) * DT
        tau = G - 20.0 * (q - q_home - 0.3 * math.sin(8.0 * t)) - 2.0 * qd  # it moves: a wave about q_home
        y = integrate.solve_ivp(rhs, (0.0, DT), np.concatenate([q, qd]), method="DOP853", rtol=1e-12, atol=1e-12,
                                args=(tau,)).y[:, -1]
        q, qd = y[:2], y[2:]
        M, h, G, _ = _terms(m, q, qd)
        observer_update(K_O, DT, qd, tau, M, h, O)
        expected = tau_ext * (1.0 - math.exp(-K_O * k * DT))
        assert np.all(np.isfinite(O[ROW_R, :2]))
        worst, fastest = max(worst, float(np.abs(O[ROW_R, :2] - expected).max())), max(fastest, float(np.abs(qd).max()))
    assert fastest > 0.5  # the arm moved
    assert worst <= _QUADRATURE, worst


def test_the_task_force_is_the_pseudo_inverse_and_damped_near_a_singularity() -> None:
    rng = np.random.default_rng(26)
    J, r, f = rng.normal(size=(6, 7)), rng.normal(size=7), np.zeros(3)
    damping = task_force(J, 3, r, force_work(3), f)
    assert damping == 0.0
    assert np.allclose(f, np.linalg.pinv(J[:3]).T @ r, rtol=1e-12, atol=1e-12)
    J[2] = J[1] * (1.0 + 1e-9)  # two task rows all but parallel: σ_min ~ 1e-9 m
    damping = task_force(J, 3, r, force_work(3), f)
    assert math.isclose(damping, OBSERVER_SIGMA ** 2, rel_tol=1e-6)
    assert np.all(np.isfinite(f)) and np.abs(f).max() <= np.abs(r).sum() * np.abs(J).max() / OBSERVER_SIGMA ** 2


def _push(c: Controller, force: object, seconds: float, gravity_added: bool = False) -> dict[str, Arr]:
    """The controller against our plant (the step's RK4, the plant's own masses) for ``seconds``, the human force
    ``force(t)`` (2,) [N] held over each step. Per call k: F̂_k and r_k, the force over the interval that ended
    at it, F at t_k, and (q, q̇) at it."""
    m, lay = c.system.model, c.layout
    q, qd = c.command.state[lay.Q].copy(), c.command.state[lay.QD].copy()
    unread = np.zeros(3)  # the observer reads no force
    n = int(round(seconds / m.dt))
    out = {name: np.zeros((n, width)) for name, width in
           (("estimate", 2), ("residual", 2), ("applied", 2), ("now", 2), ("joints", 4))}
    last = np.zeros(2)
    for k in range(n):
        command = c.update(q, qd, unread, m.dt)
        assert command.ok, command.status_text()
        F = np.asarray(force(k * m.dt), dtype=np.float64)  # type: ignore[operator]
        out["estimate"][k], out["residual"][k] = command.force_estimate, command.residual
        out["applied"][k], out["now"][k], out["joints"][k] = last, F, (*q, *qd)
        tau = command.torque + (command.gravity if gravity_added else 0.0)
        q[0], q[1], qd[0], qd[1] = arm_rk4(m, tau[0], tau[1], F[0], F[1], q[0], q[1], qd[0], qd[1])
        last = F
    assert all(np.all(np.isfinite(a)) for a in out.values())
    return out


def _motion_lag(m: object, run: dict[str, Arr]) -> Arr:
    """Per call, |J^{−T} J̇ᵀ F| / K_O (max-norm) [N]: the filter's lag behind τ_ext = Jᵀ F that the arm's motion
    makes, for a force held still (J̇ by the samples' difference, the closed-form J)."""
    joints, applied = run["joints"], run["applied"]
    lag = np.zeros(joints.shape[0])
    J_last = _terms(m, joints[0, :2], joints[0, 2:])[3]
    for k in range(1, joints.shape[0]):
        J = _terms(m, joints[k, :2], joints[k, 2:])[3]
        lag[k] = np.abs(np.linalg.solve(J.T, (J - J_last).T @ applied[k])).max() / (DT * K_O)
        J_last = J
    return lag


def _within(error: Arr, lag: Arr, window: slice) -> None:
    """max |error| over ``window`` within the motion's lag, its largest over the window and the 5 time constants
    before it (the filter remembers), +10 % and 1e-4 N (the quadrature)."""
    allowed = 1.1 * lag[window.start - 100:window.stop].max() + 1e-4
    assert np.abs(error[window]).max() <= allowed, (np.abs(error[window]).max(), allowed)


def test_the_estimate_follows_a_step_and_a_ramp_of_the_true_force_on_our_plant() -> None:
    """At rest with no push F̂ is zero; a step of F at 0.5 s is followed as F (1 − e^{−K_O (t − 0.5)}); after
    the transient F̂ = F; a ramp Ḟ from 2 s is followed a steady lag Ḟ dt / (1 − e^{−K_O dt}) behind. Beyond these
    closed forms (J fixed), the arm's motion adds the lag behind J̇ᵀ F (:func:`_motion_lag`, up to 0.01 N here)."""
    c = Controller(_two_link(), OBSERVED)
    F0, rate = np.array([2.0, -1.0]), np.array([10.0, 5.0])

    def force(t: float) -> Arr:
        return F0 * (t >= 0.5) + rate * max(t - 2.0, 0.0)

    run = _push(c, force, 3.0)
    estimate, now = run["estimate"], run["now"]
    lag = _motion_lag(c.system.model, run)
    assert np.abs(estimate[:500]).max() <= 1e-9  # the arm held at x_d by the exact model: nothing to see
    t = np.arange(estimate.shape[0]) * DT
    closed = F0 * (1.0 - np.exp(-K_O * np.clip(t - 0.5, 0.0, None)))[:, None]  # F over j intervals since 0.5 s
    _within(estimate - closed, lag, slice(501, 2000))  # the step's transient, then F̂ = F
    ramp = rate * DT / (1.0 - math.exp(-K_O * DT))  # 0.205 N per 10 N/s at K_O = 50 1/s
    _within(now - estimate - ramp, lag, slice(2400, 3000))  # 8 time constants into the ramp
    assert np.abs(run["joints"][500:, 2:]).max() > 0.2 and lag.max() > 5e-3  # the push moved the arm meanwhile


def test_the_joint_error_stays_within_the_rate_bound() -> None:
    """|τ_ext − r| ≤ (R / K_O)(x/2) coth(x/2), x = K_O dt (smrac.observer, on the exact model), R the rate of
    τ_ext = Jᵀ F at the samples (J the closed form's at q_k, F the force held over the interval ending there)."""
    c = Controller(_two_link(), OBSERVED)
    m = c.system.model
    run = _push(c, lambda t: np.array([10.0, 5.0]) * t, 1.0)
    pairs = zip(run["joints"], run["applied"], strict=True)
    tau_ext = np.array([_terms(m, jq[:2], jq[2:])[3].T @ f for jq, f in pairs])
    R = np.abs(np.diff(tau_ext, axis=0)).max(axis=0) / DT
    bound = R / K_O * discrete_factor(K_O, DT)
    late = slice(300, None)  # 15 time constants: the start's transient (r = 0 at t = 0) gone
    error = np.abs(tau_ext[late] - run["residual"][late])
    assert np.all(error <= bound + _QUADRATURE), (error.max(axis=0), bound)
    assert np.all(error.max(axis=0) >= 0.9 * bound)  # and tight: a ramp's lag is the bound


@pytest.mark.parametrize("conventions", [OBSERVED, OBSERVED_WITHOUT_GRAVITY], ids=["with-gravity", "without-gravity"])
def test_a_heavier_plant_is_seen_as_a_push_of_its_extra_weight(conventions: RobotConventions) -> None:
    """The plant carries 0.5 kg at the tip and links 1.2× the model's: at rest F̂ − F = J^{−T} (g_model − g_plant)
    (the closed forms at the final q); the payload's weight in full, which no gain removes."""
    c = Controller(_two_link(payload=0.5, plant_mass_scale=1.2), conventions)
    m = c.system.model
    F0 = np.array([2.0, -1.0])
    run = _push(c, lambda t: F0, 12.0, gravity_added=conventions.without_gravity)
    estimate, q, qd = run["estimate"], run["joints"][-1, :2], run["joints"][-1, 2:]
    assert np.abs(qd).max() < 1e-3  # the arm has (nearly) settled
    _, _, g_model, J = _terms(m, q, qd)
    g_plant = np.array(arm.gravity_terms(m.l1, m.l2, m.pm1, m.pm2, m.g, q[0], q[1]))
    closed = np.linalg.solve(J.T, g_model - g_plant)
    assert closed[1] < -4.9  # the payload's 4.9 N, and the links' extra weight on top
    assert np.abs(estimate[-1] - F0 - closed).max() <= _SETTLED


def test_the_observer_on_mujocos_panda_pushed_at_its_end_effector() -> None:
    """MuJoCo compiles the Panda's URDF and steps it (its own dynamics, RK4); the force acts on the body at the
    end-effector point through xfrc_applied; the joints are read back from MuJoCo. F̂ against the force."""
    pytest.importorskip("mujoco")
    from smrac.mujoco_plant import MujocoPlant

    config = _config("--arm panda --controller stiff --force 0 0")
    c = Controller(config, OBSERVED)
    plant = MujocoPlant(c.system)
    lay = c.layout
    q, qd = c.command.state[lay.Q].copy(), c.command.state[lay.QD].copy()
    unread, F0 = np.zeros(6), np.array([3.0, -2.0, 4.0])
    errors = []
    for k in range(2000):
        command = c.update(q, qd, unread, DT)
        assert command.ok, command.status_text()
        F = F0 if k >= 500 else np.zeros(3)
        if k in (500 + 20, 500 + 60):  # one and three time constants after the step
            assert np.abs(command.force_estimate - F0 * (1.0 - math.exp(-K_O * (k - 500) * DT))).max() <= 0.02
        if k >= 800:
            errors.append(np.abs(command.force_estimate - F0).max())
        q, qd = plant.advance(q, qd, command.torque, F)
    assert np.all(np.isfinite(errors)) and np.abs(qd).max() > 0.1  # the push moved the arm
    assert max(errors) <= 0.05, max(errors)  # measured 0.012 N (0.3 %) with the arm moving at 0.5 rad/s


def test_observed_calls_allocate_no_python_block_and_reset_starts_the_observer_again() -> None:
    c = Controller(_two_link(), OBSERVED)
    lay = c.layout
    q, dq, f = c.command.state[lay.Q].copy(), np.zeros(2), np.zeros(3)
    dq[0] = 0.1
    for _ in range(2000):
        c.update(q, dq, f, DT)
    assert np.abs(c.command.residual).max() > 0.01  # a motion the model cannot explain (q̇ constant, q not moving)

    def blocks(calls: int, call: object) -> int:
        gc.collect()
        before = sys.getallocatedblocks()
        for _ in range(calls):
            call()  # type: ignore[operator]
        return sys.getallocatedblocks() - before

    def update() -> object:
        return c.update(q, dq, f, DT)

    def empty() -> object:
        return c.command

    # beyond an empty loop's, the least of three rounds (tests/test_robot_controller.py): not one per call
    extra = {n: min(blocks(n, update) for _ in range(3)) - min(blocks(n, empty) for _ in range(3))
             for n in (1000, 10_000)}
    assert extra[1000] <= 2 and extra[10_000] <= extra[1000], extra
    c.reset()
    c.update(q, dq, f, 0.0)
    assert np.all(c.command.residual == 0.0) and np.all(c.command.force_estimate == 0.0)


@pytest.mark.parametrize(("gain", "message"), [
    (0.0, "observer_gain = 0.0: must be a number > 0 1/s"),
    (-5.0, "observer_gain = -5.0: must be a number > 0 1/s"),
    (math.nan, "observer_gain = nan: must be a number > 0 1/s"),
    (True, "observer_gain = True: must be a number > 0 1/s"),
])
def test_a_gain_not_above_zero_is_refused(gain: object, message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        RobotConventions(force_source="observer", observer_gain=gain)  # type: ignore[arg-type]
    assert str(caught.value) == message


def test_a_gain_above_the_sampling_rate_is_refused() -> None:
    with pytest.raises(ConfigError) as caught:
        Controller(_two_link(), dataclasses.replace(OBSERVED, observer_gain=1500.0))
    assert str(caught.value) == ("observer_gain = 1500.0: K_O dt = 1.5 at dt = 0.001 s: must be <= 1 (the "
                                 "observer's bandwidth at most the sampling rate, K_O <= 1000 1/s)")
    Controller(_two_link(), dataclasses.replace(RobotConventions.simulation(), observer_gain=1500.0))  # unused: fine


def test_the_certified_controller_refuses_the_observer() -> None:
    config = _config("--arm panda --controller certified --f-max 1.5 --limit 0.1 --accel-limit 3 --brake-decel 3 "
                     "--speed-limit 0.5")
    with pytest.raises(ConfigError) as caught:
        Controller(config, RobotConventions.franka("observer"))
    assert str(caught.value) == ("force_source = 'observer': the certified controller's certificate covers "
                                 "|F_meas − F| <= sensor_error, and the observer's error (its lag, the model's error "
                                 "in full) is bounded by nothing it checks")
    assert "\n" not in str(caught.value)
