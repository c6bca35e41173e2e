"""``smrac franka --robot HOST``: any controller on a Franka arm (or franka-sim) through pylibfranka, at 1 kHz.

The controller is :class:`smrac.realtime_controller.Controller` with a Franka's conventions (gravity left
to the robot, |τ̇| ≤ 1000 N·m/s from a first command of zero, the torque limits clamped). Each cycle:
``readOnce`` (the state and the time since the last read, the robot's clock), ``update``, ``writeOnce``.

- **Where:** by default x_d is the end-effector's position where the robot stands, and the posture task's
  rest its joint angles; the certificate (for ``certified``) is computed for that box before the first torque,
  and a configuration it refuses is refused (one line, exit 2). ``--move-home`` first brings the arm to the
  Panda's ready posture by the robot's own joint position control (a cosine ramp), then stops there.
- **From rest only:** the joints must move slower than ``--rest-speed`` over 50 ms before torque control.
- **The force:** the robot's estimate ``O_F_ext_hat_K`` (the default, ``--force-source estimate``), our
  momentum observer's (``--force-source observer``, gain ``--observer-gain``: from q, q̇, the torque sent plus
  the g(q) the robot adds, and the controller's model; the certified controller refuses it), or a recorded
  human force (``--force-from FILE.csv``, columns t, f_x, f_y[, f_z], held, zero after the last), fed as the
  F/T sensor's.
- **The collision reflex:** its thresholds (``--collision-torque``, ``--collision-force``; libfranka's examples'
  by default) are set before control: a contact the robot estimates above them is a reflex, and a stop.
- **Stops:** ``--duration`` by the robot's clock, Ctrl-C or SIGTERM, a stop of the controller (its safety
  monitor, a clock jump), or any exception (a reflex, a lost connection): the last command carries
  ``motion_finished``, and one line says why. ``automatic_error_recovery`` runs only with ``--recover``.
- **The log:** ``--out FILE.csv``, one row per cycle in the ``smrac run`` CSV schema (after missed cycles, the
  last step's row); ``tau`` is the controller's command, ``tau_applied`` what the joints get: the torque sent
  (rate-limited, clamped) plus the g(q) the robot adds; with the observer, ``f`` is its F̂ (saturated at F_max, as
  the controller reads it).

pylibfranka is the optional extra ``franka`` (``pip install -e '.[franka]'``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import signal
import sys
import time
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from smrac.cli._flags import add_config_arguments, config_from_args
from smrac.errors import ConfigError
from smrac.observer import OBSERVER_GAIN

if TYPE_CHECKING:
    from smrac.realtime_controller import ForceSource

__all__ = ["add_franka_arguments", "cmd_franka"]

INSTALL_HINT = "pip install -e '.[franka]'"
#: [s] --stall-at's stall: 60 cycles, beyond the 20 lost in a row after which a Franka aborts the motion.
_STALL_S = 0.06
#: Exit status of a run that a stop ended early (a reflex, a safety stop, a lost connection).
EXIT_STOPPED = 1
#: --force-source's choices (--force-from makes the force the sensor's).
FORCE_SOURCES = ("estimate", "observer")
#: [N·m] the collision reflex's thresholds per joint, and [N, N, N, N·m, N·m, N·m] its Cartesian ones, that
#: ``setCollisionBehavior`` is given before torque control (lower = upper): libfranka's examples' values. A contact
#: the robot estimates above them stops the motion (a reflex: ``smrac franka`` then stops, in one line).
COLLISION_TORQUE = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
COLLISION_FORCE = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)


def add_franka_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", required=True, metavar="HOST", help="the robot's (or franka-sim's) address")
    p.add_argument("--duration", type=float, default=10.0, help="run time by the robot's clock [s] (10)")
    p.add_argument("--out", metavar="FILE.csv", help="write every cycle in the smrac run CSV schema")
    p.add_argument("--force-from", metavar="FILE.csv", help="a recorded human force fed as the F/T sensor's "
                                                            "(default: --force-source)")
    p.add_argument("--force-source", choices=FORCE_SOURCES, default=None,
                   help="the human force without --force-from: the robot's estimate O_F_ext_hat_K (estimate, "
                        "the default) or the momentum observer's from the joints (observer; not with certified)")
    p.add_argument("--observer-gain", type=float, default=OBSERVER_GAIN, metavar="K_O",
                   help=f"the momentum observer's gain [1/s] ({OBSERVER_GAIN:g}: a time constant of "
                        f"{1e3 / OBSERVER_GAIN:g} ms; K_O dt <= 1)")
    p.add_argument("--move-home", action="store_true", help="first move to the ready posture (joint position "
                                                            "control), then start from rest there")
    p.add_argument("--rest-speed", type=float, default=0.01,
                   help="the largest joint speed over 50 ms that counts as rest [rad/s] (0.01)")
    p.add_argument("--recover", action="store_true", help="run automatic_error_recovery before starting")
    p.add_argument("--stall-at", type=float, default=None, metavar="T",
                   help="for tests: stall the loop once for 60 ms at T s of the robot's clock (libfranka's "
                        "communication_constraints_violation reflex follows on a robot that enforces them)")
    p.add_argument("--ignore-realtime", action="store_true",
                   help="connect with RealtimeConfig.kIgnore (a kernel without PREEMPT_RT; franka-sim)")
    p.add_argument("--collision-torque", type=float, nargs=7, default=COLLISION_TORQUE, metavar="N·m",
                   help="the robot's collision reflex thresholds per joint, set before control "
                        f"({' '.join(f'{v:g}' for v in COLLISION_TORQUE)}: libfranka's examples')")
    p.add_argument("--collision-force", type=float, nargs=6, default=COLLISION_FORCE, metavar="N|N·m",
                   help="its Cartesian thresholds, force then moment "
                        f"({' '.join(f'{v:g}' for v in COLLISION_FORCE)})")
    add_config_arguments(p)


def _load_pylibfranka(host: str) -> Any:
    try:
        import pylibfranka
    except ImportError as exc:
        raise ConfigError("robot", host, f"needs the pylibfranka package: {INSTALL_HINT}") from exc
    return pylibfranka


class _StopRequest:
    """SIGINT and SIGTERM set a flag that the loop reads once a cycle. On exit the handlers are restored, and so
    is the calling thread's scheduling: libfranka raises it to SCHED_FIFO at priority 99 wherever it may (as
    root, with kIgnore too), and a process that went on (a test's worker) ran everything it started after,
    browsers included, at real-time priority, starving the machine."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._saved: dict[int, Any] = {}
        self._scheduling: tuple[int, Any] | None = None

    def __enter__(self) -> _StopRequest:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._saved[sig] = signal.signal(sig, self._handle)
        if hasattr(os, "sched_getscheduler"):
            self._scheduling = (os.sched_getscheduler(0), os.sched_getparam(0))
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.reason = f"stopped by {signal.Signals(signum).name}"

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)
        if self._scheduling is not None:
            with contextlib.suppress(OSError):  # lowering one's own priority is always allowed; if not, leave it
                os.sched_setscheduler(0, *self._scheduling)


