"""The compiled half of the controller object (smrac.realtime_controller): its cycle, and its parts bound in one
numba structure so that a call unboxes one object.

:func:`cycle` is one :meth:`~smrac.realtime_controller.Controller.update`: the steps due of
:func:`smrac.step.step` on the measurement, then the robot's conventions on the torque. Called with its
parts one by one, it unboxed the Model (some 70 fields) and about 45 arrays at every call: 2–4 µs, and one
allocation of numba's runtime per array. A :class:`Bound` (a numba ``StructRef``) holds them once; :func:`update`
reads them from it, and a call unboxes the struct, q, q̇ and the force. Its type is defined here, at module
level, so that numba can cache the kernels that take it; so this module imports numba.

The counters and torques of a controller live in one float64 vector, ``io`` (slots ``IO_*``, then blocks of
n joints ``BLOCK_*``), its options in another, ``opts`` (``OPT_*``, then the torque limits).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref
from numpy.typing import NDArray

from smrac._jit import kernel
from smrac.arm import coriolis_terms, gravity_terms, jacobian_terms, mass_terms
from smrac.layout import Q0, state_offsets
from smrac.model import Arm, Model, Table
from smrac.observer import ROW_R, force_work, observer_start, observer_state, observer_update, task_force
from smrac.robot.dynamics import chain_terms
from smrac.step import OK, STATUS, step

__all__ = ["Bound", "bind", "cycle", "observer_parts", "update"]

#: Steps due at one call beyond which the robot's clock has jumped (a stall of 0.1 s at dt = 1 ms): a stop.
MAX_CATCH_UP = 100
#: The status of a clock jump (beside the step's own, smrac.step.STATUS).
CLOCK_JUMP = 16
STATUS_TEXT = {**STATUS, CLOCK_JUMP: f"the robot's clock jumped by more than {MAX_CATCH_UP} steps at one call "
                                     "(the loop stalled)"}

# What happened at one call (Command.events, a bit mask).
EVENT_FIRST = 1  # the first command, zero by start_at_zero
EVENT_RATE_LIMITED = 2  # the rate limit cut the command
EVENT_CLAMPED = 4  # the clamp cut it
EVENT_CAUGHT_UP = 8  # more than one step was due (missed cycles): stepped on the same measurement
EVENT_HELD = 16  # no step was due (the robot's period below dt): the torque held
EVENT_STOPPED = 32  # the controller is stopped (Command.status): the command ramps to zero
EVENTS = {EVENT_FIRST: "first command (zero)", EVENT_RATE_LIMITED: "rate-limited", EVENT_CLAMPED: "clamped",
          EVENT_CAUGHT_UP: "caught up after missed cycles", EVENT_HELD: "held (no step due)",
          EVENT_STOPPED: "stopped"}

# io's slots: the robot's time [s], the steps taken, the calls, the status, this call's events, its steps due.
IO_TIME, IO_STEPS, IO_CALLS, IO_STATUS, IO_EVENTS, IO_DUE = range(6)
IO_FIXED = 6
# Its blocks of n after IO_FIXED: τ sent (at a call's start, the last sent), the step's τ, g(q) [N·m].
BLOCK_TAU, BLOCK_TAU_MODEL, BLOCK_GRAVITY = range(3)
# opts' slots (flags as 0/1): without gravity, the rate limit [N·m/s], start at zero, clamp, the force's sign,
# the momentum observer's gain K_O [1/s] (0: the force is measured); then the torque limits (n) [N·m].
OPT_GRAVITY, OPT_RATE, OPT_ZERO, OPT_CLAMP, OPT_SIGN, OPT_OBSERVER = range(6)
OPT_FIXED = 6
# The observer's parts (observer_parts): its state (smrac.observer), τ̄ over the last interval, g(q) at this
# sample, a zero q̇, the two-link's M, h, J (a chain's are the step's work arrays), the force's scratch, F̂.
OBS_STATE, OBS_TAU, OBS_GRAVITY, OBS_ZERO, OBS_M, OBS_H, OBS_J, OBS_WORK, OBS_FORCE = range(9)


def observer_parts(n: int, n_axes: int) -> tuple:
    """The observer's arrays for n joints and n_axes task axes (allocated once per controller)."""
    return (observer_state(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, n)), np.zeros(n),
            np.zeros((6, n)), force_work(n_axes), np.zeros(3))


