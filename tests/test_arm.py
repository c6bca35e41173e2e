"""Two-link arm dynamics and kinematics (paper Sec. 5.1, eqs. `eq1`, `jac`, `cart`).

Oracles: pinocchio loading the same urdf/two_link.urdf, central finite
differences, and the joint-space equation of motion mapped to Cartesian space.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from smrac import arm as dyn
from smrac.robot.two_link import ArmGeometry
from smrac.urdf import DEFAULT_URDF
from tests.support.oracles import cartesian_dynamics

_TOL_PIN = 1e-9  # both sides are exact formulas in float64 (the URDF's 1e-12 kg m² inertias included)
_TOL_FD = 1e-7  # central differences with h = 1e-6: truncation ~h² = 1e-12, round-off ~eps/h = 1e-10
_TOL_EXACT = 1e-12  # the same algebra evaluated two ways: a few ulps of O(10) numbers
_H = 1e-6  # finite-difference step [rad] / [s]
_N_STATES = 50
_SEED = 20240611
_G = 9.81  # [m/s²] the paper's gravity in the vertical-plane option


def _states(n: int = _N_STATES, min_abs_sin_q2: float = 0.0) -> list[tuple[np.ndarray, ...]]:
    """Seeded random (q, q̇, q̈) with |sin q2| ≥ ``min_abs_sin_q2`` (distance from the singular set)."""
    rng = np.random.default_rng(_SEED)
    out: list[tuple[np.ndarray, ...]] = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 2)
        if abs(np.sin(q[1])) < min_abs_sin_q2:
            continue
        out.append((q, rng.normal(scale=2.0, size=2), rng.normal(scale=5.0, size=2)))
    return out


def _finite(*arrays: np.ndarray) -> None:
    for a in arrays:
        assert np.all(np.isfinite(a)), f"non-finite values in {a}"


@pytest.fixture(scope="module")
def pin_model() -> tuple[pin.Model, pin.Data, int]:
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    assert (model.nq, model.nv) == (2, 2)
    return model, model.createData(), model.getFrameId("ee_link")


def _pin_gravity(model: pin.Model, g: float) -> None:
    """Gravity g [m/s²] along −y of the base (vertical plane); g = 0 is the horizontal plane."""
    model.gravity.linear = np.array([0.0, -g, 0.0])


# --- properties -------------------------------------------------------------


def test_mass_matrix_is_symmetric_positive_definite(arm: ArmGeometry) -> None:
    for q, _, _ in _states():
        M = dyn.mass_matrix(arm, q)
        _finite(M)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_mdot_minus_2c_is_skew_symmetric(arm: ArmGeometry) -> None:
    """Property 1: Ṁ − 2C is skew, with Ṁ = d/dt M(q(t)) by central differences along q̇."""
    largest = 0.0
    for q, qd, _ in _states():
        M_dot = (dyn.mass_matrix(arm, q + _H * qd) - dyn.mass_matrix(arm, q - _H * qd)) / (2 * _H)
        N = M_dot - 2.0 * dyn.coriolis_matrix(arm, q, qd)
        _finite(N)
        assert np.abs(N + N.T).max() < _TOL_FD
        largest = max(largest, float(np.abs(N).max()))
    assert largest > 1.0  # the skew part is not trivially zero


def test_skew_test_rejects_the_paper_printed_coriolis_matrix(arm: ArmGeometry) -> None:
    """The skew check above can fail: the paper's printed form (with q̇2 restored) is not skew."""
    q, qd = np.array([0.3, 1.1]), np.array([0.7, -1.3])
    h = arm.m2 * arm.l1 * arm.l2 * np.sin(q[1])
    C_paper = np.array([[-2 * h * qd[1], -h * qd[1]], [h * qd[0], 0.0]])
    M_dot = (dyn.mass_matrix(arm, q + _H * qd) - dyn.mass_matrix(arm, q - _H * qd)) / (2 * _H)
    N = M_dot - 2.0 * C_paper
    assert np.abs(N + N.T).max() > 0.1


