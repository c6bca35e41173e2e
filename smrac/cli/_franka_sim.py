"""``smrac franka-sim``: a simulated Franka that a human force can push, and that need not be the model.

franka-sim (libfranka's own network protocol, MuJoCo inside) serving the arm made from its URDF (``--arm
panda`` or a 7-joint ``--urdf``), offline, on 127.0.0.1:1337, with communication constraints and motion
limits enforced, until Ctrl-C. ``smrac franka --robot 127.0.0.1 --ignore-realtime`` then drives it.

- ``--force-from FILE.csv`` pushes the end-effector (t, f_x, f_y[, f_z], held, zero after the last row), read
  again at each start of torque control (change it between runs), its clock starting then. The robot's own
  estimate stays zero, as franka-sim's always is: the push reaches a controller only through the joints.
- ``--mass-scale``, ``--damping``, ``--friction``, ``--payload`` (with ``--payload-com``) make the robot differ
  from the controller's model: heavier links (their weight compensated by the robot, as a Franka's own model
  does), joint damping and Coulomb friction, and a tool whose weight nothing compensates.
- ``--start-at home`` (the default): the arm starts at the catalogued ready posture, so that ``smrac franka``
  needs no ``--move-home`` (a 1 kHz joint-position loop in Python, which a loaded machine can make miss the 20
  cycles after which the robot aborts); ``--start-at sim``: franka-sim's own start.
- ``--armature`` [kg m²]: the rotor inertia of each joint (0.1, MuJoCo Menagerie's Panda's; franka-sim's idle
  hold is unstable on the bare links), which ``smrac franka --rotor-inertia`` tells the controller's model.
- ``--clock lockstep`` (the default): one physics step per state sent, so a state's time is its physics', as on
  a robot; ``--clock wall``: franka-sim's own, physics paced to the wall clock in a thread of its own, which a
  loaded machine makes take two steps or more between states reported 1 ms apart (docs/franka.md).

franka-sim pins numpy 1.26.4 and mujoco < 3.3 (this project needs mujoco >= 4.1): it runs in an interpreter of
its own, ``--python`` or ``$FRANKA_SIM_PYTHON`` (a venv with ``pip install franka-sim==1.1.7``), or this one if
it has franka_sim. The server is :mod:`smrac._franka_sim_server`, run as a file by that interpreter.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import signal
import subprocess
import sys

from smrac.errors import ConfigError

__all__ = ["INSTALL_HINT", "SERVER", "add_franka_sim_arguments", "cmd_franka_sim", "server_arguments", "sim_python"]

INSTALL_HINT = "python -m venv /tmp/franka-sim && /tmp/franka-sim/bin/pip install franka-sim==1.1.7"
SERVER = pathlib.Path(__file__).resolve().parents[1] / "_franka_sim_server.py"
#: libfranka connects to port 1337 only: the port served.
FCI_PORT = 1337


def add_franka_sim_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arm", default="panda", help="a catalogued arm with 7 joints (panda)")
    p.add_argument("--urdf", help="a 7-joint URDF instead (with --ee-frame)")
    p.add_argument("--ee-frame", help="the URDF's end-effector link")
    p.add_argument("--force-from", metavar="FILE.csv", help="push the end-effector: columns t, f_x, f_y[, f_z] "
                                                            "[s, N], from the start of torque control")
    p.add_argument("--mass-scale", type=float, default=1.0, help="every link's mass and inertia times this (1)")
    p.add_argument("--payload", type=float, default=0.0, help="a point mass on the end-effector, its weight "
                                                              "not compensated [kg] (0)")
    p.add_argument("--payload-com", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                   help="where, in the end-effector's frame [m] (0 0 0)")
    p.add_argument("--damping", type=float, default=0.0, help="viscous damping of each joint [N·m·s/rad] (0)")
    p.add_argument("--friction", type=float, default=0.0, help="Coulomb friction of each joint [N·m] (0)")
    p.add_argument("--armature", type=float, default=0.1, help="rotor inertia of each joint [kg·m²] (0.1)")
    p.add_argument("--start-at", choices=("home", "sim"), default="home",
                   help="where the arm starts: the catalogued arm's ready posture (home, the default) or "
                        "franka-sim's own (sim), from which smrac franka needs --move-home")
    p.add_argument("--clock", choices=("lockstep", "wall"), default="lockstep",
                   help="one physics step per state sent (lockstep, the default: a state's time is its physics', as "
                        "on a robot) or franka-sim's own physics paced to the wall clock (wall)")
    p.add_argument("--python", help="franka-sim's interpreter (default: $FRANKA_SIM_PYTHON, or this one)")


def sim_python(given: str | None = None) -> str:
    """franka-sim's interpreter: ``given``, else $FRANKA_SIM_PYTHON, else this one if it imports franka_sim;
    ConfigError (field ``python``) naming the install command otherwise."""
    python = given or os.environ.get("FRANKA_SIM_PYTHON")
    if python is None:
        probe = subprocess.run([sys.executable, "-c", "import franka_sim"], capture_output=True)
        if probe.returncode == 0:
            return sys.executable
        raise ConfigError("python", sys.executable, f"has no franka_sim: install it in a venv of its own "
                                                    f"({INSTALL_HINT}) and pass --python or set FRANKA_SIM_PYTHON")
    try:
        probe = subprocess.run([python, "-c", "import franka_sim, mujoco"], capture_output=True)
    except OSError as exc:  # no such file, not executable
        raise ConfigError("python", python, f"cannot run it ({exc.strerror}): {INSTALL_HINT}") from None
    if probe.returncode != 0:
        raise ConfigError("python", python, f"cannot import franka_sim and mujoco ({INSTALL_HINT})")
    return python


def server_arguments(args: argparse.Namespace) -> list[str]:
    """The server's arguments (but ``--force-from``), checked here (ConfigError, one line, the first bad one)."""
    from smrac.robot.catalog import resolve_arm
    from smrac.robot.chain import load_chain

    for name, value, low in (("mass_scale", args.mass_scale, 0.0), ("payload", args.payload, -1.0),
                             ("damping", args.damping, -1.0), ("friction", args.friction, -1.0),
                             ("armature", args.armature, -1.0)):
        if not (math.isfinite(value) and value > low) or (low < 0.0 and value < 0.0):
            raise ConfigError(name, value, "must be a finite number > 0" if low == 0.0 else "must be finite, >= 0")
    if not all(math.isfinite(v) for v in args.payload_com):
        raise ConfigError("payload_com", tuple(args.payload_com), "must be finite [m]")
    home = None
    if args.urdf:
        if not args.ee_frame:
            raise ConfigError("ee_frame", None, "a --urdf arm needs --ee-frame, its end-effector link")
        urdf, ee = pathlib.Path(args.urdf), args.ee_frame
        if args.start_at == "home":
            raise ConfigError("start_at", "home", "a --urdf arm has no catalogued ready posture: give --start-at sim")
    else:
        source = resolve_arm(args.arm)
        urdf, ee, home = source.urdf, source.ee_frame, source.home
    chain = load_chain(urdf, ee)
    if chain.n != 7:
        raise ConfigError("arm", str(urdf), f"has {chain.n} joints up to {ee}: a Franka arm has 7")
    return ["--urdf", str(urdf), "--ee-frame", ee, "--joints", *chain.joint_names,
               "--port", str(FCI_PORT), "--armature", repr(args.armature), "--mass-scale", repr(args.mass_scale),
               "--damping", repr(args.damping), "--friction", repr(args.friction), "--payload", repr(args.payload),
               "--payload-com", *(repr(float(v)) for v in args.payload_com), "--clock", args.clock,
               *(["--initial-q", *(repr(float(v)) for v in home)] if args.start_at == "home" and home else [])]


