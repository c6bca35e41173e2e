"""A controller object with a robot's interface: ``command = controller.update(q, dq, force, dt)``.

It runs the very step of ``smrac run`` (:func:`smrac.step.step`), with ``Model.plant_external`` on: each
call writes the robot's measured q, q̇ into the controller's state, the measured human force into a
one-row force table that the step reads as its source (``FORCE_TABLE``: the step's own saturation at F_max
and sensor model then apply, as in a run), and calls the step, which computes the admittance and the
torque and leaves the arm for the robot to move. Stepping it against our plant reproduces ``smrac run``'s
CSV (``tests/test_robot_controller.py``). Any controller name, any arm.

After the step, the robot's conventions (:class:`RobotConventions`), each an option:

====================  ===============================================================================
``without_gravity``   τ − g(q), g from the controller's model: for a robot that compensates gravity
``rate_limit``        |τ̇| ≤ rate_limit [N·m/s] (libfranka's 1000 − 1e-3), against the last command sent
``start_at_zero``     the first command is exactly zero, then ramped by the rate limit
``clamp``             |τ_j| ≤ torque_limits_j (default: the model's τ_max, the URDF's effort)
``force_source``      ``"sensor"``: ``force`` is the human's force on the end-effector, base frame [N];
                      ``"estimate"``: libfranka's ``O_F_ext_hat_K`` (6,), whose force part is the
                      wrench the robot exerts on its surroundings: the human's is its negative;
                      ``"observer"``: ``force`` is not read; the momentum observer (smrac.observer, gain
                      ``observer_gain`` [1/s]) estimates it from q, q̇, the torque applied since the last
                      call (the command sent, plus g(q) where the robot adds it) and the model
====================  ===============================================================================

The defaults are the safe ones for a torque-controlled robot: start at zero torque, ramp at 1000 N·m/s,
clamp at the limits. :meth:`RobotConventions.simulation` turns every one off (the step's own torque, as
``smrac run`` applies it).

**Time.** The step advances the controller by the Model's dt. ``dt`` of a call is the time since the last
one by the robot's clock (libfranka's ``readOnce`` duration; the first call's is ignored: t = 0). The calls'
summed dt decides how many steps are due: one per call at the robot's rate; several after missed cycles
(each on the same measurement, :data:`EVENT_CAUGHT_UP`); none when the robot runs faster than dt (the
torque is held, :data:`EVENT_HELD`). More than :data:`MAX_CATCH_UP` due at once is a stop (:data:`CLOCK_JUMP`).

**Real time.** Every array is allocated at construction; a call runs one compiled kernel (numba, the GIL
released) through its compiled entry point, with no type dispatch and no lock, and creates no Python object
that outlives it. The :class:`Command` it returns is the same object each time, its arrays views that the
next call overwrites (copy what you keep).

Importing this module imports numba (its compiled half, :mod:`smrac._realtime_bound`, defines a numba type).

**A stop** (the step's safety stop, a non-finite state, a clock jump) is latched: the status stays, and
from then on the command ramps to zero within the rate limit. Stop the robot's motion then.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from smrac import _realtime_bound
from smrac._jit import load_numba
from smrac._realtime_bound import (
    BLOCK_GRAVITY,
    BLOCK_TAU,
    BLOCK_TAU_MODEL,
    CLOCK_JUMP,
    EVENT_CAUGHT_UP,
    EVENT_CLAMPED,
    EVENT_FIRST,
    EVENT_HELD,
    EVENT_RATE_LIMITED,
    EVENT_STOPPED,
    EVENTS,
    IO_EVENTS,
    IO_FIXED,
    IO_STATUS,
    IO_STEPS,
    IO_TIME,
    MAX_CATCH_UP,
    OBS_FORCE,
    OBS_STATE,
    STATUS_TEXT,
    observer_parts,
)
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.layout import Layout
from smrac.model import FORCE_TABLE, Arm, Model, Table
from smrac.observer import OBSERVER_GAIN, ROW_R, check_gain
from smrac.step import OK, chain_workspace
from smrac.system import System, build

__all__ = [
    "CLOCK_JUMP",
    "EVENTS",
    "EVENT_CAUGHT_UP",
    "EVENT_CLAMPED",
    "EVENT_FIRST",
    "EVENT_HELD",
    "EVENT_RATE_LIMITED",
    "EVENT_STOPPED",
    "MAX_CATCH_UP",
    "Command",
    "Controller",
    "ForceSource",
    "RobotConventions",
    "observer_gain",
    "uncovered",
]

ForceSource = Literal["sensor", "estimate", "observer"]

#: [N·m/s] libfranka's limit on the commanded torque's rate, kMaxTorqueRate = 1000, less its kLimitEps = 1e-3, as
#: franka::limitRate clamps to: a command ramped at 1000 exactly is judged a discontinuity by rounding.
FRANKA_RATE_LIMIT = 1000.0 - 1e-3
_F64 = np.dtype(np.float64)


@dataclasses.dataclass(frozen=True)
class RobotConventions:
    """What the torque sent to a robot obeys beyond the step's own (module docstring's table).

    Attributes:
        without_gravity: subtract g(q) of the controller's model (a robot that compensates gravity itself).
        rate_limit: |τ̇| bound [N·m/s] against the last command sent; inf: none.
        start_at_zero: the first command is zero (then the rate limit ramps it; it needs a finite one).
        clamp: clip each τ_j to ±torque_limits_j.
        torque_limits: per joint [N·m] (None: the model's τ_max, the URDF's effort).
        force_source: ``"sensor"`` (the human's force, base frame), ``"estimate"`` (libfranka's
            ``O_F_ext_hat_K``: its negative is the human's force) or ``"observer"`` (the momentum observer's).
        observer_gain: K_O [1/s] of the observer (> 0; K_O dt ≤ 1 at the Model's dt, checked by the
            Controller). The certified controller refuses the observer: its certificate covers
            |F_meas − F| ≤ sensor_error, and the observer's error is not bounded by it (docs/franka.md).
    """

    without_gravity: bool = False
    rate_limit: float = FRANKA_RATE_LIMIT
    start_at_zero: bool = True
    clamp: bool = True
    torque_limits: tuple[float, ...] | None = None
    force_source: ForceSource = "sensor"
    observer_gain: float = OBSERVER_GAIN

    def __post_init__(self) -> None:
        if isinstance(self.rate_limit, bool) or not isinstance(self.rate_limit, (int, float)) \
                or not self.rate_limit > 0.0:
            raise ConfigError("rate_limit", self.rate_limit, "must be > 0 N·m/s (inf: none)")
        if self.start_at_zero and not math.isfinite(self.rate_limit):
            raise ConfigError("start_at_zero", True, "needs a finite rate_limit to ramp the first zero command up")
        if self.force_source not in ("sensor", "estimate", "observer"):
            raise ConfigError("force_source", self.force_source, "must be 'sensor', 'estimate' or 'observer'")
        check_gain(self.observer_gain, 0.0)  # > 0; K_O dt <= 1 needs the Model's dt (Controller)
        if self.torque_limits is not None and not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0.0 for v in self.torque_limits):
            raise ConfigError("torque_limits", self.torque_limits, "must be numbers > 0 N·m, one per joint")

    @classmethod
    def franka(cls, force_source: ForceSource = "sensor", observer_gain: float = OBSERVER_GAIN) -> RobotConventions:
        """A Franka's: gravity left to the robot, 1000 N·m/s, a first command of zero, the limits clamped."""
        return cls(without_gravity=True, force_source=force_source, observer_gain=observer_gain)

    @classmethod
    def simulation(cls) -> RobotConventions:
        """None: the step's own torque, as ``smrac run`` applies it to its plant."""
        return cls(rate_limit=math.inf, start_at_zero=False, clamp=False)


