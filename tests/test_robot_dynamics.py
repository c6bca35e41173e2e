"""smrac.robot.dynamics against independent oracles: pinocchio and MuJoCo on the same URDF, and the
two-link arm's closed forms (smrac.arm), over seeded random states.

Each arm is read by smrac.robot.chain and, independently, by pinocchio's and MuJoCo's own URDF parsers;
a branch off the base→ee path (the Panda's fingers) is locked at zero in both oracles, as the chain
takes it (pinocchio: buildReducedModel; MuJoCo: the branch's joints deleted, so its bodies are welded).
"""

from __future__ import annotations

import ast
import dataclasses
import pathlib
from collections.abc import Callable
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac import arm as two_link
from smrac.robot import (
    Chain,
    bias,
    chain_terms,
    forward_dynamics,
    forward_kinematics,
    jacobian,
    jacobian_dot_qd,
    load_chain,
    mass_matrix,
    resolve_arm,
)
from smrac.robot.catalog import ARMS as CATALOGUED
from smrac.robot.dynamics import ABA_COLUMNS, chain_aba
from smrac.robot.two_link import load_arm

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

Arr = NDArray[np.float64]
DATA = pathlib.Path(__file__).resolve().parent / "data"

#: Relative agreement with the oracles, scaled by the oracle's norm. Float rounding in sweeps of at most
#: 7 joints: the worst seen over these states is 4e-15 (the twisted chain against pinocchio); 1e-9 leaves
#: room for other machines' libm and MuJoCo's diagonalised inertias, and still catches any wrong term.
_TOLERANCE = 1e-9
#: Central differences with step 1e-6 are exact to O(h²) ~ 1e-12 plus rounding ~ 1e-10.
_FD_TOLERANCE = 1e-6
_STATES = 12


def _close(actual: Arr, expected: Arr, tol: float = _TOLERANCE) -> None:
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape
    assert np.all(np.isfinite(actual)) and np.all(np.isfinite(expected))
    scale = max(float(np.linalg.norm(expected)), 1e-12)
    assert float(np.linalg.norm(actual - expected)) <= tol * scale, (actual, expected)


# --- the arms and their oracles -----------------------------------------------------------------------


def _panda() -> tuple[pathlib.Path, str]:
    try:
        source = resolve_arm("panda")
    except Exception as exc:  # ConfigError without example-robot-data
        pytest.skip(f"the Panda needs example-robot-data (in the test extra): {exc}")
    return source.urdf, source.ee_frame


def _catalogued(name: str) -> Callable[[], tuple[pathlib.Path, str]]:
    def source() -> tuple[pathlib.Path, str]:
        found = resolve_arm(name)
        return pathlib.Path(found.urdf), found.ee_frame
    return source


#: Every arm of the catalog (a new one is checked against the oracles with no change here), and a twisted
#: chain whose joint axes and origins are rotated every way.
ARMS: dict[str, Callable[[], tuple[pathlib.Path, str]]] = {
    **{name: _panda if name == "panda" else _catalogued(name) for name in CATALOGUED},
    "twisted": lambda: (DATA / "twisted_chain.urdf", "tool"),
}


@dataclasses.dataclass
class Oracles:
    chain: Chain
    pin_model: Any
    pin_data: Any
    frame: int
    mj_model: Any
    mj_data: Any
    ee_body: int
    dofs: list[int]  # MuJoCo's dof of each chain joint


def _pinocchio(chain: Chain) -> tuple[Any, Any, int]:
    model = pin.buildModelFromUrdf(str(chain.path))
    others = [i for i in range(1, model.njoints) if model.names[i] not in chain.joint_names]
    if others:
        model = pin.buildReducedModel(model, others, pin.neutral(model))
    assert list(model.names)[1:] == list(chain.joint_names)
    return model, model.createData(), model.getFrameId(chain.ee_frame)


def _mujoco(chain: Chain) -> tuple[Any, Any, int, list[int]]:
    root = ElementTree.parse(chain.path).getroot()
    for link in root.findall("link"):
        for e in link.findall("visual") + link.findall("collision"):
            link.remove(e)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", discardvisual="true", fusestatic="false")
    spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
    for joint in list(spec.joints):
        if joint.name not in chain.joint_names:
            spec.delete(joint)  # an off-path branch: welded at its zero, as the chain takes it
            continue
        joint.damping = np.zeros(3)
        joint.armature = 0.0
        joint.frictionloss = 0.0
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    for equality in list(spec.equalities):  # the Panda's finger mimic
        spec.delete(equality)
    model = spec.compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in chain.joint_names]
    assert model.nv == chain.n
    return model, mujoco.MjData(model), mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, chain.ee_frame), [
        int(model.jnt_dofadr[i]) for i in ids]