def _move_home(franka: Any, robot: Any, home: NDArray[np.float64], stop: _StopRequest, seconds: float = 4.0,
               settle: float = 3.0) -> None:
    """A cosine ramp in joint space from where the robot stands to ``home``, by its joint position control, then
    ``home`` held until the arm is at rest (|q̇| < 1e-3 rad/s) or ``settle`` s more have passed. An arm already
    within 1e-3 rad of ``home`` is not moved (no motion is started)."""
    if float(np.abs(np.asarray(robot.read_once().q) - home).max()) < 1e-3:
        return
    control = robot.start_joint_position_control(franka.ControllerMode.JointImpedance)
    state, duration = control.readOnce()
    start, elapsed = np.asarray(state.q, dtype=np.float64), 0.0
    while True:
        elapsed += duration.to_sec()
        s = min(elapsed / seconds, 1.0)
        command = franka.JointPositions((start + (home - start) * 0.5 * (1.0 - math.cos(math.pi * s))).tolist())
        at_rest = s >= 1.0 and float(np.abs(np.asarray(state.dq)).max()) < 1e-3
        if at_rest or elapsed >= seconds + settle or stop.reason is not None:
            command.motion_finished = True
            control.writeOnce(command)
            return
        control.writeOnce(command)
        state, duration = control.readOnce()


