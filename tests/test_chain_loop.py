"""The closed loop on any serial arm, against independent oracles.

- pinocchio gives M, h, J and J̇q̇ and the forward dynamics (ABA) of the same URDF: at seeded random
  states the operational-space torque (smrac.controller.chain_torque) must make the task
  accelerate as commanded, J q̈ + J̇ q̇ = a, and move the null space as the posture task asks,
  N q̈ = N q̈₀ (docs/decisions.md, "Redundant and spatial arms").
- For a square J the law is the two-link's (smrac.controller.control_torque), and the two-link arm run
  as a chain follows the closed-form run.
- A run's log: the logged end-effector is pinocchio's forward kinematics of the logged q, and an arm
  at rest holds itself with pinocchio's gravity torques.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac.chain_setup import chain_setup
from smrac.config import SimConfig
from smrac.controller import chain_gains, chain_torque, control_torque
from smrac.errors import ConfigError
from smrac.robot import load_chain, resolve_arm
from smrac.robot.chain import Chain
from smrac.robot.dynamics import chain_terms
from smrac.sim import run
from smrac.system import System, build
from smrac.urdf import DEFAULT_URDF

pin = pytest.importorskip("pinocchio")

Arr = NDArray[np.float64]
DATA = pathlib.Path(__file__).resolve().parent / "data"
THREE_LINK = resolve_arm("three_link")
_SEED = 20261217


def _as_chain(config: SimConfig, chain: Chain) -> System:
    """``config``'s build with ``chain`` set up as a chain (the two-link's URDF, beside its closed forms)."""
    return build(config, setup=chain_setup(config, chain))


def _pin_model(urdf: pathlib.Path, ee: str, gravity: Arr, joints: tuple[str, ...] | None = None
               ) -> tuple[object, object, int]:
    """pinocchio's model of ``urdf``, every joint off the chain (the Panda's fingers) locked at 0."""
    model = pin.buildModelFromUrdf(str(urdf))
    if joints is not None:
        off = [model.getJointId(name) for name in model.names[1:] if name not in joints]
        if off:
            model = pin.buildReducedModel(model, off, pin.neutral(model))
    model.gravity.linear = gravity
    return model, model.createData(), model.getFrameId(ee)


def _pin_terms(model: object, data: object, frame: int, q: Arr, qd: Arr
               ) -> tuple[Arr, Arr, Arr, Arr, Arr]:
    """(p, M, h, J (6, n), J̇q̇ (6,)) from pinocchio, in the base frame, at the frame's origin."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nle(model, data, q, qd)
    pin.forwardKinematics(model, data, q, qd, np.zeros_like(q))
    pin.updateFramePlacements(model, data)
    J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    acc = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    return data.oMf[frame].translation.copy(), M, h, J, np.r_[acc.linear, acc.angular]


def _need_panda() -> None:
    try:
        resolve_arm("panda")
    except ConfigError as exc:  # the robots extra is not installed
        pytest.skip(str(exc))