@pytest.fixture(scope="module", params=list(ARMS))
def oracles(request: pytest.FixtureRequest) -> Oracles:
    path, ee = ARMS[request.param]()
    chain = load_chain(path, ee)
    pin_model, pin_data, frame = _pinocchio(chain)
    mj_model, mj_data, ee_body, dofs = _mujoco(chain)
    return Oracles(chain, pin_model, pin_data, frame, mj_model, mj_data, ee_body, dofs)


def _states(chain: Chain, seed: int) -> list[tuple[Arr, Arr, Arr, Arr, Arr]]:
    """(q, q̇, τ, f_ee, g): angles over ±π, prismatic over ±0.3 m, g of 9.81 m/s² in any direction."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(_STATES):
        q = np.where(chain.jtype == 0, rng.uniform(-np.pi, np.pi, chain.n), rng.uniform(-0.3, 0.3, chain.n))
        g = rng.normal(size=3)
        out.append((q, rng.normal(0.0, 1.5, chain.n), rng.normal(0.0, 10.0, chain.n), rng.normal(0.0, 20.0, 3),
                    9.81 * g / np.linalg.norm(g)))
    return out


def _pin_q(model: Any, q: Arr) -> Arr:
    """Pinocchio's configuration of q: a continuous joint is (cos q, sin q)."""
    parts = []
    for i in range(1, model.njoints):
        angle = q[model.joints[i].idx_v]
        parts.append([np.cos(angle), np.sin(angle)] if model.joints[i].nq == 2 else [angle])
    return np.concatenate(parts)


def _pin_terms(o: Oracles, q: Arr, qd: Arr, g: Arr) -> dict[str, Arr]:
    model, data, frame = o.pin_model, o.pin_data, o.frame
    model.gravity = pin.Motion(np.asarray(g, dtype=float), np.zeros(3))
    qp = _pin_q(model, q)
    pin.forwardKinematics(model, data, qp, qd, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    placement = data.oMf[frame]
    a = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    J = pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED)
    M = pin.crba(model, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, qp, qd)
    return {"p": placement.translation.copy(), "R": placement.rotation.copy(), "J": J.copy(),
            "jdqd": np.concatenate([a.linear, a.angular]), "M": M.copy(), "h": h.copy()}


def _mj_terms(o: Oracles, q: Arr, qd: Arr, g: Arr) -> dict[str, Arr]:
    model, data, body = o.mj_model, o.mj_data, o.ee_body
    model.opt.gravity[:] = g
    data.qpos[o.dofs], data.qvel[o.dofs], data.qacc[:] = q, qd, 0.0
    data.qfrc_applied[:] = 0.0
    mujoco.mj_forward(model, data)
    point = data.xpos[body].copy()
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, jacr, point, body)
    dp, dr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacDot(model, data, dp, dr, point, body)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    v = data.qvel.copy()
    ix = np.ix_(o.dofs, o.dofs)
    return {"p": point, "R": data.xmat[body].reshape(3, 3).copy(),
            "J": np.vstack([jacp, jacr])[:, o.dofs], "jdqd": np.concatenate([dp @ v, dr @ v]),
            "M": M[ix], "h": data.qfrc_bias[o.dofs].copy()}


def _ours(chain: Chain, q: Arr, qd: Arr, g: Arr) -> dict[str, Arr]:
    n = chain.n
    out = {"p": np.empty(3), "R": np.empty((3, 3)), "J": np.empty((6, n)), "jdqd": np.empty(6),
           "M": np.empty((n, n)), "h": np.empty(n)}
    chain_terms(chain.arrays, q, qd, g, out["p"], out["R"], out["J"], out["jdqd"], out["M"], out["h"])
    return out


# --- the oracles' verdicts ----------------------------------------------------------------------------


@pytest.mark.parametrize("term", ["p", "R", "J", "jdqd", "M", "h"])
def test_chain_terms_match_pinocchio(oracles: Oracles, term: str) -> None:
    for q, qd, _, _, g in _states(oracles.chain, seed=1):
        _close(_ours(oracles.chain, q, qd, g)[term], _pin_terms(oracles, q, qd, g)[term])