@kernel
def cycle(m: Model, table: Table, arm: Arm, s: NDArray[np.float64], out: NDArray[np.float64],
          row: NDArray[np.float64], ws: tuple, obs: tuple, q: NDArray[np.float64], dq: NDArray[np.float64],
          force: NDArray[np.float64], dt: float, io: NDArray[np.float64], opts: NDArray[np.float64]) -> int:
    """One :meth:`smrac.realtime_controller.Controller.update`: the steps due of :func:`smrac.step.step` on the
    measurement (q, q̇ written into the state ``s``, the force into the table's row 0: the one measured, or the
    momentum observer's F̂ from q, q̇ and the torque applied since the last call), then the robot's
    conventions on the torque: τ = τ_step − g(q) (without gravity), within ±rate·min(dt, Δt) of the last sent
    (zero at the first call), clipped to ±τ_limit. ``out``, ``row``, ``ws``: the step's scratch, its log row and
    work arrays; ``obs``: the observer's (:func:`observer_parts`). Returns the status, latched in ``io`` once not
    OK (the command then ramps to zero)."""
    nj, na = m.n_joints, m.n_axes
    qd0, act0 = state_offsets(nj, na)[0], state_offsets(nj, na)[1]
    t_sent, t_model, t_grav = IO_FIXED + BLOCK_TAU * nj, IO_FIXED + BLOCK_TAU_MODEL * nj, IO_FIXED + BLOCK_GRAVITY * nj
    first = io[IO_CALLS] == 0.0
    if not first:
        io[IO_TIME] += dt
    io[IO_CALLS] += 1.0
    events = EVENT_FIRST if first else 0
    status = int(io[IO_STATUS])
    g_now = obs[OBS_GRAVITY]
    if status == OK:
        for j in range(nj):  # the measurement; each step leaves it there (plant_external), so once is enough
            s[Q0 + j], s[qd0 + j] = q[j], dq[j]
        if opts[OPT_GRAVITY] != 0.0:  # g(q) of the controller's model, at the measured q
            _model_gravity(m, arm, s[Q0:Q0 + nj], obs[OBS_ZERO], ws, g_now)
        f = table[1]  # the force the step's FORCE_TABLE source reads (held from t = 0 on)
        if opts[OPT_OBSERVER] > 0.0:
            _observe(m, arm, s[Q0:Q0 + nj], s[qd0:qd0 + nj], ws, obs, io[t_sent:t_sent + nj],
                     io[t_grav:t_grav + nj], opts[OPT_GRAVITY] != 0.0, first, 0.0 if first else dt,
                     opts[OPT_OBSERVER])
            for a in range(na):
                f[0, a] = obs[OBS_FORCE][a]
        else:
            for a in range(na):
                f[0, a] = opts[OPT_SIGN] * force[a]
        due = round(io[IO_TIME] / m.dt) + 1 - int(io[IO_STEPS])
        io[IO_DUE] = due
        if due > MAX_CATCH_UP:
            status = CLOCK_JUMP
        elif due > 1:
            events |= EVENT_CAUGHT_UP
        elif due < 1:
            events |= EVENT_HELD
        for _ in range(due if status == OK else 0):
            status = step(m, table, arm, s, math.nan, math.nan, math.nan, out, row, ws)
            if status != OK:
                break
            for k in range(s.shape[0]):
                s[k] = out[k]
            io[IO_STEPS] += 1.0
        io[IO_STATUS] = status
    with_gravity = status == OK and opts[OPT_GRAVITY] != 0.0
    for j in range(nj):
        io[t_model + j] = s[act0 + j]
        io[t_grav + j] = g_now[j] if with_gravity else 0.0
    if status != OK:
        events |= EVENT_STOPPED
    rate_step = opts[OPT_RATE] * min(dt, m.dt)
    for j in range(nj):
        tau = 0.0 if status != OK else io[t_model + j] - io[t_grav + j]
        if first and opts[OPT_ZERO] != 0.0:
            tau = 0.0
        elif not first and opts[OPT_RATE] < math.inf:
            last = io[t_sent + j]
            limited = min(max(tau, last - rate_step), last + rate_step)
            if limited != tau:
                events |= EVENT_RATE_LIMITED
            tau = limited
        if opts[OPT_CLAMP] != 0.0:
            bound = opts[OPT_FIXED + j]
            clamped = min(max(tau, -bound), bound)
            if clamped != tau:
                events |= EVENT_CLAMPED
            tau = clamped
        io[t_sent + j] = tau
    io[IO_EVENTS] = events
    return status


