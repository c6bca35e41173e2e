"""franka-sim serving an arm made from its URDF, on 127.0.0.1, that a human force can push, and that need not be
the controller's model: ``smrac franka-sim`` runs this file with franka-sim's own interpreter.

franka-sim (1.1.7) pins numpy 1.26.4 and mujoco < 3.3, which this project's mujoco >= 4.1 excludes, so this file
runs in an interpreter of its own and imports nothing of smrac: only the standard library, numpy, mujoco and
franka_sim. It changes four things of franka-sim's and nothing else of its protocol or its limits:

- **The arm** is the URDF's (its MJCF made here: visuals and collisions dropped, joints other than
  ``--joints`` welded, a rotor inertia ``--armature`` on each joint), bodies named as in the URDF.
- **The robot differs from the model** where asked: every link's mass and inertia times ``--mass-scale``
  (franka-sim's gravity compensation covers them, as a Franka's own model covers its links), joint damping
  ``--damping`` and Coulomb friction ``--friction``, and a payload, a point mass ``--payload`` kg at
  ``--payload-com`` (m, in the end-effector's frame) on the end-effector, whose weight nothing compensates
  (a tool not declared to the robot).
- **Where it starts:** ``--initial-q`` (seven angles; franka-sim's own otherwise), held by its idle hold.
- **Its clock** (``--clock lockstep``, the default): the physics takes one 1 ms step per state published, just
  before the state goes out (after franka-sim's own account of the cycle, which may extrapolate a missed one),
  so that a state's ``message_id`` is its physics' time, as on a robot. franka-sim's own (``--clock wall``) paces
  the physics to the wall clock in a thread of its own; on a loaded machine its states then go out slower than
  its physics, and two or more steps pass between states that libfranka reports 1 ms apart. With lockstep the
  sim runs slower than real time where the machine cannot keep up, and no client is told a wrong duration.
- **A human force** ``--force-from FILE.csv`` (t, f_x, f_y[, f_z] [s, N], each row held until the next, zero
  after the last) pushes the end-effector's origin, base frame, through MuJoCo's ``xfrc_applied``. The file is
  read at each start of torque control (so the push can change between two runs of a client), its clock starts
  at that first physics step, and it stops with torque control: then the force is zero at once. A file that
  cannot be read then pushes nothing, and says so on stderr.

It binds to 127.0.0.1 (franka-sim's default is every interface): anyone who can reach the port can drive
the arm.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

#: The address served: this machine only.
HOST = "127.0.0.1"


def make_mjcf(urdf: str, out: str, joints: list[str], armature: float, mass_scale: float, damping: float,
              friction: float, ee_frame: str, payload: float, payload_com: list[float]) -> None:
    """The arm's MJCF from its URDF, into ``out``, as the module docstring says (mujoco's own URDF import)."""
    import mujoco

    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for e in link.findall("visual") + link.findall("collision"):
            link.remove(e)
    keep = set(joints)
    for joint in root.findall("joint"):
        if joint.get("type") != "fixed" and joint.get("name") not in keep:
            joint.set("type", "fixed")
            for e in joint.findall("mimic") + joint.findall("limit") + joint.findall("axis"):
                joint.remove(e)
    spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    spec.compiler.fusestatic = False
    for j in spec.joints:
        j.armature, j.damping, j.frictionloss = armature, damping, friction
    for body in spec.bodies:
        body.mass = body.mass * mass_scale
        body.inertia = [v * mass_scale for v in body.inertia]
    if payload > 0.0:
        ee = spec.find_body(ee_frame)
        if ee is None:
            raise SystemExit(f"franka-sim: error: ee_frame = {ee_frame!r}: no such body in {urdf}")
        mass = ee.add_body()
        mass.name, mass.pos, mass.mass = "smrac_payload", list(payload_com), payload
        mass.inertia = [1e-6, 1e-6, 1e-6]  # a point mass (MuJoCo wants an inertia > 0)
        mass.explicitinertial = True
    spec.compile()
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(spec.to_xml())


def read_table(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), f (n, 3)) of a force CSV, or no push (an empty table) where it is not one: a header ``t, f_x,
    f_y[, f_z]``, t from 0 strictly increasing, every value finite (``smrac franka-sim`` checks the file as every
    command does before this runs; this is the check of a file changed since)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [row for row in csv.reader(fh) if row]
        header = [v.strip() for v in rows[0]]
        if header[:3] != ["t", "f_x", "f_y"] or header[3:] not in ([], ["f_z"]):
            raise ValueError(f"its header is {','.join(header)}, not t,f_x,f_y[,f_z]")
        data = np.array([[float(v) for v in row] for row in rows[1:]]).reshape(-1, len(header))
        t = data[:, 0]
        if not np.all(np.isfinite(data)) or t.shape[0] == 0 or t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
            raise ValueError("t must start at 0 and increase, every value finite")
    except (OSError, ValueError, IndexError) as exc:
        print(f"franka-sim: force-from = {path!r}: {exc}: no push", file=sys.stderr, flush=True)
        return np.zeros(0), np.zeros((0, 3))
    f = np.zeros((t.shape[0], 3))
    f[:, : data.shape[1] - 1] = data[:, 1:]
    return t, f


class Push:
    """The human force on the end-effector body, applied at every physics step under torque control."""

    def __init__(self, path: str, ee_frame: str) -> None:
        self.path, self.ee_frame = path, ee_frame
        self.t, self.f = np.zeros(0), np.zeros((0, 3))
        self.t0: float | None = None
        self.body = -1

    def bind(self, sim: object) -> None:
        import mujoco

        self.body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, self.ee_frame)  # type: ignore[attr-defined]
        if self.body < 0:
            raise SystemExit(f"franka-sim: error: ee_frame = {self.ee_frame!r}: no such body")

    def apply(self, sim: object, torque_mode: bool) -> None:
        data = sim.data  # type: ignore[attr-defined]
        data.xfrc_applied[self.body] = 0.0
        if not torque_mode:
            self.t0 = None
            return
        if self.t0 is None:  # torque control starts: the push as the file now says, from now
            self.t0 = float(data.time)
            self.t, self.f = read_table(self.path)
        k = int(np.searchsorted(self.t, data.time - self.t0, side="right")) - 1
        if 0 <= k < self.t.shape[0] - 1:
            force = self.f[k]
            # xfrc_applied acts at the body's centre of mass: the moment of the force about it, applied at the origin
            data.xfrc_applied[self.body, :3] = force
            data.xfrc_applied[self.body, 3:] = np.cross(data.xpos[self.body] - data.xipos[self.body], force)


def _lockstep(sim_class: Any, server_class: Any) -> None:
    """The physics stepped once per published state, on the thread that publishes it (the module docstring)."""
    account = server_class._account_for_communication_cycle

    def run_simulation(self: object) -> None:  # the main thread only waits; mjData stays with one thread
        while self.running:  # type: ignore[attr-defined]
            time.sleep(0.05)

    def _account_for_communication_cycle(self: object) -> None:
        account(self)  # the cycle closed: a missed command's extrapolation is already at the physics
        sim = self.physics_sim  # type: ignore[attr-defined]
        sim.step(1)
        owned = self._server_owned_state_fields  # type: ignore[attr-defined]
        self.robot_state.state.update({k: v for k, v in sim.get_robot_state().items()  # type: ignore[attr-defined]
                                       if k not in owned})

    sim_class.run_simulation = run_simulation
    server_class._account_for_communication_cycle = _account_for_communication_cycle


def _interrupted(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def serve(args: argparse.Namespace) -> None:
    import logging
    import signal

    # SIGINT and SIGTERM both stop the server cleanly (a background job starts with SIGINT ignored)
    signal.signal(signal.SIGINT, _interrupted)
    signal.signal(signal.SIGTERM, _interrupted)

    import mujoco
    from franka_sim import FrankaSimServer, mujoco_franka_sim
    from franka_sim.control_modes import ControlMode

    work = tempfile.mkdtemp(prefix="smrac-franka-sim-")
    mjcf = os.path.join(work, "arm.xml")
    make_mjcf(args.urdf, mjcf, args.joints, args.armature, args.mass_scale, args.damping, args.friction,
              args.ee_frame, args.payload, args.payload_com)
    os.environ["FR3_MJCF"] = mjcf
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("numba").setLevel(logging.WARNING)
    push = Push(args.force_from, args.ee_frame) if args.force_from else None
    if args.initial_q is not None:  # where the arm starts: franka-sim's ARM_INITIAL_Q, set in place before it is read
        mujoco_franka_sim.ARM_INITIAL_Q[:] = args.initial_q
    sim_class = mujoco_franka_sim.MujocoFrankaSim
    initialize, apply_control = sim_class.initialize_simulation, sim_class._apply_control

    def initialize_simulation(self: object) -> None:
        initialize(self)
        if args.payload > 0.0:  # its weight is not compensated: a tool not declared to the robot
            self.model.body_gravcomp[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY,  # type: ignore[attr-defined]
                                                       "smrac_payload")] = 0.0
        if push is not None:
            push.bind(self)

    def _apply_control(self: object) -> None:
        apply_control(self)
        if push is not None:
            push.apply(self, self.control_mode == ControlMode.TORQUE)  # type: ignore[attr-defined]

    sim_class.initialize_simulation = initialize_simulation
    sim_class._apply_control = _apply_control
    if args.clock == "lockstep":
        _lockstep(sim_class, FrankaSimServer)
    print(f"smrac franka-sim: {args.urdf} on {HOST}:{args.port}" + (f", pushed by {args.force_from}" if push else ""),
          flush=True)
    server = FrankaSimServer(host=HOST, port=args.port, enable_vis=False, enable_gripper=False, physics="mujoco",
                             enforce_comm_constraints=True, enforce_motion_limits=True)
    try:
        server.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="franka-sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--urdf", required=True)
    p.add_argument("--ee-frame", required=True)
    p.add_argument("--joints", nargs="+", required=True, help="the arm's joints (the others welded)")
    p.add_argument("--port", type=int, default=1337)
    p.add_argument("--armature", type=float, default=0.1)
    p.add_argument("--mass-scale", type=float, default=1.0)
    p.add_argument("--damping", type=float, default=0.0)
    p.add_argument("--friction", type=float, default=0.0)
    p.add_argument("--payload", type=float, default=0.0)
    p.add_argument("--payload-com", type=float, nargs=3, default=[0.0, 0.0, 0.0])
    p.add_argument("--force-from")
    p.add_argument("--clock", choices=("lockstep", "wall"), default="lockstep")
    p.add_argument("--initial-q", type=float, nargs=7, default=None, help="the joint angles it starts at [rad]")
    return p


if __name__ == "__main__":
    serve(build_parser().parse_args(sys.argv[1:]))