def cmd_franka_sim(args: argparse.Namespace) -> int:
    arguments = server_arguments(args)
    if args.force_from:  # checked as every command reads one; the server reads it again at each torque start
        from smrac.csv_log import read_force_csv

        read_force_csv(args.force_from)
        arguments += ["--force-from", str(pathlib.Path(args.force_from).resolve())]
    command = [sim_python(args.python), str(SERVER), *arguments]
    proc = subprocess.Popen(command)  # in this process group: a terminal's Ctrl-C reaches both

    def forward(signum: int, frame: object) -> None:  # SIGTERM (or SIGINT, in the background) to this process:
        proc.send_signal(signal.SIGTERM)               # the server stops too, cleanly

    saved = signal.signal(signal.SIGTERM, forward)
    saved_int = signal.signal(signal.SIGINT, forward) if signal.getsignal(signal.SIGINT) == signal.SIG_IGN else None
    try:
        while True:
            try:
                code = proc.wait()
                break
            except KeyboardInterrupt:  # a terminal's Ctrl-C: the server got its own and shuts down
                continue
    finally:
        signal.signal(signal.SIGTERM, saved)
        if saved_int is not None:
            signal.signal(signal.SIGINT, saved_int)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return 0 if code in (0, -signal.SIGINT, 130) else 1
