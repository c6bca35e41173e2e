"""Dynamics and kinematics of the planar two-link arm (paper Sec. 5.1, eqs. `eq1`, `jac`, `cart`).

Joint space: ``M(q) q̈ + C(q, q̇) q̇ + G(q) = τ + τ_ext`` with ``τ_ext = Jᵀ F_ext``.

Conventions:
    - ``q = (q1, q2)`` [rad]: q1 from the base x axis, q2 relative to link 1.
    - Point masses m1, m2 [kg] at the link ends, lengths l1, l2 [m].
    - ``g`` [m/s²] acts along −y of the base frame; ``g = 0`` is the paper's
      horizontal plane (the default).
    - ``C`` is the Christoffel form ``C = [[−h q̇2, −h (q̇1 + q̇2)], [h q̇1, 0]]``,
      ``h = m2 l1 l2 sin q2``. The paper prints ``[[−2h q̇2, −h], [h q̇1, 0]]``:
      its (1,2) entry misses ``q̇2`` (docs/decisions.md, "C(1,2) and the Christoffel form"), and even with that fixed,
      ``Ṁ − 2C`` is skew-symmetric only in the Christoffel form. Both give the same
      ``C q̇``, so the motion is the same.

The ``*_terms`` kernels take and return plain floats (tuples for matrices,
row-major) so that the compiled closed loop allocates nothing; the public
functions wrap them in numpy arrays for everyone else.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.robot.two_link import ArmGeometry

__all__ = [
    "GRAVITY",
    "coriolis_matrix",
    "coriolis_terms",
    "fk_terms",
    "forward_dynamics",
    "forward_dynamics_terms",
    "forward_kinematics",
    "gravity_terms",
    "gravity_vector",
    "inverse_kinematics",
    "jacobian",
    "jacobian_dot",
    "jacobian_dot_terms",
    "jacobian_terms",
    "mass_matrix",
    "mass_terms",
    "plant_forward_dynamics_terms",
]

GRAVITY = 9.81  # [m/s²], the paper's value, used in the vertical-plane option

Arr = NDArray[np.float64]


@kernel
def fk_terms(l1: float, l2: float, q1: float, q2: float) -> tuple[float, float]:
    """x = φ(q): end-effector position [m]."""
    q12 = q1 + q2
    return l1 * math.cos(q1) + l2 * math.cos(q12), l1 * math.sin(q1) + l2 * math.sin(q12)


@kernel
def jacobian_terms(l1: float, l2: float, q1: float, q2: float) -> tuple[float, float, float, float]:
    """J(q) of eq. `jac`, row-major (J11, J12, J21, J22)."""
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12


@kernel
def jacobian_dot_terms(
    l1: float, l2: float, q1: float, q2: float, qd1: float, qd2: float
) -> tuple[float, float, float, float]:
    """J̇(q, q̇) = d/dt J(q), row-major."""
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    w12 = qd1 + qd2
    return (
        -l1 * c1 * qd1 - l2 * c12 * w12,
        -l2 * c12 * w12,
        -l1 * s1 * qd1 - l2 * s12 * w12,
        -l2 * s12 * w12,
    )


@kernel
def mass_terms(l1: float, l2: float, m1: float, m2: float, q2: float) -> tuple[float, float, float]:
    """M(q) as (M11, M12, M22): p1 = m2 l2², p2 = m2 l1 l2 cos q2."""
    p1 = m2 * l2 * l2
    p2 = m2 * l1 * l2 * math.cos(q2)
    return p1 + 2.0 * p2 + (m1 + m2) * l1 * l1, p1 + p2, p1


@kernel
def coriolis_terms(
    l1: float, l2: float, m2: float, q2: float, qd1: float, qd2: float
) -> tuple[float, float, float, float]:
    """C(q, q̇) in Christoffel form, row-major (see the module docstring)."""
    h = m2 * l1 * l2 * math.sin(q2)
    return -h * qd2, -h * (qd1 + qd2), h * qd1, 0.0


@kernel
def gravity_terms(
    l1: float, l2: float, m1: float, m2: float, g: float, q1: float, q2: float
) -> tuple[float, float]:
    """G(q) as printed in the paper, gravity along −y; zero for g = 0."""
    c1, c12 = math.cos(q1), math.cos(q1 + q2)
    g2 = m2 * l2 * g * c12
    return g2 + (m1 + m2) * l1 * g * c1, g2


@kernel
def forward_dynamics_terms(
    l1: float, l2: float, m1: float, m2: float, g: float,
    q1: float, q2: float, qd1: float, qd2: float,
    tau1: float, tau2: float, fx: float, fy: float,
) -> tuple[float, float]:
    """q̈ = M⁻¹ (τ + Jᵀ F_ext − C q̇ − G)  (eq. `eq1`): the plant with nothing the model lacks."""
    return plant_forward_dynamics_terms(l1, l2, m1, m2, g, 0.0, 0.0, 0.0, q1, q2, qd1, qd2, tau1, tau2, fx, fy)


#: [rad/s] Coulomb friction is regularised as f_c·tanh(q̇ / FRICTION_SPEED): a plain sign would make
#: the fixed-step RK4 chatter at rest. 0.01 rad/s keeps the friction stiffness f_c/(FRICTION_SPEED·M)
#: within RK4's stability at dt = 1 ms for f_c up to ~30 N m on this arm.
FRICTION_SPEED = 0.01


@kernel
def plant_forward_dynamics_terms(
    l1: float, l2: float, m1: float, m2: float, g: float, armature: float, damping: float, friction: float,
    q1: float, q2: float, qd1: float, qd2: float,
    tau1: float, tau2: float, fx: float, fy: float,
) -> tuple[float, float]:
    """q̈ of the plant: ``(M + I_a) q̈ = τ + Jᵀ F_ext − C q̇ − G − b q̇ − f_c tanh(q̇ / FRICTION_SPEED)``.

    With ``armature = damping = friction = 0`` it is :func:`forward_dynamics_terms`, bit for bit
    (each extra term adds an exact zero).
    """
    M11, M12, M22 = mass_terms(l1, l2, m1, m2, q2)
    M11, M22 = M11 + armature, M22 + armature
    C11, C12, C21, C22 = coriolis_terms(l1, l2, m2, q2, qd1, qd2)
    G1, G2 = gravity_terms(l1, l2, m1, m2, g, q1, q2)
    J11, J12, J21, J22 = jacobian_terms(l1, l2, q1, q2)
    b1 = tau1 + J11 * fx + J21 * fy - C11 * qd1 - C12 * qd2 - G1
    b2 = tau2 + J12 * fx + J22 * fy - C21 * qd1 - C22 * qd2 - G2
    if damping != 0.0 or friction != 0.0:
        b1 -= damping * qd1 + friction * math.tanh(qd1 / FRICTION_SPEED)
        b2 -= damping * qd2 + friction * math.tanh(qd2 / FRICTION_SPEED)
    det = M11 * M22 - M12 * M12
    if det == 0.0:  # a massless plant (a caller's own Model): NaN, which the step reports, not a ZeroDivisionError
        return math.nan, math.nan
    return (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det


# --- Public numpy API -------------------------------------------------------


def _g(arm: ArmGeometry, g: float | None) -> float:
    return 0.0 if g is None else float(g)


def forward_kinematics(arm: ArmGeometry, q: Arr) -> Arr:
    """End-effector position x = φ(q). q: (2,) [rad] -> (2,) [m]."""
    return np.array(fk_terms(arm.l1, arm.l2, float(q[0]), float(q[1])))


def jacobian(arm: ArmGeometry, q: Arr) -> Arr:
    """J(q) = ∂φ/∂q (eq. `jac`). q: (2,) -> (2, 2) [m/rad]."""
    return np.array(jacobian_terms(arm.l1, arm.l2, float(q[0]), float(q[1]))).reshape(2, 2)


def jacobian_dot(arm: ArmGeometry, q: Arr, qd: Arr) -> Arr:
    """J̇(q, q̇). q, qd: (2,) -> (2, 2)."""
    return np.array(
        jacobian_dot_terms(arm.l1, arm.l2, float(q[0]), float(q[1]), float(qd[0]), float(qd[1]))
    ).reshape(2, 2)


def mass_matrix(arm: ArmGeometry, q: Arr) -> Arr:
    """M(q) [kg m²]. q: (2,) -> (2, 2), symmetric positive definite."""
    M11, M12, M22 = mass_terms(arm.l1, arm.l2, arm.m1, arm.m2, float(q[1]))
    return np.array([[M11, M12], [M12, M22]])


def coriolis_matrix(arm: ArmGeometry, q: Arr, qd: Arr) -> Arr:
    """C(q, q̇) in Christoffel form, so that Ṁ − 2C is skew-symmetric. -> (2, 2)."""
    return np.array(
        coriolis_terms(arm.l1, arm.l2, arm.m2, float(q[1]), float(qd[0]), float(qd[1]))
    ).reshape(2, 2)


def gravity_vector(arm: ArmGeometry, q: Arr, g: float | None = None) -> Arr:
    """G(q) [N m] for gravity g [m/s²] along −y (None or 0: horizontal plane). -> (2,)."""
    return np.array(gravity_terms(arm.l1, arm.l2, arm.m1, arm.m2, _g(arm, g), float(q[0]), float(q[1])))


def forward_dynamics(
    arm: ArmGeometry, q: Arr, qd: Arr, tau: Arr, f_ext: Arr | None = None, g: float | None = None
) -> Arr:
    """Joint accelerations q̈ [rad/s²] under torque τ (2,) and tip force F_ext (2,) [N]."""
    f = np.zeros(2) if f_ext is None else f_ext
    return np.array(
        forward_dynamics_terms(
            arm.l1, arm.l2, arm.m1, arm.m2, _g(arm, g), float(q[0]), float(q[1]),
            float(qd[0]), float(qd[1]), float(tau[0]), float(tau[1]), float(f[0]), float(f[1]),
        )
    )


def inverse_kinematics(arm: ArmGeometry, x: Arr, elbow: float = 1.0) -> Arr:
    """Joint angles reaching x (2,) [m]; ``elbow = +1`` picks q2 in (0, π).

    Raises ValueError when x is out of reach.
    """
    r2 = float(x[0]) ** 2 + float(x[1]) ** 2
    c2 = (r2 - arm.l1**2 - arm.l2**2) / (2.0 * arm.l1 * arm.l2)
    if not -1.0 <= c2 <= 1.0:
        raise ValueError(f"x = {tuple(float(v) for v in x)} is out of the arm's reach")
    q2 = elbow * math.acos(c2)
    q1 = math.atan2(float(x[1]), float(x[0])) - math.atan2(
        arm.l2 * math.sin(q2), arm.l1 + arm.l2 * math.cos(q2)
    )
    return np.array([q1, q2])