@dataclasses.dataclass(frozen=True, eq=False)
class Command:
    """What one :meth:`Controller.update` computed; the same object at every call, overwritten by the next.

    Attributes:
        torque: (n,) the torque to send [N·m], after the robot's conventions.
        model_torque: (n,) the step's torque (what ``smrac run`` applies to its plant) [N·m].
        gravity: (n,) g(q) [N·m] subtracted from it (zeros without ``without_gravity``).
        state: the controller's state vector (smrac.layout), after the call.
        row: the log row of the last step (its prefix is the ``smrac run`` CSV schema).
        force_estimate: (n_axes,) the momentum observer's F̂ = J_v^{+T} r [N], base frame, before the step's
            saturation at F_max (zeros unless ``force_source`` is ``"observer"``).
        residual: (n,) its r ≈ τ_ext [N·m] (zeros likewise).
    """

    torque: NDArray[np.float64]
    model_torque: NDArray[np.float64]
    gravity: NDArray[np.float64]
    state: NDArray[np.float64]
    row: NDArray[np.float64]
    force_estimate: NDArray[np.float64]
    residual: NDArray[np.float64]
    _io: NDArray[np.float64] = dataclasses.field(repr=False)

    @property
    def status(self) -> int:
        """OK (0), a stop of the step (smrac.step.STATUS) or CLOCK_JUMP: latched once not OK."""
        return int(self._io[IO_STATUS])

    @property
    def ok(self) -> bool:
        return self._io[IO_STATUS] == OK

    @property
    def events(self) -> int:
        """This call's EVENT_* bits."""
        return int(self._io[IO_EVENTS])

    @property
    def steps(self) -> int:
        """Steps of dt taken since the start."""
        return int(self._io[IO_STEPS])

    @property
    def time(self) -> float:
        """The robot's time [s]: the summed dt of every call after the first."""
        return float(self._io[IO_TIME])

    def status_text(self) -> str:
        """The status in words ("ok", or what stopped the controller)."""
        return STATUS_TEXT[self.status]

    def event_names(self) -> tuple[str, ...]:
        """This call's events in words."""
        return tuple(text for bit, text in EVENTS.items() if self.events & bit)