@pytest.mark.parametrize("orient", [False, True])
def test_the_torque_realises_the_task_and_the_posture_in_pinocchio(orient: bool) -> None:
    """Planar three-link (redundant by one) and the Panda (7 joints, position and orientation)."""
    if orient:
        _need_panda()
        source, config = resolve_arm("panda"), SimConfig(arm="panda", x_d=(0.45, 0.0, 0.45), limit=0.15)
    else:
        source, config = THREE_LINK, SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4)
    system = build(config)
    m, chain = system.model, system.arm.chain
    assert chain is not None and m.orient_on is orient
    na = m.n_axes
    gravity = system.arm.arrays[2]  # type: ignore[index]
    model, data, frame = _pin_model(source.urdf, source.ee_frame, gravity, chain.joint_names)
    rng = np.random.default_rng(_SEED)
    assert system.arm.q0 is not None
    for _ in range(10):
        q = system.arm.q0 + rng.uniform(-0.3, 0.3, chain.n)
        qd = rng.uniform(-1.0, 1.0, chain.n)
        xr = rng.uniform(-1.0, 1.0, (3, 3))
        fm = np.r_[rng.uniform(-10.0, 10.0, na), np.zeros(3 - na)]
        p, R, J = np.empty(3), np.empty((3, 3)), np.empty((6, chain.n))
        jdqd, M, h = np.empty(6), np.empty((chain.n, chain.n)), np.empty(chain.n)
        chain_terms(chain.arrays, q, qd, gravity, p, R, J, jdqd, M, h)
        tau = chain_torque(chain_gains(m), q, qd, p, R, J, jdqd, M, h, xr, fm)
        # pinocchio's own terms and forward dynamics, under the true force (= the measured one here)
        pp, Mp, _, Jp, jdqdp = _pin_terms(model, data, frame, q, qd)
        rows = [*range(na), *([3, 4, 5] if orient else [])]
        Jt = Jp[rows]
        qdd = pin.aba(model, data, q, qd, tau + Jp[:3].T @ fm)
        a = xr[:na, 2] + m.kd * (xr[:na, 1] - (Jp[:na] @ qd)) + m.kp * (xr[:na, 0] - pp[:na])
        task = Jt @ qdd + jdqdp[rows]
        np.testing.assert_allclose(task[:na], a, rtol=1e-9, atol=1e-9 * np.abs(a).max())
        if orient:  # the orientation task: its own PD on the quaternion error, toward R_d
            from smrac.controller import orientation_error

            e = np.array(orientation_error(R, m.orient_target))
            w = Jp[3:] @ qd
            np.testing.assert_allclose(task[na:], m.orient_kp * e - m.orient_kd * w, rtol=1e-9, atol=1e-8)
        # the null space moves as the posture task asks: N q̈ = N q̈₀, N = I − J̄ J, J̄ = M⁻¹Jᵀ(J M⁻¹ Jᵀ)⁻¹
        qdd0 = m.posture_kp * (np.array(m.posture[:m.n_joints]) - q) - m.posture_kd * qd
        Minv_Jt = np.linalg.solve(Mp, Jt.T)
        N = np.eye(chain.n) - Minv_Jt @ np.linalg.solve(Jt @ Minv_Jt, Jt)
        np.testing.assert_allclose(N @ qdd, N @ qdd0, rtol=1e-8, atol=1e-8 * np.abs(qdd).max())
        assert np.abs(N @ qdd0).max() > 1e-3  # the test means something: the posture does pull


def test_for_a_square_jacobian_the_law_is_the_two_links() -> None:
    closed = build(SimConfig())
    chain = load_chain(DEFAULT_URDF)
    as_chain = _as_chain(SimConfig(), chain)
    m = as_chain.model
    rng = np.random.default_rng(_SEED)
    for _ in range(20):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.3, 2.8)])
        qd, xr, f = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, (3, 3)), rng.uniform(-10, 10, 2)
        p, R, J = np.empty(3), np.empty((3, 3)), np.empty((6, 2))
        jdqd, M, h = np.empty(6), np.empty((2, 2)), np.empty(2)
        chain_terms(chain.arrays, q, qd, as_chain.arm.arrays[2], p, R, J, jdqd, M, h)  # type: ignore[index]
        ours = chain_torque(chain_gains(m), q, qd, p, R, J, jdqd, M, h, xr, np.r_[f, 0.0])
        expected = control_torque(closed.model, q[0], q[1], qd[0], qd[1], xr[0, 0], xr[1, 0], xr[0, 1],
                                  xr[1, 1], xr[0, 2], xr[1, 2], f[0], f[1])
        np.testing.assert_allclose(ours, expected, rtol=1e-10, atol=1e-9)


def test_the_two_link_arm_as_a_chain_follows_the_closed_form_run() -> None:
    config = SimConfig(duration=3.0)
    closed = run(build(config))
    chained = run(_as_chain(config, load_chain(DEFAULT_URDF)))
    assert closed.summary.status == chained.summary.status == "ok"
    for name in ("ee_x", "ee_y", "q1", "q2", "tau1", "tau2", "xr_x", "xr_y", "d1_x", "kx1_y"):
        a, b = closed.column(name), chained.column(name)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-8 * max(1.0, float(np.abs(a).max())), err_msg=name)