@pytest.mark.parametrize("term", ["p", "R", "J", "jdqd", "M", "h"])
def test_chain_terms_match_mujoco(oracles: Oracles, term: str) -> None:
    for q, qd, _, _, g in _states(oracles.chain, seed=2):
        _close(_ours(oracles.chain, q, qd, g)[term], _mj_terms(oracles, q, qd, g)[term])


def test_forward_dynamics_matches_pinocchio_aba(oracles: Oracles) -> None:
    model, data = oracles.pin_model, oracles.pin_data
    for q, qd, tau, f, g in _states(oracles.chain, seed=3):
        model.gravity = pin.Motion(g, np.zeros(3))
        qp = _pin_q(model, q)
        J = pin.computeFrameJacobian(model, data, qp, oracles.frame, pin.LOCAL_WORLD_ALIGNED)
        expected = pin.aba(model, data, qp, qd, tau + J[:3].T @ f)
        _close(forward_dynamics(oracles.chain, q, qd, tau, g, f), expected)


@pytest.mark.parametrize("armature", [0.0, 0.25])
def test_articulated_body_algorithm_matches_pinocchio_aba(oracles: Oracles, armature: float) -> None:
    """chain_aba against pinocchio's own ABA, with a rotor inertia on every joint (its model.armature)."""
    model, data, chain = oracles.pin_model, oracles.pin_data, oracles.chain
    model.armature = np.full(model.nv, armature)
    try:
        for q, qd, tau, f, g in _states(chain, seed=9):
            model.gravity = pin.Motion(g, np.zeros(3))
            qp = _pin_q(model, q)
            J = pin.computeFrameJacobian(model, data, qp, oracles.frame, pin.LOCAL_WORLD_ALIGNED)
            expected = pin.aba(model, data, qp, qd, tau + J[:3].T @ f)
            qdd = np.empty(chain.n)
            chain_aba(chain.arrays, q, qd, tau, g, f, armature, qdd)
            _close(qdd, expected)
    finally:
        model.armature = np.zeros(model.nv)


def test_the_chains_own_rotor_inertia_matches_pinocchios_armature(oracles: Oracles) -> None:
    """A chain's rotor inertias (``Chain.rotor``, one per joint, here all different) are pinocchio's
    model.armature: on M (crba), and on the ABA's q̈ with a plant's unknown armature added on top."""
    model, data, base = oracles.pin_model, oracles.pin_data, oracles.chain
    rotor = np.linspace(0.05, 0.3, base.n)
    chain = dataclasses.replace(base, rotor=rotor)
    try:
        for q, qd, tau, f, g in _states(chain, seed=11):
            qp = _pin_q(model, q)
            model.armature = rotor.copy()
            M = pin.crba(model, data, qp)  # its upper triangle
            _close(_ours(chain, q, qd, g)["M"], np.triu(M) + np.triu(M, 1).T)
            model.armature = rotor + 0.125
            model.gravity = pin.Motion(g, np.zeros(3))
            J = pin.computeFrameJacobian(model, data, qp, oracles.frame, pin.LOCAL_WORLD_ALIGNED)
            qdd = np.empty(chain.n)
            chain_aba(chain.arrays, q, qd, tau, g, f, 0.125, qdd)
            _close(qdd, pin.aba(model, data, qp, qd, tau + J[:3].T @ f))
    finally:
        model.armature = np.zeros(model.nv)


def test_articulated_body_algorithm_is_the_mass_matrix_solve_on_the_plants_arrays(oracles: Oracles) -> None:
    """On a plant's arrays (masses scaled, a payload lumped into the last body: smrac.arm_models.plant_chain), the
    ABA's q̈ solves (M + I_a) q̈ = τ + J_vᵀ f − h with M, h, J of chain_terms on the same arrays; and a
    caller's work array, larger than needed and dirty, changes nothing."""
    from smrac.arm_models import plant_chain
    from smrac.config import SimConfig

    chain = oracles.chain
    arrays = plant_chain(SimConfig(plant_mass_scale=1.3, payload=0.7), chain)
    assert not np.array_equal(arrays[4], chain.mass)  # the test means something: other masses
    for q, qd, tau, f, g in _states(chain, seed=10):
        n = chain.n
        p, R, J, jdqd = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6)
        M, h = np.empty((n, n)), np.empty(n)
        chain_terms(arrays, q, qd, g, p, R, J, jdqd, M, h)
        expected = np.linalg.solve(M + 0.1 * np.eye(n), tau + J[:3].T @ f - h)
        qdd, again = np.empty(n), np.empty(n)
        chain_aba(arrays, q, qd, tau, g, f, 0.1, qdd)
        chain_aba(arrays, q, qd, tau, g, f, 0.1, again, np.full((n, ABA_COLUMNS + 5), np.nan))
        _close(qdd, expected)
        assert np.array_equal(qdd, again)


