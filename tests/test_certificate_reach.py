"""Issue 24: a chain's certificate covers the self-motion its run can reach, for as long as it runs, and what it
cannot cover it refuses or stops; the sensor model and the declared set are in the verdict; certify's verdict has
an exit status of its own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from smrac import forces
from smrac.config import SimConfig
from smrac.controllers import sensor_reach, uncovered
from smrac.errors import ConfigError
from smrac.robot.catalog import resolve_arm
from smrac.sim import run
from smrac.step import LEFT_RANGE
from smrac.system import build


def _three_link(**fields: object) -> SimConfig:
    source = resolve_arm("three_link")
    base: dict[str, object] = dict(arm="three_link", x_d=source.x_d, limit=source.limit, controller="certified",
                                   f_max=5.0)
    base.update(fields)
    return SimConfig(**base)  # type: ignore[arg-type]


def _bang_bang(seed: int, duration: float, f_max: float) -> forces.ForceTable:
    """The skeptic's force: F_max in a random direction, held 0.05–1 s, switched again and again."""
    rng = np.random.default_rng(seed)
    t = [0.0]
    while t[-1] < duration:
        t.append(t[-1] + float(rng.uniform(0.05, 1.0)))
    angle = rng.uniform(0.0, 2.0 * np.pi, len(t))
    f = f_max * np.column_stack([np.cos(angle), np.sin(angle)])
    f[-1] = 0.0  # the last row (at t >= duration) closes the table
    return forces.ForceTable(np.array(t), f, "bang-bang")


@pytest.mark.slow
def test_long_hard_pushes_on_the_three_link_stay_in_the_box_within_the_torque_limits_and_never_stop() -> None:
    """docs/safety.md §9's own example under 60 s of bang-bang at F_max. At L = 0.4 m seed 0 ran into a
    singular configuration at t = 20.4 s and seed 3 commanded 1.19 τ_max; with the joint range alone, both
    ended at a safety stop. Over the catalogued box (L = 0.25 m), where the posture's rest is one branch, every
    run reaches its horizon: inside the box, every commanded torque within its limit, every configuration
    within the certified range, and the stop never fires."""
    base = _three_link()
    system = build(base)
    lo = np.array(system.model.joint_lo[:3])
    hi = np.array(system.model.joint_hi[:3])
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    for seed in (0, 1, 3):
        cfg = dataclasses.replace(base, force="table", force_table=_bang_bang(seed, 60.0, base.f_max), duration=60.0)
        result = run(build(cfg), raise_on_failure=False)
        assert result.status.ok, f"seed {seed}: {result.status}"
        assert result.summary.ee_violation == 0.0
        assert result.summary.max_torque_ratio <= 1.0
        q = np.column_stack([result.column(f"q{j}") for j in (1, 2, 3)])
        assert np.all(q >= lo) and np.all(q <= hi)


def test_a_box_over_which_the_posture_rest_folds_is_refused() -> None:
    """The skeptic's box (L = 0.4 m): walking the end-effector down the left wall and back up lands the
    posture task on another branch (3.2 rad away at (−0.4, 0.5) m), from which a long run wound into a singular
    configuration. The certified controller refuses it in one line, naming the field."""
    with pytest.raises(ConfigError, match=r"^limit = 0.4: lets the posture task settle [0-9.]+ rad apart at "
                                          r"\(-0.4, 0.5\) m, by the path taken there"):
        build(_three_link(limit=0.4))
    build(_three_link(limit=0.4, controller="compliant"))  # the others have no certificate to refuse


def test_the_posture_rest_is_where_pinocchio_finds_the_null_space_posture_error_zero() -> None:
    """smrac.posture.posture_rest against an independent rigid-body library: at each rest, pinocchio's mass
    matrix and Jacobian give N (q₀ − q) = 0 with N the dynamically consistent null-space projector, and the
    end-effector is at its target."""
    import pinocchio as pin

    from smrac.posture import posture_rest

    system = build(_three_link(controller="compliant"))
    chain = system.arm.chain
    assert chain is not None
    model = pin.buildModelFromUrdf(str(resolve_arm("three_link").urdf))
    data = model.createData()
    frame = model.getFrameId("ee_link")
    posture = np.array(system.model.posture[:3])
    rng = np.random.default_rng(3)
    for _ in range(8):
        target = np.array([0.0, 0.9]) + rng.uniform(-0.25, 0.25, 2)
        q = posture_rest(chain, target, posture, posture, None)
        assert q is not None
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:2]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        Minv_Jt = np.linalg.solve(M, J.T)
        N = np.eye(3) - Minv_Jt @ np.linalg.solve(J @ Minv_Jt, J)
        assert np.abs(N @ (posture - q)).max() < 1e-8
        assert np.abs(data.oMf[frame].translation[:2] - target).max() < 1e-9