def test_paper_coriolis_matrix_gives_the_same_coriolis_torque() -> None:
    """The paper's C (entry (1,2) corrected to −h q̇2) and our Christoffel C give the same C q̇.

    h = m2 l1 l2 sin q2 with m2, l1, l2 read from the URDF by plain XML, not by smrac.
    """
    root = ET.parse(DEFAULT_URDF).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    l1 = float(joints["joint2"].find("origin").get("xyz").split()[0])  # type: ignore[union-attr]
    l2 = float(joints["ee_joint"].find("origin").get("xyz").split()[0])  # type: ignore[union-attr]
    link2 = next(link for link in root.iter("link") if link.get("name") == "link2")
    m2 = float(link2.find("inertial/mass").get("value"))  # type: ignore[union-attr]
    geometry = ArmGeometry(l1=l1, l2=l2, m1=1.0, m2=m2)
    for q, qd, _ in _states():
        h = m2 * l1 * l2 * np.sin(q[1])
        C_paper = np.array([[-2 * h * qd[1], -h * qd[1]], [h * qd[0], 0.0]])
        ours = dyn.coriolis_matrix(geometry, q, qd) @ qd
        _finite(ours)
        np.testing.assert_allclose(ours, C_paper @ qd, rtol=0, atol=_TOL_EXACT)


def test_jacobian_is_the_derivative_of_forward_kinematics(arm: ArmGeometry) -> None:
    for q, _, _ in _states():
        J_fd = np.column_stack([
            (dyn.forward_kinematics(arm, q + _H * e) - dyn.forward_kinematics(arm, q - _H * e)) / (2 * _H)
            for e in np.eye(2)
        ])
        J = dyn.jacobian(arm, q)
        _finite(J, J_fd)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=_TOL_FD)


def test_jacobian_dot_is_the_derivative_of_the_jacobian_along_qdot(arm: ArmGeometry) -> None:
    for q, qd, _ in _states():
        J_dot_fd = (dyn.jacobian(arm, q + _H * qd) - dyn.jacobian(arm, q - _H * qd)) / (2 * _H)
        J_dot = dyn.jacobian_dot(arm, q, qd)
        _finite(J_dot, J_dot_fd)
        np.testing.assert_allclose(J_dot, J_dot_fd, rtol=0, atol=_TOL_FD)


@pytest.mark.parametrize("g", [None, _G])
def test_cartesian_mass_matrix_is_positive_definite_away_from_singularities(
    arm: ArmGeometry, g: float | None
) -> None:
    for q, qd, _ in _states(min_abs_sin_q2=0.1):
        M_x, C_x, G_x = cartesian_dynamics(arm, q, qd, g)
        _finite(M_x, C_x, G_x)
        assert np.abs(M_x - M_x.T).max() < 1e-9 * np.abs(M_x).max()
        assert np.linalg.eigvalsh(0.5 * (M_x + M_x.T)).min() > 0.0


@pytest.mark.parametrize("g", [None, _G])
def test_cartesian_dynamics_reproduce_the_joint_space_torque(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int], g: float | None
) -> None:
    """Eq. `cart`: Jᵀ(M_x ẍ + C_x ẋ + G_x) = M q̈ + C q̇ + G, with ẋ = J q̇, ẍ = J q̈ + J̇ q̇.

    The right side is pinocchio's inverse dynamics (RNEA) of the same URDF.
    """
    model, data, _ = pin_model
    _pin_gravity(model, 0.0 if g is None else g)
    for q, qd, qdd in _states(min_abs_sin_q2=0.3):
        tau = pin.rnea(model, data, q, qd, qdd)
        J = dyn.jacobian(arm, q)
        xd = J @ qd
        xdd = J @ qdd + dyn.jacobian_dot(arm, q, qd) @ qd
        M_x, C_x, G_x = cartesian_dynamics(arm, q, qd, g)
        ours = J.T @ (M_x @ xdd + C_x @ xd + G_x)
        _finite(ours, tau)
        np.testing.assert_allclose(ours, tau, rtol=0, atol=1e-8 * max(1.0, np.abs(tau).max()))


def test_cartesian_dynamics_raise_at_a_singular_configuration(arm: ArmGeometry) -> None:
    with pytest.raises(np.linalg.LinAlgError):
        cartesian_dynamics(arm, np.array([0.4, 0.0]), np.zeros(2))


# --- pinocchio on the same URDF --------------------------------------------


def test_mass_matrix_matches_pinocchio(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int]
) -> None:
    model, data, _ = pin_model
    for q, _, _ in _states():
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T  # crba fills the upper triangle
        M = dyn.mass_matrix(arm, q)
        _finite(M, M_pin)
        np.testing.assert_allclose(M, M_pin, rtol=0, atol=_TOL_PIN)