class Controller:
    """Any controller on any arm, stepped by the robot: ``command = controller.update(q, dq, force, dt)``.

    Args:
        config: a SimConfig (built here) or a System already built.
        conventions: what the torque sent obeys (:class:`RobotConventions`; default: zero first, ramped at
            1000 N·m/s, clamped at the limits).

    Raises:
        ConfigError: the configuration does not build, ``torque_limits`` is not one per joint, or the observer
            (``force_source = "observer"``) has K_O dt > 1 or runs the certified controller.
    """

    def __init__(self, config: SimConfig | System, conventions: RobotConventions | None = None) -> None:
        self.conventions = conv = RobotConventions() if conventions is None else conventions
        gain = observer_gain(config.config if isinstance(config, System) else config, conv)  # before the build
        system = config if isinstance(config, System) else build(config)
        self.system = system
        self.notes: tuple[str, ...] = uncovered(system, conv)
        m = system.model
        nj, na = m.n_joints, m.n_axes
        limits = m.joint_limits if conv.torque_limits is None else tuple(float(v) for v in conv.torque_limits)
        if len(limits) != nj:
            raise ConfigError("torque_limits", conv.torque_limits, f"needs one per joint ({nj})")
        # the step's own Model, reading the measured force from a one-row table and leaving the arm to the robot
        self.model: Model = m._replace(plant_external=True, force_kind=FORCE_TABLE, force_a=0.0, force_b=0.0)
        self._table: Table = (np.array([0.0, math.inf]), np.zeros((2, na)))
        self._arm: Arm = system.arm.arrays
        self._state = system.initial_state()
        self._out = self._state.copy()
        self.layout: Layout = system.layout
        self._row = np.zeros(len(self.layout.LOG_COLUMNS))
        self._ws = chain_workspace(self.model)
        self._io = np.zeros(IO_FIXED + 3 * nj)
        self._opts = np.array([float(conv.without_gravity), float(conv.rate_limit), float(conv.start_at_zero),
                               float(conv.clamp), -1.0 if conv.force_source == "estimate" else 1.0, gain,
                               *limits])
        self._obs = observer_parts(nj, na)
        self._initial = self._state.copy()
        block = [self._io[IO_FIXED + k * nj:IO_FIXED + (k + 1) * nj] for k in range(3)]
        self.command = Command(torque=block[BLOCK_TAU], model_torque=block[BLOCK_TAU_MODEL],
                               gravity=block[BLOCK_GRAVITY], state=self._state, row=self._row,
                               force_estimate=self._obs[OBS_FORCE][:na], residual=self._obs[OBS_STATE][ROW_R],
                               _io=self._io)
        self.n_joints, self.n_axes = nj, na
        self._checked: tuple[object, object, object] = (None, None, None)  # the last inputs that passed the check
        self._bound, self._entry = _bind(self.model, self._table, self._arm, self._state, self._out, self._row,
                                         self._ws, self._obs, self._io, self._opts, nj)

    def update(self, q: NDArray[np.float64], dq: NDArray[np.float64], force: NDArray[np.float64],
               dt: float) -> Command:
        """One control cycle: the robot's q (n,) [rad], q̇ (n,) [rad/s], the force (≥ n_axes,) [N] (or the
        robot's estimated wrench (6,)) and the time since the last call ``dt`` [s]; returns :attr:`command`,
        overwritten.

        Raises:
            ConfigError: q, q̇ or the force is not a contiguous 1-D float64 array of that length (the compiled
                entry point checks no types: an int64 array would be read as floats, a 2-D one crash it). Each
                array is checked when it first arrives (about 1 µs); the same objects again are not (reshape one
                in place, and the check is yours).
        """
        if q is not self._checked[0] or dq is not self._checked[1] or force is not self._checked[2]:
            n = self.n_joints
            if not (_vector(q, n) and _vector(dq, n) and _vector(force, self.n_axes)):
                raise _bad_input(q, dq, force, n, self.n_axes)
            self._checked = (q, dq, force)
        self._entry(self._bound, q, dq, force, dt)
        return self.command

    def reset(self) -> None:
        """Back to the start: t = 0, the admittance at rest, the next command the first (zero)."""
        self._state[:] = self._initial
        self._io[:] = 0.0
        self._row[:] = 0.0
        self._table[1][:] = 0.0
        for part in self._obs:  # the observer starts again at the next call (r = 0 at its first sample)
            part[...] = 0.0