def test_a_run_logs_pinocchios_kinematics_and_an_arm_at_rest_holds_its_weight() -> None:
    """The vertical plane: gravity along −y loads every joint of the planar three-link arm."""
    config = SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, plane="vertical", force="off", duration=0.5)
    result = run(build(config))
    assert result.summary.status == "ok"
    model, data, frame = _pin_model(THREE_LINK.urdf, THREE_LINK.ee_frame, np.array([0.0, -9.81, 0.0]))
    lay = result.system.layout
    q = result.log[:, lay.columns("q")]
    tau = result.log[:, lay.columns("tau")]
    for k in range(0, q.shape[0], 50):
        pin.framesForwardKinematics(model, data, q[k])
        np.testing.assert_allclose(result.log[k, lay.columns("ee")], data.oMf[frame].translation[:2],
                                   rtol=0, atol=1e-12)
        gravity = pin.computeGeneralizedGravity(model, data, q[k])
        assert np.abs(gravity).max() > 1.0  # a real load
        np.testing.assert_allclose(tau[k], gravity, rtol=1e-7, atol=1e-7)
    assert np.abs(q - q[0]).max() < 1e-9  # at rest: it holds x_d


def test_the_null_space_moves_while_the_hand_drags() -> None:
    """Redundancy made visible: dragging the three-link arm's end-effector, the posture task keeps
    pulling the joints toward q₀ inside the null space, and the end-effector still follows x_r."""
    config = SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, force="off", duration=2.0)
    system = build(config)
    n = system.n_steps
    t = np.arange(n) * config.dt
    hands = np.column_stack([0.0 + 0.2 * np.sin(t), 0.9 + 0.1 * np.sin(2 * t)])
    result = run(system, hands=hands)
    lay = system.layout
    assert result.summary.status == "ok"
    q = result.log[:, lay.columns("q")]
    assert np.abs(q - q[0]).max() > 0.05  # the joints move
    assert result.summary.max_tracking_error < 5e-3


def test_arm_errors_are_one_line() -> None:
    _need_panda()
    with pytest.raises(ConfigError, match=r"^x_d = \(0\.0, 0\.3\): needs 3 numbers for a spatial arm"):
        build(dataclasses.replace(SimConfig(arm="panda"), x_d=(0.0, 0.3)))
    with pytest.raises(ConfigError, match=r"^controller = 'certified': has no certified partition here: "
                                          r"F_max/K2 = 1 m > L = 0\.4 m"):
        build(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, controller="certified"))
    with pytest.raises(ConfigError, match=r"^sensor_bias = \(0\.1, 0\.0, 0\.0\): needs 2 numbers for "):
        build(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, sensor_bias=(0.1, 0.0, 0.0)))
    with pytest.raises(ConfigError, match=r"^arm = 'scara': is not a known arm \(known: two_link, three_link, "):
        build(SimConfig(arm="scara"))
    with pytest.raises(ConfigError, match=r"^limit = 1\.5: puts .* of the safety box out of the arm's reach"):
        build(SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=1.5))
    with pytest.raises(ConfigError, match=r"^arm = 'three_link': names an arm, and urdf"):
        SimConfig(arm="three_link", urdf=str(DEFAULT_URDF))


def test_the_smallest_eigenvalue_is_numpys() -> None:
    from smrac.robot.dynamics import smallest_eigenvalue

    rng = np.random.default_rng(_SEED)
    for k in (1, 2, 3, 6):
        for _ in range(20):
            A = rng.normal(size=(k, k))
            A = A @ A.T * rng.uniform(1e-3, 1e3) + rng.normal() * np.eye(k)
            expected = float(np.linalg.eigvalsh(A)[0])
            assert abs(smallest_eigenvalue(A) - expected) <= 1e-12 * max(1.0, float(np.abs(A).max()))


def test_the_worst_force_space_on_the_sphere_keeps_every_force_within_f_max() -> None:
    import math

    from smrac.worst import COMPASS_3D, PiecewiseConstant

    space = PiecewiseConstant(6, 2.0, 20.0, axes=3)
    assert space.dimension == 24
    lo, hi = np.array(space.bounds).T
    rng = np.random.default_rng(_SEED)
    for _ in range(200):
        t, f = space.table(rng.uniform(lo, hi))
        assert f.shape == (t.shape[0], 3) and np.all(f[-1] == 0.0)
        assert all(math.hypot(math.hypot(x, y), z) <= 20.0 for x, y, z in f)
        assert np.all(np.hypot(np.hypot(f[:, 0], f[:, 1]), f[:, 2]) <= 20.0)
    azimuth, elevation = COMPASS_3D[-2]
    _, up = space.table(space.constant(azimuth, elevation))
    np.testing.assert_allclose(up[0], (0.0, 0.0, 20.0), atol=1e-12)