def test_coriolis_matrix_matches_pinocchio(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int]
) -> None:
    model, data, _ = pin_model
    for q, qd, _ in _states():
        C_pin = pin.computeCoriolisMatrix(model, data, q, qd)
        C = dyn.coriolis_matrix(arm, q, qd)
        _finite(C, C_pin)
        np.testing.assert_allclose(C, C_pin, rtol=0, atol=_TOL_PIN)


@pytest.mark.parametrize(("plane_g", "g_arg"), [(0.0, None), (0.0, 0.0), (_G, _G)])
def test_gravity_vector_matches_pinocchio(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int], plane_g: float,
    g_arg: float | None,
) -> None:
    """G(q) = RNEA at zero velocity and acceleration; gravity −y (vertical) or none (horizontal)."""
    model, data, _ = pin_model
    _pin_gravity(model, plane_g)
    for q, _, _ in _states():
        G_pin = pin.rnea(model, data, q, np.zeros(2), np.zeros(2))
        G = dyn.gravity_vector(arm, q, g_arg)
        _finite(G, G_pin)
        np.testing.assert_allclose(G, G_pin, rtol=0, atol=_TOL_PIN)
    if plane_g > 0:
        assert np.abs(G_pin).max() > 1.0  # the vertical case is not vacuous


def test_kinematics_match_pinocchio(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int]
) -> None:
    """FK and the frame Jacobian of "ee_link" in LOCAL_WORLD_ALIGNED (its linear x, y rows)."""
    model, data, ee = pin_model
    for q, _, _ in _states():
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        x_pin = data.oMf[ee].translation
        J_pin = pin.computeFrameJacobian(model, data, q, ee, pin.LOCAL_WORLD_ALIGNED)
        x, J = dyn.forward_kinematics(arm, q), dyn.jacobian(arm, q)
        _finite(x, J, x_pin, J_pin)
        np.testing.assert_allclose(x, x_pin[:2], rtol=0, atol=_TOL_PIN)
        assert abs(x_pin[2]) < _TOL_PIN  # planar
        np.testing.assert_allclose(J, J_pin[:2], rtol=0, atol=_TOL_PIN)


@pytest.mark.parametrize("g", [None, _G])
def test_forward_dynamics_match_pinocchio_aba(
    arm: ArmGeometry, pin_model: tuple[pin.Model, pin.Data, int], g: float | None
) -> None:
    """Eq. `eq1`: q̈ = M⁻¹(τ + Jᵀ F_ext − C q̇ − G), against pinocchio's ABA with τ + Jᵀ F_ext."""
    model, data, _ = pin_model
    _pin_gravity(model, 0.0 if g is None else g)
    rng = np.random.default_rng(_SEED + 1)
    for q, qd, _ in _states():
        tau, f = rng.normal(scale=10.0, size=2), rng.normal(scale=10.0, size=2)
        qdd_pin = pin.aba(model, data, q, qd, tau + dyn.jacobian(arm, q).T @ f)
        qdd = dyn.forward_dynamics(arm, q, qd, tau, f, g)
        _finite(qdd, qdd_pin)
        np.testing.assert_allclose(qdd, qdd_pin, rtol=0, atol=_TOL_PIN * max(1.0, np.abs(qdd).max()))


# --- inverse kinematics -----------------------------------------------------


@pytest.mark.parametrize("elbow", [1.0, -1.0])
def test_inverse_kinematics_round_trips_and_picks_the_elbow(arm: ArmGeometry, elbow: float) -> None:
    rng = np.random.default_rng(_SEED + 2)
    for _ in range(_N_STATES):
        radius = rng.uniform(0.05, arm.reach - 0.05)
        angle = rng.uniform(-np.pi, np.pi)
        x = radius * np.array([np.cos(angle), np.sin(angle)])
        q = dyn.inverse_kinematics(arm, x, elbow)
        _finite(q)
        np.testing.assert_allclose(dyn.forward_kinematics(arm, q), x, rtol=0, atol=_TOL_EXACT)
        assert 0.0 < elbow * q[1] < np.pi


def test_inverse_kinematics_rejects_an_unreachable_point(arm: ArmGeometry) -> None:
    with pytest.raises(ValueError, match=r"^x = \(2\.0, 0\.0\) is out of the arm's reach$"):
        dyn.inverse_kinematics(arm, np.array([2.0, 0.0]))