def _at_rest(robot: Any, window: float = 0.05) -> tuple[NDArray[np.float64], float]:
    """The joint angles (7,) [rad] and the largest joint speed [rad/s] over ``window`` s of the robot's clock:
    the displacement over the window, not the reported q̇, which a simulator's idle hold can make chatter
    about a still pose (franka-sim's: ±1 rad/s from one state to the next, the angles still to 1e-4 rad)."""
    first = robot.read_once()
    start, t0 = np.asarray(first.q, dtype=np.float64), first.time.to_sec()
    while True:
        time.sleep(0.005)
        state = robot.read_once()
        elapsed = state.time.to_sec() - t0
        if elapsed >= window:
            q = np.ascontiguousarray(state.q, dtype=np.float64)
            return q, float(np.abs(q - start).max()) / elapsed


def _given_config(args: argparse.Namespace) -> Any:
    """The SimConfig of the flags and --config, on the Panda unless an arm is given."""
    return config_from_args(args, **({} if args.arm else {"arm": "panda"}))


def _configured(args: argparse.Namespace, q: NDArray[np.float64]) -> Any:
    """The run's SimConfig: x_d where the end-effector stands and the posture's rest at q, unless given."""
    from smrac.arm_models import arm_chain
    from smrac.robot.dynamics import forward_kinematics

    config = _given_config(args)
    chain = arm_chain(config)
    if chain is None or chain.n != 7:
        raise ConfigError("arm", config.arm, "a Franka arm has 7 joints: use --arm panda or a 7-joint --urdf")
    changes: dict[str, Any] = {}
    if args.x_d is None:
        p, _ = forward_kinematics(chain, q)
        changes["x_d"] = tuple(float(v) for v in p)
    if args.posture is None:
        changes["posture"] = tuple(float(v) for v in q)
    return dataclasses.replace(config, **changes)