def test_a_force_file_with_f_z_pushes_a_spatial_arm_along_z(tmp_path: pathlib.Path) -> None:
    _need_panda()
    from smrac.csv_log import read_force_csv

    path = tmp_path / "up.csv"
    path.write_text("t,f_x,f_y,f_z\n0,0,0,15\n1,0,0,0\n", encoding="ascii")
    table = read_force_csv(path)
    assert table.f.shape == (2, 3)
    config = SimConfig(arm="panda", x_d=(0.45, 0.0, 0.45), limit=0.15, force="table", force_table=table,
                       duration=0.6)
    result = run(build(config))
    assert result.summary.status == "ok"
    np.testing.assert_array_equal(result.column("f_z")[:10], 15.0)
    assert result.column("ee_z")[-1] - 0.45 > 0.01  # it rose
    # the z axis's admittance alone moved: x_r stayed at x_d on x and y, bit for bit
    assert np.all(result.column("xr_x") == 0.45) and np.all(result.column("xr_y") == 0.0)


def test_smrac_run_on_a_named_arm_writes_its_csv_and_figures(tmp_path: pathlib.Path) -> None:
    from smrac import cli

    out, figures = tmp_path / "run.csv", tmp_path / "figures"
    assert cli.main(["run", "--arm", "three_link", "--duration", "0.2", "--out", str(out),
                     "--figures", str(figures)]) == 0
    header = out.read_text(encoding="ascii").splitlines()[0].split(",")
    assert header[header.index("q1"):header.index("q1") + 6] == ["q1", "q2", "q3", "tau1", "tau2", "tau3"]
    assert header[-3:] == ["tau_applied1", "tau_applied2", "tau_applied3"] and "ee_z" not in header
    assert sorted(p.name for p in figures.iterdir()) == ["admittance.png", "gains.png", "path.png", "torques.png"]


def test_smrac_certify_on_a_chain_where_the_partition_fails_guarantees_nothing(
        capsys: pytest.CaptureFixture[str]) -> None:
    """At the catalogued box (L = 0.25 m) F_max = 20 N pushes the stiff model past L: nothing holds, and the
    chain's certificate is not searched for a smaller box (tests/test_chain_tracking.py has where it holds)."""
    from smrac import cli

    cli.main(["certify", "--arm", "three_link"])
    out = capsys.readouterr().out
    assert "does NOT hold" in out and "F_max/K2 = 1 m > L = 0.25 m" in out
    assert "guaranteed:" not in out


def test_a_box_point_the_continuation_misses_is_told_apart_from_one_out_of_reach(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The box's check walks rays from x_d on the initial configuration's branch. Where the walk fails, a point
    that IK reaches from other configurations is "off the initial configuration's branch" (a newcomer's
    reachable point had been called out of reach); one it reaches from none is out of reach. The walk is made
    to miss here (its first try at (0, 0.7), which the three-link's walk never misses); the rest is real IK."""
    from smrac import workspace
    from smrac.robot import load_chain
    from smrac.robot.catalog import resolve_arm

    source = resolve_arm("three_link")
    chain = load_chain(source.urdf, source.ee_frame)
    x_d = np.array([0.0, 0.9])
    q0 = workspace.inverse_kinematics(chain, x_d, np.array([0.3, 0.6, 0.3]))
    assert q0 is not None
    real = workspace.inverse_kinematics
    tried: list[bool] = []

    def first_try_misses(chain: Any, target: np.ndarray, seed: np.ndarray, R: Any = None) -> Any:
        if np.allclose(target, (0.0, 0.7)) and not tried:
            tried.append(True)
            return None
        return real(chain, target, seed, R)

    monkeypatch.setattr(workspace, "inverse_kinematics", first_try_misses)
    with pytest.raises(ConfigError, match=r"^limit = 0\.2: puts \(0, 0\.7\) m of the safety box off the initial "
                                          r"configuration's branch: the arm reaches it, but not by continuation"):
        workspace.check_box(chain, q0, x_d, 0.2)
    assert tried == [True]
    with pytest.raises(ConfigError, match=r"^limit = 2\.0: puts \(-2, -1\.1\) m of the safety box out of the "
                                          r"arm's reach \(sampled\)$"):
        workspace.check_box(chain, q0, x_d, 2.0)
