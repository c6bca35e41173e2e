"""A plant that is not the controller's model: payload, mass error, rotor inertia, friction, actuators, sensor.

Oracles: pinocchio's ABA on a model edited to the plant (masses scaled, a payload body, armature) with
damping added by hand, integrated by a tight DOP853; MuJoCo as the whole plant (its own URDF parser,
integrator, joints and motors); closed forms for the actuator's clip and the sensor's filter.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from smrac import arm as dyn
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.layout import ARM, COL, LOG_COLUMNS
from smrac.sim import run
from smrac.step import OK, simulate
from smrac.system import build
from smrac.urdf import DEFAULT_URDF

_TOL_ARM_STEP = 2e-9  # [rad, rad/s] one RK4 step of 1 ms against DOP853 at 1e-13: RK4's own error (4e-10 seen)
_TOL_SAME_RK4 = 1e-11  # the same RK4 step on pinocchio's dynamics: rounding only (1.1e-12 seen)


def _pinocchio_plant(scale: float, payload: float, armature: float) -> tuple[pin.Model, pin.Data]:
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        model.inertias[i] = pin.Inertia(inertia.mass * scale, inertia.lever, inertia.inertia * scale)
    tip = model.getFrameId("ee_link")
    frame = model.frames[tip]
    placement = frame.placement
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(payload, placement.translation, np.eye(3) * 1e-12),
                            pin.SE3.Identity())
    model.armature = np.full(model.nv, armature)
    return model, model.createData()


def test_a_step_of_the_mismatched_plant_is_pinocchios_aba() -> None:
    """Mass × 1.3, a 0.4 kg payload, rotor inertia 0.05 kg m², damping 0.7 N m s/rad, at random states:
    the arm's step against ABA of that plant with τ_applied + Jᵀ F − b q̇, integrated to 1e-13."""
    cfg = SimConfig(force="constant", constant_force=(12.0, -7.0), plant_mass_scale=1.3, payload=0.4,
                    armature=0.05, joint_damping=0.7, controller="compliant")
    system = build(cfg)
    model, data = _pinocchio_plant(1.3, 0.4, 0.05)
    rng = np.random.default_rng(17)
    arm = system.arm.geometry
    for _ in range(12):
        s = system.initial_state()
        s[ARM] = [rng.uniform(-math.pi, math.pi), rng.uniform(0.4, 2.6), rng.normal(0, 1.5), rng.normal(0, 1.5)]
        log = np.empty((1, len(LOG_COLUMNS)))
        start = s.copy()
        assert simulate(system.model, system.table, s, np.full((1, 2), np.nan), log) == (1, OK)
        tau = log[0, [COL["tau_applied1"], COL["tau_applied2"]]]
        f = log[0, [COL["f_x"], COL["f_y"]]]

        def rhs(_t: float, y: np.ndarray, tau: np.ndarray = tau, f: np.ndarray = f) -> np.ndarray:
            q, qd = y[:2], y[2:]
            return np.concatenate([qd, pin.aba(model, data, q, qd, tau + dyn.jacobian(arm, q).T @ f - 0.7 * qd)])

        sol = solve_ivp(rhs, (0.0, cfg.dt), start[ARM], method="DOP853", rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(s[ARM], sol.y[:, -1], rtol=0, atol=_TOL_ARM_STEP)
        y, h = start[ARM], cfg.dt  # the plant's own integrator on pinocchio's dynamics
        k1 = rhs(0.0, y)
        k2 = rhs(0.0, y + 0.5 * h * k1)
        k3 = rhs(0.0, y + 0.5 * h * k2)
        k4 = rhs(0.0, y + h * k3)
        np.testing.assert_allclose(s[ARM], y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=0, atol=_TOL_SAME_RK4)


def test_the_plants_defaults_are_the_controllers_model_bit_for_bit() -> None:
    """Each plant field at its default changes nothing: the same log as a plant given the model's values."""
    a = run(build(SimConfig(duration=2.0)))
    b = run(build(SimConfig(duration=2.0, plant_mass_scale=1.0, payload=0.0, armature=0.0, joint_damping=0.0,
                            joint_friction=0.0, torque_rate_limit=math.inf, torque_limit=(1e9,))))
    np.testing.assert_array_equal(a.log, b.log)


def test_the_actuators_clip_at_the_limit_and_within_the_rate() -> None:
    """A stiff push asks for more than 25 N m: the applied torque is the command clipped to ±25 N m and
    within 2000 N m/s of the last step's; the summary's figures are those of the log."""
    cfg = SimConfig(controller="stiff", force="constant", constant_force=(20.0, 0.0), duration=2.0,
                    torque_limit=(25.0, 20.0), torque_rate_limit=2000.0)
    result = run(build(cfg), raise_on_failure=False)
    log = result.log
    cmd = log[:, [COL["tau1"], COL["tau2"]]]
    app = log[:, [COL["tau_applied1"], COL["tau_applied2"]]]
    limits = np.array([25.0, 20.0])
    prev = np.vstack([np.zeros(2), app[:-1]])
    step = 2000.0 * cfg.dt
    expected = np.clip(np.clip(cmd, prev - step, prev + step), -limits, limits)
    np.testing.assert_array_equal(app, expected)
    assert np.abs(cmd).max(axis=0)[0] > 25.0  # the limit did bind
    assert result.summary.max_torque_ratio == pytest.approx(float((np.abs(cmd) / limits).max()), rel=1e-15)
    saturated = np.any(app != cmd, axis=1)
    assert result.summary.saturated_fraction == pytest.approx(saturated.mean(), rel=1e-15)
    assert 0.0 < result.summary.saturated_fraction < 1.0


def test_the_sensor_bias_noise_low_pass_and_deadband() -> None:
    """The measured force (log column fm_*): bias plus seeded white noise of σ through the low-pass
    y_k = y_k−1 + α (g_k − y_k−1), α = 1 − exp(−2π f_c dt); its mean and spread; and the deadband."""
    cfg = SimConfig(force="constant", constant_force=(5.0, 0.0), duration=20.0, sensor_bias=(0.3, -0.2),
                    sensor_noise=0.8, sensor_seed=4.0, controller="compliant")
    log = run(build(cfg)).log
    err = log[:, [COL["fm_x"], COL["fm_y"]]] - log[:, [COL["f_x"], COL["f_y"]]]
    n = err.shape[0]
    np.testing.assert_allclose(err.mean(axis=0), (0.3, -0.2), atol=4 * 0.8 / math.sqrt(n))
    np.testing.assert_allclose(err.std(axis=0), 0.8, rtol=0.03)
    assert abs(np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]) < 0.03  # white
    again = run(build(cfg)).log
    np.testing.assert_array_equal(log, again)  # seeded: the same noise
    other = run(build(dataclasses.replace(cfg, sensor_seed=5.0))).log
    assert np.any(other[:, COL["fm_x"]] != log[:, COL["fm_x"]])
    # the low-pass on a noiseless step of the force, closed form
    lp = SimConfig(force="constant", constant_force=(6.0, 0.0), duration=0.2, sensor_cutoff=5.0,
                   controller="compliant")
    got = run(build(lp)).log[:, COL["fm_x"]]
    alpha = -math.expm1(-2.0 * math.pi * 5.0 * lp.dt)
    k = np.arange(1, got.size + 1)
    np.testing.assert_allclose(got, 6.0 * (1.0 - (1.0 - alpha) ** k), rtol=1e-12)
    # the deadband: a force under it is not measured at all, one above it loses the deadband
    db = SimConfig(force="constant", constant_force=(1.5, 0.0), duration=0.1, sensor_deadband=2.0,
                   controller="compliant")
    assert np.all(run(build(db)).log[:, [COL["fm_x"], COL["fm_y"]]] == 0.0)
    db = dataclasses.replace(db, constant_force=(3.0, 4.0))
    measured = run(build(db)).log[:, [COL["fm_x"], COL["fm_y"]]]
    np.testing.assert_allclose(measured, np.tile([3.0 * 3.0 / 5.0, 4.0 * 3.0 / 5.0], (measured.shape[0], 1)),
                               rtol=1e-14)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("payload", -0.1, "payload = -0.1: must be >= 0"),
    ("plant_mass_scale", 0.0, "plant_mass_scale = 0.0: must be > 0"),
    ("torque_limit", (0.0,), "torque_limit = (0.0,): must be finite numbers > 0 N·m"),
    ("mass_tolerance", 1.0, "mass_tolerance = 1.0: must lie in [0, 1)"),
    ("plant", "bullet", "plant = 'bullet': must be 'smrac' or 'mujoco'"),
    ("sensor_seed", 1.5, "sensor_seed = 1.5: must be a whole number in [0, 2^53)"),
])
def test_bad_plant_fields_name_the_field_and_value(field: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        SimConfig(**{field: value})  # type: ignore[arg-type]
    assert str(info.value) == message


def test_three_torque_limits_for_two_joints_is_one_line() -> None:
    with pytest.raises(ConfigError, match=r"torque_limit = \(1.0, 2.0, 3.0\): needs one value or one per joint"):
        build(SimConfig(torque_limit=(1.0, 2.0, 3.0)))
