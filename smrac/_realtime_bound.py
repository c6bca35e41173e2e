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
from smrac.arm import _gravity
from smrac.layout import Q0, state_offsets
from smrac.model import Arm, Model, Table
from smrac.robot.dynamics import chain_terms
from smrac.step import OK, STATUS, step

__all__ = ["Bound", "bind", "cycle", "update"]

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
# opts' slots (flags as 0/1): without gravity, the rate limit [N·m/s], start at zero, clamp, the force's sign;
# then the torque limits (n) [N·m].
OPT_GRAVITY, OPT_RATE, OPT_ZERO, OPT_CLAMP, OPT_SIGN = range(5)
OPT_FIXED = 5


@kernel
def cycle(m: Model, table: Table, arm: Arm, s: NDArray[np.float64], out: NDArray[np.float64],
          row: NDArray[np.float64], ws: tuple, q: NDArray[np.float64], dq: NDArray[np.float64],
          force: NDArray[np.float64], dt: float, io: NDArray[np.float64], opts: NDArray[np.float64]) -> int:
    """One :meth:`smrac.realtime_controller.Controller.update`: the steps due of :func:`smrac.step.step` on the
    measurement (q, q̇ written into the state ``s``, the force into the table's row 0), then the robot's
    conventions on the torque: τ = τ_step − g(q) (without gravity), within ±rate·min(dt, Δt) of the last sent
    (zero at the first call), clipped to ±τ_limit. ``out``, ``row``, ``ws``: the step's scratch, its log row and
    work arrays. Returns the status, latched in ``io`` once not OK (the command then ramps to zero)."""
    nj, na = m.n_joints, m.n_axes
    qd0, act0 = state_offsets(nj, na)[0], state_offsets(nj, na)[1]
    t_sent, t_model, t_grav = IO_FIXED + BLOCK_TAU * nj, IO_FIXED + BLOCK_TAU_MODEL * nj, IO_FIXED + BLOCK_GRAVITY * nj
    first = io[IO_CALLS] == 0.0
    if not first:
        io[IO_TIME] += dt
    io[IO_CALLS] += 1.0
    events = EVENT_FIRST if first else 0
    status = int(io[IO_STATUS])
    if status == OK:
        f = table[1]  # the measured force, as the step's FORCE_TABLE source reads it (held from t = 0 on)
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
        for j in range(nj):  # the measurement; each step leaves it there (plant_external), so once is enough
            s[Q0 + j], s[qd0 + j] = q[j], dq[j]
        for _ in range(due if status == OK else 0):
            status = step(m, table, arm, s, math.nan, math.nan, math.nan, out, row, ws)
            if status != OK:
                break
            for k in range(s.shape[0]):
                s[k] = out[k]
            io[IO_STEPS] += 1.0
        io[IO_STATUS] = status
    for j in range(nj):
        io[t_model + j] = s[act0 + j]
        io[t_grav + j] = 0.0
    if status == OK and opts[OPT_GRAVITY] != 0.0:  # g(q) of the controller's model, at the measured q
        if arm is None:
            g1, g2 = _gravity(m.l1, m.l2, m.m1, m.m2, m.g, q[0], q[1])
            io[t_grav], io[t_grav + 1] = g1, g2
        else:
            p, R, J, jdqd, M, h, W = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6]  # the step is done with them
            for j in range(nj):
                out[qd0 + j] = 0.0  # q̇ = 0 in the step's scratch state: h = C q̇ + G is then G
            chain_terms(arm[0], s[Q0:Q0 + nj], out[qd0:qd0 + nj], arm[2], p, R, J, jdqd, M, h, W)
            for j in range(nj):
                io[t_grav + j] = h[j]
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


@structref.register
class BoundType(types.StructRef):
    """The numba type of a :class:`Bound`: its fields' types, literal values made plain."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bound(structref.StructRefProxy):
    """(model, table, arm, state, out, row, ws, io, opts) of one controller (:func:`bind`)."""


structref.define_proxy(Bound, BoundType, ["model", "table", "arm", "state", "out", "row", "ws", "io", "opts"])


@numba.njit(cache=True)
def bind(model: Any, table: Any, arm: Any, state: Any, out: Any, row: Any, ws: Any, io: Any, opts: Any) -> Any:
    """A :class:`Bound` of a controller's parts (shared, not copied)."""
    return Bound(model, table, arm, state, out, row, ws, io, opts)


@numba.njit(cache=True, nogil=True)
def update(b: Any, q: Any, dq: Any, force: Any, dt: float) -> int:
    """:func:`cycle` on the parts bound in ``b``."""
    return cycle(b.model, b.table, b.arm, b.state, b.out, b.row, b.ws, q, dq, force, dt, b.io, b.opts)