def test_forward_dynamics_matches_mujoco(oracles: Oracles) -> None:
    model, data, body = oracles.mj_model, oracles.mj_data, oracles.ee_body
    for q, qd, tau, f, g in _states(oracles.chain, seed=4):
        model.opt.gravity[:] = g
        data.qpos[oracles.dofs], data.qvel[oracles.dofs] = q, qd
        mujoco.mj_forward(model, data)  # the positions and com quantities mj_applyFT reads
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[oracles.dofs] = tau
        mujoco.mj_applyFT(model, data, f, np.zeros(3), data.xpos[body].copy(), body, data.qfrc_applied)
        mujoco.mj_forward(model, data)
        _close(forward_dynamics(oracles.chain, q, qd, tau, g, f), data.qacc[oracles.dofs])


def test_wrappers_are_chain_terms(oracles: Oracles) -> None:
    chain = oracles.chain
    for q, qd, _, _, g in _states(chain, seed=5)[:3]:
        zero = np.zeros(chain.n)
        p, R = forward_kinematics(chain, q)
        assert np.array_equal(p, _ours(chain, q, qd, g)["p"]) and np.array_equal(R, _ours(chain, q, qd, g)["R"])
        assert np.array_equal(jacobian(chain, q), _ours(chain, q, zero, g)["J"])
        assert np.array_equal(jacobian_dot_qd(chain, q, qd), _ours(chain, q, qd, np.zeros(3))["jdqd"])
        assert np.array_equal(mass_matrix(chain, q), _ours(chain, q, zero, g)["M"])
        assert np.array_equal(bias(chain, q, qd, g), _ours(chain, q, qd, g)["h"])
        assert np.array_equal(forward_dynamics(chain, q, qd, zero, g), forward_dynamics(chain, q, qd, zero, g,
                                                                                        np.zeros(3)))


# --- properties that need no oracle -------------------------------------------------------------------


def test_jacobian_matches_finite_differences(oracles: Oracles) -> None:
    chain, step = oracles.chain, 1e-6
    for q, qd, _, _, _ in _states(chain, seed=6)[:4]:
        J = jacobian(chain, q)
        for j in range(chain.n):
            dq = np.zeros(chain.n)
            dq[j] = step
            (p1, R1), (p0, R0) = forward_kinematics(chain, q + dq), forward_kinematics(chain, q - dq)
            dR = (R1 - R0) / (2 * step) @ forward_kinematics(chain, q)[1].T  # [ω]×
            omega = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
            _close(J[:, j], np.concatenate([(p1 - p0) / (2 * step), omega]), _FD_TOLERANCE)
        # J̇q̇ = d/dt (J(q) q̇) along q(t) = q + t q̇, at fixed q̇
        dJ = (jacobian(chain, q + step * qd) - jacobian(chain, q - step * qd)) / (2 * step)
        _close(jacobian_dot_qd(chain, q, qd), dJ @ qd, _FD_TOLERANCE)