def test_the_safety_stop_fires_before_a_torque_is_commanded_outside_the_range() -> None:
    """A run started with a joint past the certified range stops at its first step, with no torque commanded."""
    system = build(_three_link(force="off", duration=0.01))
    state = system.initial_state()
    state[3] = system.model.joint_hi[2] + 0.01  # q3, just past its face (state: t, q1..q3, ...)
    from smrac.step import simulate

    log = np.zeros((10, len(system.layout.LOG_COLUMNS)))
    done, status = simulate(system.model, system.table, state, np.full((1, 2), np.nan), log, system.arm.arrays)
    assert (done, status) == (0, LEFT_RANGE)


def test_other_controllers_have_no_joint_range() -> None:
    system = build(_three_link(controller="compliant"))
    assert all(v == -np.inf for v in system.model.joint_lo) and all(v == np.inf for v in system.model.joint_hi)


@pytest.mark.parametrize("field", ["posture_kp", "posture_kd"])
def test_a_free_self_motion_is_refused(field: str) -> None:
    with pytest.raises(ConfigError, match=rf"{field} = 0.0: leaves smrac_three_link's self-motion free"):
        build(_three_link(**{field: 0.0}))


def test_the_sensor_models_reach_is_bias_deadband_and_the_low_pass_lag() -> None:
    cfg = SimConfig(sensor_bias=(0.3, 0.4), sensor_deadband=0.2, sensor_cutoff=1.0, f_max=5.0)
    reach, how = sensor_reach(cfg)
    assert reach == pytest.approx(0.5 + 0.2 + 10.0, rel=1e-15)
    assert "bias 0.5 N" in how and "deadband 0.2 N" in how and "2 F_max = 10 N" in how
    assert sensor_reach(dataclasses.replace(cfg, sensor_noise=0.1))[0] == np.inf