@kernel
def _model_gravity(m: Model, arm: Arm, q: NDArray[np.float64], zero: NDArray[np.float64], ws: tuple,
                   g: NDArray[np.float64]) -> None:
    """g(q) (n,) of the controller's model into ``g`` (a chain's pass of its terms at q̇ = 0 in ``ws``, which the
    step overwrites)."""
    if arm is None:
        g[0], g[1] = gravity_terms(m.l1, m.l2, m.m1, m.m2, m.g, q[0], q[1])
    else:
        p, R, J, jdqd, M, h, W = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6]
        chain_terms(arm[0], q, zero, arm[2], p, R, J, jdqd, M, h, W)
        for j in range(q.shape[0]):
            g[j] = h[j]


@kernel
def _observe(m: Model, arm: Arm, q: NDArray[np.float64], qd: NDArray[np.float64], ws: tuple, obs: tuple,
             sent: NDArray[np.float64], g_last: NDArray[np.float64], robot_gravity: bool, first: bool, dt: float,
             gain: float) -> None:
    """The momentum observer (smrac.observer) at the sample (q, q̇): the model's M, h and J there (the two-link's
    closed forms, or a chain's pass in ``ws``), the torque applied since the last sample (the command sent,
    plus, on a robot that adds gravity, the mean of its g(q) at the two samples), r and F̂ = J_v^{+T} r into
    ``obs``."""
    nj = q.shape[0]
    O, tau, g_now = obs[OBS_STATE], obs[OBS_TAU], obs[OBS_GRAVITY]
    if arm is None:
        M, h, J = obs[OBS_M], obs[OBS_H], obs[OBS_J]
        M11, M12, M22 = mass_terms(m.l1, m.l2, m.m1, m.m2, q[1])
        C11, C12, C21, C22 = coriolis_terms(m.l1, m.l2, m.m2, q[1], qd[0], qd[1])
        G1, G2 = gravity_terms(m.l1, m.l2, m.m1, m.m2, m.g, q[0], q[1])
        J11, J12, J21, J22 = jacobian_terms(m.l1, m.l2, q[0], q[1])
        M[0, 0], M[0, 1], M[1, 0], M[1, 1] = M11, M12, M12, M22
        h[0], h[1] = C11 * qd[0] + C12 * qd[1] + G1, C21 * qd[0] + C22 * qd[1] + G2
        J[0, 0], J[0, 1], J[1, 0], J[1, 1] = J11, J12, J21, J22
    else:
        p, R, J, jdqd, M, h, W = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6]
        chain_terms(arm[0], q, qd, arm[2], p, R, J, jdqd, M, h, W)
    for j in range(nj):
        tau[j] = sent[j] + (0.5 * (g_last[j] + g_now[j]) if robot_gravity else 0.0)
    if first:
        observer_start(qd, M, h, O)
    else:
        observer_update(gain, dt, qd, tau, M, h, O)
    task_force(J, m.n_axes, O[ROW_R], obs[OBS_WORK], obs[OBS_FORCE])


@structref.register
class BoundType(types.StructRef):
    """The numba type of a :class:`Bound`: its fields' types, literal values made plain."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bound(structref.StructRefProxy):
    """(model, table, arm, state, out, row, ws, obs, io, opts) of one controller (:func:`bind`)."""


structref.define_proxy(Bound, BoundType, ["model", "table", "arm", "state", "out", "row", "ws", "obs", "io", "opts"])


@numba.njit(cache=True)
def bind(model: Any, table: Any, arm: Any, state: Any, out: Any, row: Any, ws: Any, obs: Any, io: Any,
         opts: Any) -> Any:
    """A :class:`Bound` of a controller's parts (shared, not copied)."""
    return Bound(model, table, arm, state, out, row, ws, obs, io, opts)


@numba.njit(cache=True, nogil=True)
def update(b: Any, q: Any, dq: Any, force: Any, dt: float) -> int:
    """:func:`cycle` on the parts bound in ``b``."""
    return cycle(b.model, b.table, b.arm, b.state, b.out, b.row, b.ws, b.obs, q, dq, force, dt, b.io, b.opts)