def test_mass_matrix_is_symmetric_positive_definite(oracles: Oracles) -> None:
    for q, _, _, _, _ in _states(oracles.chain, seed=7):
        M = mass_matrix(oracles.chain, q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


# --- the two-link arm's closed forms (smrac.arm) ---------------------------------------------------------


def test_two_link_matches_the_closed_forms() -> None:
    arm = load_arm()
    chain = load_chain(resolve_arm("two_link").urdf)
    g_paper = np.array([0.0, -two_link.GRAVITY, 0.0])  # smrac.arm: gravity along −y
    for q, qd, tau, f, _ in _states(chain, seed=8):
        f = np.array([f[0], f[1], 0.0])
        ours = _ours(chain, q, qd, g_paper)
        _close(ours["p"][:2], two_link.forward_kinematics(arm, q))
        _close(ours["J"][:2], two_link.jacobian(arm, q))
        _close(ours["jdqd"][:2], two_link.jacobian_dot(arm, q, qd) @ qd)
        _close(ours["M"], two_link.mass_matrix(arm, q))
        _close(ours["h"], two_link.coriolis_matrix(arm, q, qd) @ qd
               + two_link.gravity_vector(arm, q, two_link.GRAVITY))
        _close(forward_dynamics(chain, q, qd, tau, g_paper, f),
               two_link.forward_dynamics(arm, q, qd, tau, f[:2], two_link.GRAVITY))
        # planar: the ee stays in the plane and turns about z only
        assert ours["p"][2] == 0.0 and np.all(ours["J"][2] == 0.0) and np.all(ours["J"][3:5] == 0.0)


_PROBE = """
import numpy as np
from smrac.robot import load_chain, resolve_arm
from smrac._robot_probe import probe
p, R = np.empty(3), np.empty((3, 3))
probe(load_chain(resolve_arm("two_link").urdf).arrays, np.array([0.3, 0.5]), p, R)
print(repr(p.tolist()))
"""
_CALLER = """
from smrac._jit import kernel
from smrac.robot.dynamics import chain_fk


@kernel
def probe(c, q, p, R):
    chain_fk(c, q, p, R)
"""


def test_an_edited_robot_kernel_reaches_a_cached_caller(tmp_path: pathlib.Path) -> None:
    """A kernel in smrac/ that calls smrac/robot's (as smrac/step.py will) links them into its own cache,
    which numba keys on the caller's file alone; smrac._jit's stamp must cover smrac/robot to clear it.

    In a private copy of the package with such a caller: run it (compiling and caching it), move the
    ee 0.85 m further along the last link in dynamics.py, run again: p must move by 0.85 (cos, sin)(q1 + q2).
    """
    import os
    import shutil
    import subprocess
    import sys

    repo = pathlib.Path(__file__).resolve().parent.parent
    shutil.copytree(repo / "smrac", tmp_path / "smrac", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(repo / "urdf", tmp_path / "urdf")
    (tmp_path / "smrac" / "_robot_probe.py").write_text(_CALLER, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | {"PYTHONPATH": str(tmp_path)}

    def probe() -> Arr:
        out = subprocess.run([sys.executable, "-c", _PROBE], cwd=tmp_path, env=env, capture_output=True,
                             text=True, timeout=300, check=True)
        return np.array(ast.literal_eval(out.stdout.strip()))  # a list of three floats

    before = probe()
    dynamics = tmp_path / "smrac" / "robot" / "dynamics.py"
    source = dynamics.read_text(encoding="utf-8")
    line = "        p[k] = P[i, 9 + k] + P[i, 3 * k] * ee_p[0]"
    assert source.count(line) == 1
    edited = source.replace(line, "        p[k] = P[i, 9 + k] + P[i, 3 * k] * 2.0 * ee_p[0]")
    dynamics.write_text(edited, encoding="utf-8")
    after = probe()
    np.testing.assert_allclose(after - before, [0.85 * np.cos(0.8), 0.85 * np.sin(0.8), 0.0], rtol=0, atol=1e-12)


def test_the_fast_smallest_eigenvalue_is_numpys() -> None:
    """smallest_eigenvalue_pd (inverse iteration, certified, else Jacobi) against numpy's eigvalsh, on
    positive definite matrices over nine decades of eigenvalues, with the two smallest nearly equal (where
    the iteration converges slowly) and singular ones (where it must fall back)."""
    from smrac.robot.dynamics import smallest_eigenvalue_pd

    rng = np.random.default_rng(14)
    for k in (1, 2, 3, 6):
        L, x, y = np.empty((k, k)), np.empty(k), np.empty(k)
        for trial in range(60):
            Q, _ = np.linalg.qr(rng.normal(size=(k, k)))
            eigenvalues = np.sort(10.0 ** rng.uniform(-6.0, 3.0, k))
            if trial % 3 == 1 and k > 1:
                eigenvalues[1] = eigenvalues[0] * (1.0 + 10.0 ** rng.uniform(-12.0, -1.0))
            elif trial % 3 == 2:
                eigenvalues[0] = 0.0
            A = (Q * eigenvalues) @ Q.T
            A = (A + A.T) / 2.0
            expected = float(np.linalg.eigvalsh(A)[0])
            assert abs(smallest_eigenvalue_pd(A, L, x, y) - expected) <= 1e-12 * float(np.abs(A).max())