def test_the_low_pass_the_certificate_does_not_bound_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    from smrac.cli import main

    assert main(["run", "--controller", "certified", "--sensor-cutoff", "1", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sensor_error = 0.0" in err[0] and "low-pass" in err[0]


def test_a_declared_bound_is_met_within_rounding() -> None:
    """1.1 − 1 = 0.10000000000000009 > 0.1 in floating point: the README's own run was flagged."""
    assert uncovered(SimConfig(plant_mass_scale=1.1, mass_tolerance=0.1)) == ()
    assert uncovered(SimConfig(plant_mass_scale=1.1001, mass_tolerance=0.1)) != ()


@pytest.mark.slow
def test_certify_says_what_it_does_not_cover_and_exits_4_when_nothing_holds(
        capsys: pytest.CaptureFixture[str]) -> None:
    from smrac.cli import main

    assert main(["certify", "--payload", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "not covered: the plant's payload 0.5 kg is beyond payload_max = 0 kg" in out
    assert main(["certify", "--sensor-cutoff", "1"]) == 4
    out = capsys.readouterr().out
    assert "does NOT hold" in out and "the sensor: the sensor's error can reach 40 N" in out


def _null_speed_numpy(chain: object, q: np.ndarray, qd: np.ndarray) -> float:
    """|N q̇| with N = I − M⁻¹J_vᵀ(J_v M⁻¹ J_vᵀ)⁻¹J_v by numpy's own solves (a planar arm: the position rows)."""
    from smrac.robot.dynamics import jacobian, mass_matrix

    J = jacobian(chain, q)[:2]  # type: ignore[arg-type]
    Minv_Jt = np.linalg.solve(mass_matrix(chain, q), J.T)  # type: ignore[arg-type]
    N = np.eye(q.shape[0]) - Minv_Jt @ np.linalg.solve(J @ Minv_Jt, J)
    return float(np.linalg.norm(N @ qd))


def test_the_step_reads_the_self_motions_speed_as_numpy_does_and_stops_past_its_limit() -> None:
    """chain_null_speed (the compiled step's, read off the law's own factors) against numpy's projector at
    seeded states; a run started with a self-motion faster than null_speed_limit stops at its first step,
    and one just under it does not."""
    from smrac.controller import chain_control_work, chain_gains, chain_null_speed, chain_torque
    from smrac.robot.dynamics import chain_terms
    from smrac.step import NULL_SPEED, simulate

    system = build(_three_link(force="off", duration=0.01))
    chain = system.arm.chain
    assert chain is not None and system.model.null_speed_max == 1.0
    gains = chain_gains(system.model)
    rng = np.random.default_rng(5)
    n = chain.n
    for _ in range(20):
        q = system.initial_state()[1:1 + n] + rng.uniform(-0.3, 0.3, n)
        qd = rng.normal(0.0, 1.0, n)
        p, R, J, jdqd = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6)
        M, h = np.empty((n, n)), np.empty(n)
        chain_terms(chain.arrays, q, qd, np.array([0.0, 0.0, -9.81]), p, R, J, jdqd, M, h)
        work = chain_control_work(gains, n)
        xr = np.zeros((3, 3))
        xr[:2, 0] = p[:2]
        chain_torque(gains, q, qd, p, R, J, jdqd, M, h, xr, np.zeros(3), work)
        assert chain_null_speed(gains, qd, J, work) == pytest.approx(_null_speed_numpy(chain, q, qd), rel=1e-9)
    state = system.initial_state()
    q0 = state[1:1 + n].copy()
    from smrac.robot.dynamics import jacobian

    _, _, vt = np.linalg.svd(jacobian(chain, q0)[:2])
    for speed, expected in ((1.01, (0, NULL_SPEED)), (0.99, None)):
        state[1 + n:1 + 2 * n] = speed * vt[2]  # a pure self-motion: N q̇ = q̇, |q̇| = speed
        log = np.zeros((10, len(system.layout.LOG_COLUMNS)))
        done, status = simulate(system.model, system.table, state.copy(), np.full((1, 2), np.nan), log,
                                system.arm.arrays)
        if expected is None:
            assert status != NULL_SPEED and done > 0
        else:
            assert (done, status) == expected


def test_the_torque_bound_holds_at_every_sampled_state_with_a_self_motion() -> None:
    """Eq. T9 with the self-motion's speed: at the certificate's own configurations, the controller's command
    at seeded states of the envelope (|ẋ_a| ≤ speed, |N q̇| ≤ null_speed_limit, |a_a| ≤ accel, |F_meas| ≤ F_max)
    never passes the bound the coefficients give there. The law is evaluated directly, not through its
    polarised coefficients; half the states sit on the envelope's faces, where the bound is tightest."""
    from smrac.certify.chain import ChainBounds, _command

    system = build(_three_link(force="off", duration=0.01))
    assert system.arm.arrays is not None
    from smrac.chain_setup import chain_setup

    setup = chain_setup(system.config, system.arm.chain)
    probe = setup.probe(system.config)
    bounds = ChainBounds(probe)
    coef, P, B = bounds._coef, bounds._P, bounds._B
    speed, accel, f_meas, nu = 1.0, 11.6, 5.0, bounds.null_speed
    assert nu == 1.0
    rng = np.random.default_rng(11)
    rays, points = probe.configurations.shape[:2]
    worst = 0.0
    for _ in range(300):
        i, k = int(rng.integers(rays)), int(rng.integers(points))
        q = np.ascontiguousarray(probe.configurations[i, k])
        xd = rng.choice([-1.0, 1.0], 2) * speed if rng.random() < 0.5 else rng.uniform(-speed, speed, 2)
        eta = rng.choice([-1.0, 1.0]) * (nu if rng.random() < 0.5 else rng.uniform(0.0, nu))
        a = rng.choice([-1.0, 1.0], 2) * accel if rng.random() < 0.5 else rng.uniform(-accel, accel, 2)
        f = rng.normal(size=2)
        f = np.array([*(f / np.linalg.norm(f) * f_meas), 0.0])
        qd = np.ascontiguousarray(P[i, k] @ xd + B[i, k][:, 0] * eta)
        tau = _command(probe.model, probe, q, qd, a, f)
        c = coef[i, k]
        bound = (c[:, 0] * accel + c[:, 1] * (2 * speed ** 2 + nu ** 2) + c[:, 2] * speed + c[:, 3] + c[:, 4] * f_meas
                 + c[:, 5] * nu)
        assert np.all(np.abs(tau) <= bound * (1 + 1e-9) + 1e-9)
        worst = max(worst, float((np.abs(tau) / bound).max()))
    assert worst > 0.5  # the states reach well into the bound: the test is not vacuous
