"""Oracles the tests hold the library to: formulas written out again, and a second reader of the same file.

Each was once a function of the library that no command used (issue 28, item 4); only the tests call them,
so they live here. They build on the library's public names only.

- :func:`status_text`: a run's status in words, as the step wrote it before :class:`smrac.status.RunStatus`;
- :func:`load_arm_yourdfpy`: the two-link's geometry read a second time, by yourdfpy (the dashboard scene's reader);
- :func:`cartesian_dynamics`: M_x, C_x, G_x of eq. `cart` from the joint-space terms;
- :func:`admittance_rhs`: d/dt (Δ_m, Δ, K_x,i) of one admittance axis, from eqs. `delm`, `sys`, `ctrl`, `upd`;
- :func:`pd_step_radius`: the spectral radius of the sampled PD loop's one-step map.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
from numpy.typing import NDArray

from smrac import arm as dyn
from smrac.model import Model
from smrac.robot.two_link import ArmGeometry
from smrac.stability import pd_step_matrix
from smrac.step import OK, STATUS
from smrac.urdf import DEFAULT_URDF

__all__ = ["admittance_rhs", "cartesian_dynamics", "load_arm_yourdfpy", "pd_step_radius", "status_text"]

Arr = NDArray[np.float64]


def status_text(code: int, steps: int, dt: float) -> str:
    """A run's status in words: "ok", or what stopped it and when (after ``steps`` steps of ``dt`` [s])."""
    return "ok" if code == OK else f"{STATUS[code]} at t = {steps * dt:.4f} s"


def load_arm_yourdfpy(path: str | pathlib.Path = DEFAULT_URDF) -> ArmGeometry:
    """The two-link geometry of a URDF that :func:`smrac.robot.two_link.load_arm` accepts, read a second time by
    yourdfpy (the dashboard scene's reader) and worked out here from its robot: the lengths from the joint
    origins along the chain, the masses from the links' inertials, the efforts from the limits. A reader to
    hold the library's to, not a checker: it assumes the file is the paper's arm. Slow to import (trimesh)."""
    import yourdfpy  # deferred: it pulls in trimesh

    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    joints = {j.parent: j for j in urdf.robot.joints}
    base = ({j.parent for j in urdf.robot.joints} - {j.child for j in urdf.robot.joints}).pop()
    chain, link = [], base
    while link in joints:
        chain.append(joints[link])
        link = joints[link].child
    moving = [j for j in chain if j.type != "fixed"]
    tip = chain[-1]
    links = {link.name: link for link in urdf.robot.links}

    def offset(joint: object) -> float:
        origin = getattr(joint, "origin", None)
        return 0.0 if origin is None else float(np.asarray(origin)[0, 3])

    def effort(joint: object) -> float:
        value = getattr(getattr(joint, "limit", None), "effort", None)
        return math.inf if value in (None, 0.0) else float(value)

    masses = [float(links[j.child].inertial.mass) for j in moving]
    return ArmGeometry(l1=offset(moving[1]), l2=offset(tip), m1=masses[0], m2=masses[1], ee_link=tip.child,
                       joint_names=(moving[0].name, moving[1].name), effort=(effort(moving[0]), effort(moving[1])))


def cartesian_dynamics(arm: ArmGeometry, q: Arr, qd: Arr, g: float | None = None) -> tuple[Arr, Arr, Arr]:
    """M_x, C_x, G_x of eq. `cart`, from the joint-space terms.

    ``M_x = J⁻ᵀ M J⁻¹``, ``C_x = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹``, ``G_x = J⁻ᵀ G``.
    Raises numpy.linalg.LinAlgError at a singular configuration.
    """
    J = dyn.jacobian(arm, q)
    J_inv = np.linalg.inv(J)
    M = dyn.mass_matrix(arm, q)
    M_x = J_inv.T @ M @ J_inv
    C_x = J_inv.T @ (dyn.coriolis_matrix(arm, q, qd) - M @ J_inv @ dyn.jacobian_dot(arm, q, qd)) @ J_inv
    G_x = J_inv.T @ dyn.gravity_vector(arm, q, g)
    return M_x, C_x, G_x


def admittance_rhs(m: Model, i: int, r: float, z: Arr) -> Arr:
    """d/dt (Δ_m, Δ, K_x,i), z = (Δ_m1, Δ_m2, Δ_1, Δ_2, K_x1, K_x2), with model i active and force r [N],
    written from the equations (the fixed admittance's gains do not move)."""
    A, B, P = np.asarray(m.A), np.asarray(m.B), np.asarray(m.P)
    A_m, Gamma = np.asarray(m.A_m[i]), np.asarray(m.Gamma[i])
    dm, d, K = z[0:2], z[2:4], z[4:6]
    e = d - dm  # the adaptation error (not the arm's tracking error)
    U = K @ d + r  # eq. `ctrl`, K_r = 1
    dK = -(B @ P @ e) * (d @ Gamma) if m.adaptive else np.zeros(2)  # eq. `upd`, corrected (docs/decisions.md)
    return np.concatenate([A_m @ dm + B * r,  # eq. `delm`
                           A @ d + B * U,  # eq. `sys`
                           dK])


def pd_step_radius(kp: float, kd: float, dt: float) -> float:
    """The spectral radius of :func:`smrac.stability.pd_step_matrix` (< 1: the error decays)."""
    return float(np.abs(np.linalg.eigvals(pd_step_matrix(kp, kd, dt))).max())