def cmd_franka(args: argparse.Namespace) -> int:
    franka = _load_pylibfranka(args.robot)
    from smrac.csv_log import read_force_csv, write_csv
    from smrac.realtime_controller import Controller, RobotConventions, observer_gain

    if not args.duration > 0.0:
        raise ConfigError("duration", args.duration, "must be > 0 s")
    source = _force_source(args)
    conventions = RobotConventions.franka(source, observer_gain=args.observer_gain)
    observer_gain(_given_config(args), conventions)  # before connecting: a bad gain, or certified with the observer
    torque_limits, force_limits = _collision_thresholds(args)
    realtime = franka.RealtimeConfig.kIgnore if args.ignore_realtime else franka.RealtimeConfig.kEnforce
    with _StopRequest() as stop:
        try:
            robot = franka.Robot(args.robot, realtime)
        except Exception as exc:
            raise ConfigError("robot", args.robot, f"cannot connect ({_one_line(exc)})") from exc
        if args.recover:
            robot.automatic_error_recovery()
        robot.set_collision_behavior(torque_limits, torque_limits, force_limits, force_limits)
        if args.move_home:
            from smrac.robot.catalog import resolve_arm

            home = resolve_arm("panda").home
            assert home is not None
            try:
                _move_home(franka, robot, np.asarray(home, dtype=np.float64), stop)
            except Exception as exc:  # a reflex (20 lost cycles of a loaded machine), a lost connection: one line
                print(f"smrac franka: stopped during the move home: {_one_line(exc)}", file=sys.stderr)
                return EXIT_STOPPED
        q, speed = _at_rest(robot)
        for _ in range(60 if args.move_home else 20):  # up to 3 s for the arm to settle after the move, else 1 s
            if speed <= args.rest_speed:
                break
            q, speed = _at_rest(robot)
        if speed > args.rest_speed:
            raise ConfigError("rest_speed", args.rest_speed, f"the robot is moving (its joints at up to {speed:.3g} "
                                                            "rad/s over 50 ms): torque control starts from rest only")
        config = _configured(args, q)
        sensor = read_force_csv(args.force_from) if args.force_from else None
        controller = Controller(config, conventions)
        for note in controller.notes:
            print(f"smrac franka: note: {note}")
        if sensor is None and config.controller == "certified":  # an assumption nothing here can check: say so
            print(f"smrac franka: note: the certificate assumes the force read is within sensor_error = "
                  f"{config.sensor_error:g} N of the human's; the robot's estimate O_F_ext_hat_K is not checked "
                  "against that")
        lay, dt = controller.layout, controller.system.model.dt
        applied = lay.columns("tau_applied")
        log = np.zeros((int(args.duration / dt) + 16, len(lay.CSV_COLUMNS)))
        cycles, reason, failed = 0, f"done: {args.duration:g} s", False
        f, dq = np.zeros(6), np.zeros(7)
        if stop.reason is not None:  # Ctrl-C or SIGTERM while the controller was built: no torque at all
            print(f"smrac franka: {stop.reason} before torque control started")
            return 0
        control = robot.start_torque_control()
        try:
            while True:
                state, duration = control.readOnce()
                q[:] = state.q
                dq[:] = state.dq
                if sensor is not None:
                    _held_force(sensor.t, sensor.f, controller.command.time + duration.to_sec(), f)
                elif source == "estimate":
                    f[:] = state.O_F_ext_hat_K  # the observer reads none
                command = controller.update(q, dq, f, duration.to_sec())
                if args.stall_at is not None and command.time >= args.stall_at:
                    args.stall_at = None
                    time.sleep(_STALL_S)
                if cycles < log.shape[0]:
                    log[cycles] = command.row[: log.shape[1]]
                    log[cycles, applied] = command.torque + command.gravity  # what the joints get: sent, plus g
                cycles += 1
                torques = franka.Torques(command.torque.tolist())
                if not command.ok:
                    reason, failed = f"stopped: {command.status_text()}", True
                elif stop.reason is not None:
                    reason = stop.reason
                elif command.time >= args.duration:
                    pass
                else:
                    control.writeOnce(torques)
                    continue
                torques.motion_finished = True
                control.writeOnce(torques)
                break
        except Exception as exc:  # a reflex, a lost connection: finish the motion if the robot still listens
            reason, failed = f"stopped: {_one_line(exc)}", True
            try:
                finish = franka.Torques([0.0] * 7)
                finish.motion_finished = True
                control.writeOnce(finish)
            except Exception:
                pass
    if args.out:
        write_csv(args.out, log[: min(cycles, log.shape[0])], layout=lay)
    print(f"smrac franka: {reason} after {cycles} cycles ({controller.command.time:.3f} s by the robot's clock, "
          f"{controller.command.steps} steps)", file=sys.stderr if failed else sys.stdout)
    return EXIT_STOPPED if failed else 0


def _collision_thresholds(args: argparse.Namespace) -> tuple[list[float], list[float]]:
    """The collision thresholds given, checked: each finite and > 0 (ConfigError naming the flag otherwise)."""
    for name, values in (("collision_torque", args.collision_torque), ("collision_force", args.collision_force)):
        if not all(math.isfinite(v) and v > 0.0 for v in values):
            raise ConfigError(name, tuple(values), "must be finite and > 0, each")
    return [float(v) for v in args.collision_torque], [float(v) for v in args.collision_force]


def _force_source(args: argparse.Namespace) -> ForceSource:
    """What the controller reads as the human force: "sensor" (--force-from), else --force-source ("estimate")."""
    if args.force_from and args.force_source is not None:
        raise ConfigError("force_source", args.force_source, "--force-from feeds a recorded force as the F/T "
                                                             "sensor's: give one of the two")
    if args.force_from:
        return "sensor"
    return "observer" if args.force_source == "observer" else "estimate"


def _held_force(t: NDArray[np.float64], f: NDArray[np.float64], now: float, out: NDArray[np.float64]) -> None:
    """The recorded force at ``now`` [s]: sample k held on [t_k, t_k+1), zero after the last."""
    k = int(np.searchsorted(t, now, side="right")) - 1
    out[:] = 0.0
    if 0 <= k < t.shape[0] - 1:
        out[: f.shape[1]] = f[k]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."
