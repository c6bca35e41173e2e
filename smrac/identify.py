"""A payload's mass and centre of mass from a run's log: ``smrac identify --from LOG.csv`` (issue 27, item 3).

========  ===================================================  ==========
symbol    what                                                 unit
========  ===================================================  ==========
m         the payload's mass                                   kg
c         its centre of mass in the end-effector's frame       m
θ         (m, m c_x, m c_y, m c_z), what is linear in the log  kg, kg m
τ_res     M q̈ + h − τ_applied − J_vᵀ F: what the model and   N m
          the human force leave unexplained
========  ===================================================  ==========

**The model.** The payload is a point mass m at p_c = p + R c on the end-effector (p, R its position and
orientation). It pulls on the arm with the force F_c = m (g⃗ − a_c) at p_c, so its joint torque is

    τ_res = J_vᵀ F_c + J_ωᵀ ((R c) × F_c),   a_c = a + ω̇ × R c + ω × (ω × R c)

with J_v, J_ω the end-effector's geometric Jacobian and a = J_v q̈ + J̇_v q̇ its acceleration. Where the
orientation is held (ω, ω̇ small: every catalogued spatial arm holds it), a_c = a, and τ_res is linear in θ:

    τ_res = J_vᵀ (g⃗ − a) m + J_ωᵀ (−[(g⃗ − a)×] R) (m c) = Y(q, q̇, q̈) θ

**The estimate** is the least-squares θ over every row of the log: q̇ and q̈ by central differences of the
logged q (the log holds q at each step's start and the torque applied over it, so the torque at a row's instant
is the mean of the torques before and after it), M, h, J and R from the controller's model (the URDF: what the
run's controller believes), and the human force as logged (a run's true force, or a robot's reading). What the
rows do not excite is not estimated: a component of c whose column of the regressor is below ``EXCITATION``
of the mass's, or a direction of θ whose singular value is below ``RCOND`` of the largest, is left at zero and
named (the centre of mass along gravity, at rest; a planar arm's axis normal to its plane), and m alone is
reported when c is not seen at all. The others are then estimated as if it were zero: where the end-effector
tilts by an angle ε from gravity, an unseen c_z moves the seen c_x by about ε c_z.

The fit's residual (the torque it leaves, RMS per joint) and θ's standard error from it are reported, so that a
log that does not fit (a wrong model, friction, a payload that is not a point) says so.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError
from smrac.robot.dynamics import chain_terms
from smrac.system import System

__all__ = ["EXCITATION", "RCOND", "PayloadEstimate", "identify_payload", "read_log"]

Arr = NDArray[np.float64]

#: The smallest singular value of the regressor, relative to its largest, that a direction of θ needs to be
#: estimated (below it the rows do not tell it apart from the others).
RCOND = 1e-3
#: [1/m] the least excitation of a component of c, the norm of its column of the regressor against the mass's:
#: a component the rows excite less is not estimated. Where gravity alone acts, the component along gravity has
#: only the arm's accelerations: measured on the Panda, 0.05 at rest (the payload's sag, where the estimate was
#: 88 mm off and its standard error 0.65 mm) and 0.13 under a push that moves it at about 1 m/s² (0.35 mm off).
EXCITATION = 0.1
#: The fewest rows a fit takes.
MIN_ROWS = 20


@dataclasses.dataclass(frozen=True)
class PayloadEstimate:
    """The payload a log shows (:func:`identify_payload`).

    Attributes:
        mass: m [kg].
        com: c [m] in the end-effector's frame, (3,); components not excited are 0 and listed in ``unseen``.
        unseen: the components of c the log does not excite (a subset of "x", "y", "z"; all three when only m is).
        mass_error: the standard error of m [kg] (from the fit's residual; 0 for an exact fit).
        com_error: that of c [m] per component (NaN where unseen).
        residual_rms: the torque the fit leaves, RMS over rows and joints [N m].
        explained: the share of the unexplained torque's variance the payload explains, 0–1.
        rows: the rows fitted.
    """

    mass: float
    com: tuple[float, float, float]
    unseen: tuple[str, ...]
    mass_error: float
    com_error: tuple[float, float, float]
    residual_rms: float
    explained: float
    rows: int



def read_log(path: str | pathlib.Path, system: System) -> tuple[Arr, Arr, Arr, Arr]:
    """(t (k,), q (k, n), τ_applied (k, n), F (k, n_axes)) of a log in ``smrac run``'s CSV schema (smrac run --out,
    smrac franka --out, the dashboard's --record), checked against the System's arm.

    Raises:
        ConfigError (field ``from``): the file is missing, is not such a CSV, has not this arm's columns, or a value
            is not finite.
    """
    _require_chain(system)
    lay = system.layout
    path = pathlib.Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except OSError as exc:
        raise ConfigError("from", str(path), f"cannot be read as a run's CSV ({exc.strerror})") from None
    except (ValueError, UnicodeDecodeError):
        raise ConfigError("from", str(path), "cannot be read as a run's CSV (not numbers under one header line)") \
            from None
    names = ["t", *(f"q{j + 1}" for j in range(lay.n_joints)),
             *(f"tau_applied{j + 1}" for j in range(lay.n_joints)), *(f"f_{ax}" for ax in lay.AXES)]
    missing = [name for name in names if name not in header]
    if missing:
        raise ConfigError("from", str(path), f"has no column {missing[0]} (a log of this arm, {lay.n_joints} joints, "
                                             "in smrac run's CSV schema)")
    if data.shape[1] != len(header):
        raise ConfigError("from", str(path), f"has {data.shape[1]} values a row under {len(header)} columns")
    col = {name: k for k, name in enumerate(header)}
    cols = [col[name] for name in names]
    block = data[:, cols]
    bad = np.flatnonzero(~np.all(np.isfinite(block), axis=1))
    if bad.size:
        raise ConfigError("from", str(path), f"row {int(bad[0]) + 1} has a value that is not finite")
    n = lay.n_joints
    return block[:, 0], block[:, 1:1 + n], block[:, 1 + n:1 + 2 * n], block[:, 1 + 2 * n:]


def identify_payload(system: System, t: Arr, q: Arr, tau: Arr, force: Arr) -> PayloadEstimate:
    """θ = (m, m c) by least squares over a log's rows (module docstring).

    Raises:
        ConfigError: the arm is not a chain (field ``arm``), the log's time step is not the System's dt or its rows
            are fewer than MIN_ROWS (field ``from``), or the log excites nothing of the payload.
    """
    arrays, _, gravity = _require_chain(system)
    dt = system.model.dt
    k = t.shape[0]
    if k < MIN_ROWS:
        raise ConfigError("from", k, f"rows: a fit needs {MIN_ROWS} or more")
    steps = np.diff(t)
    if not np.allclose(steps, dt, rtol=1e-6, atol=1e-9):
        raise ConfigError("from", float(np.median(steps)), f"s between rows: the log's step must be the model's "
                                                           f"dt = {dt:g} s (one row per step)")
    n, na = q.shape[1], force.shape[1]
    qd = (q[2:] - q[:-2]) / (2.0 * dt)
    qdd = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / (dt * dt)
    tau_mid = 0.5 * (tau[:-2] + tau[1:-1])  # the torque over [t_{k-1}, t_k) and [t_k, t_{k+1}), at t_k
    rows = k - 2
    Y, b = np.empty((rows, n, 4)), np.empty((rows, n))
    p, R, J, jdqd = np.empty(3), np.empty((3, 3)), np.empty((6, n)), np.empty(6)
    M, h = np.empty((n, n)), np.empty(n)
    g = np.asarray(gravity, dtype=np.float64)
    for i in range(rows):
        qi = np.ascontiguousarray(q[i + 1])
        chain_terms(arrays, qi, np.ascontiguousarray(qd[i]), g, p, R, J, jdqd, M, h)
        Jv, Jw = J[:3], J[3:]
        a = Jv @ qdd[i] + jdqd[:3]
        ga = g - a
        f = np.zeros(3)
        f[:na] = force[i + 1]
        b[i] = M @ qdd[i] + h - tau_mid[i] - Jv.T @ f  # M q̈ + h = τ + J_vᵀ F + τ_payload
        Y[i, :, 0] = Jv.T @ ga
        Y[i, :, 1:] = Jw.T @ (-_skew(ga) @ R)
    A, y = Y.reshape(rows * n, 4), b.reshape(rows * n)
    scale = np.linalg.norm(A, axis=0)
    if not scale[0] > 0.0:
        raise ConfigError("from", "log", "excites nothing of the payload (no gravity and no acceleration)")
    seen = np.r_[True, scale[1:] >= EXCITATION * scale[0]]
    U, s, Vt = np.linalg.svd(A[:, seen] / scale[seen], full_matrices=False)
    keep = s > RCOND * s[0]
    theta_s = np.zeros(int(seen.sum()))
    theta_s += Vt[keep].T @ ((U[:, keep].T @ y) / s[keep])
    theta = np.zeros(4)
    theta[seen] = theta_s / scale[seen]
    # a direction of (m, m c) the rows do not excite: the components of c it carries are not seen
    unseen_dirs = Vt[~keep] if np.any(~keep) else np.zeros((0, int(seen.sum())))
    weight = np.zeros(4)
    if unseen_dirs.shape[0]:
        weight[seen] = np.abs(unseen_dirs).max(axis=0)
    unseen_c = [ax for j, ax in enumerate("xyz") if not seen[j + 1] or weight[j + 1] > 0.1]
    if not seen[0] or weight[0] > 0.1:
        raise ConfigError("from", "log", "does not excite the payload's mass apart from its centre of mass: "
                                         "move the arm (or let gravity act) in more than one posture")
    residual = y - A @ theta
    dof = max(A.shape[0] - int(keep.sum()), 1)
    sigma2 = float(residual @ residual) / dof
    cov_s = (Vt[keep].T / s[keep] ** 2) @ Vt[keep] * sigma2
    err = np.full(4, math.nan)
    err[seen] = np.sqrt(np.clip(np.diag(cov_s), 0.0, None)) / scale[seen]
    mass = float(theta[0])
    com = [0.0 if ax in unseen_c or mass == 0.0 else float(theta[j + 1] / mass) for j, ax in enumerate("xyz")]
    com_err = [math.nan if ax in unseen_c or mass == 0.0 else
               float(math.hypot(err[j + 1], abs(com[j]) * err[0]) / abs(mass)) for j, ax in enumerate("xyz")]
    variance = float(np.sum((y - y.mean()) ** 2))
    return PayloadEstimate(mass=mass, com=(com[0], com[1], com[2]), unseen=tuple(unseen_c),
                           mass_error=float(err[0]), com_error=(com_err[0], com_err[1], com_err[2]),
                           residual_rms=float(np.sqrt(np.mean(residual ** 2))),
                           explained=float(1.0 - residual @ residual / variance) if variance > 0.0 else 1.0,
                           rows=rows)


def _require_chain(system: System) -> tuple:
    """The System's chain arrays (model, plant, gravity), or ConfigError: the two-link runs closed forms."""
    if system.arm.arrays is None:
        raise ConfigError("arm", system.config.arm, "identify needs the arm as a chain: the built-in two-link's "
                                                    "closed forms lump a payload into m2 (--arm three_link, "
                                                    "--arm panda, or a URDF)")
    return system.arm.arrays


def _skew(v: Arr) -> Arr:
    """[v×] (3, 3): [v×] w = v × w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