def uncovered(system: System, conv: RobotConventions) -> tuple[str, ...]:
    """What the robot's conventions do that the certificate of ``system`` does not cover, one line each (none for
    the other controllers, which claim nothing): a rate limit below the commands' own rate bound. The
    certificate's tracking bound (eq. T4) takes the law's torque as applied; a rate limiter applies another one
    wherever the law jumps faster (a step of the force or of ẍ_r in one dt), and nothing bounds the tracking
    error that adds."""
    tracking = system.plan.tracking if system.plan is not None else None
    if tracking is None or not tracking.holds or not conv.rate_limit < tracking.rate_bound:
        return ()
    return (f"not covered: the certified commands may change by up to {tracking.rate_bound:.3g} N·m/s and the "
            f"robot's rate limit of {conv.rate_limit:.4g} N·m/s changes them where they do; the end-effector's "
            f"margin ({tracking.margin * 1e3:.3g} mm) is derived for the law's own torque",)


def observer_gain(config: SimConfig, conv: RobotConventions) -> float:
    """The momentum observer's K_O [1/s] that a Controller of ``config`` under ``conv`` runs: 0 unless
    ``force_source`` is ``"observer"``. ConfigError when K_O dt > 1 at the configuration's dt, or for the certified
    controller, whose certificate does not bound the observer's error (a face checks it before it moves a robot)."""
    if conv.force_source != "observer":
        return 0.0
    if config.controller == "certified":
        raise ConfigError("force_source", "observer", "the certified controller's certificate covers |F_meas − F| <= "
                                                      "sensor_error, and the observer's error (its lag, the model's "
                                                      "error in full) is bounded by nothing it checks")
    return check_gain(conv.observer_gain, float(config.dt))


def _vector(a: object, n: int) -> bool:
    """``a`` is a contiguous 1-D float64 ndarray of at least n entries (what the entry point reads)."""
    return type(a) is np.ndarray and a.dtype is _F64 and a.ndim == 1 and a.shape[0] >= n and a.strides[0] == 8


def _bad_input(q: object, dq: object, force: object, n: int, n_axes: int) -> ConfigError:
    for name, value, length in (("q", q, n), ("dq", dq, n), ("force", force, n_axes)):
        if not _vector(value, length):
            described = f"{type(value).__name__} {getattr(value, 'dtype', '')} {getattr(value, 'shape', '')}"
            return ConfigError(name, described.strip(), f"must be a contiguous 1-D float64 array of {length} or more")
    raise AssertionError("no bad input")


def _bind(m: Model, table: Table, arm: Arm, s: NDArray[np.float64], out: NDArray[np.float64],
          row: NDArray[np.float64], ws: tuple, obs: tuple, io: NDArray[np.float64], opts: NDArray[np.float64],
          n: int) -> tuple[Any, Any]:
    """The parts bound in one numba struct (smrac._realtime_bound), and the compiled entry point of its update,
    compiled or loaded here by a call on a copy (the controller's own arrays stay untouched). Calling the entry
    point unboxes the struct and three arrays and runs, without the dispatcher's type resolution."""
    load_numba()
    trial = _realtime_bound.bind(m, (table[0].copy(), table[1].copy()), arm, s.copy(), out.copy(), row.copy(),
                                 chain_workspace(m), tuple(part.copy() for part in obs), io.copy(), opts)
    args = (np.zeros(n), np.zeros(n), np.zeros(6), 0.0)
    _realtime_bound.update(trial, *args)
    bound = _realtime_bound.bind(m, table, arm, s, out, row, ws, obs, io, opts)
    dispatcher = _realtime_bound.update
    sig = tuple(dispatcher.typeof_pyval(a) for a in (bound, *args))
    return bound, dispatcher.overloads[sig].entry_point  # type: ignore[attr-defined]
