"""MuJoCo as an independent plant (``--plant mujoco``): the controller runs its own model, MuJoCo moves the arm.

MuJoCo compiles the same URDF with its own parser, and steps it with its own RK4 integrator, joints,
rotor inertia (``armature``), viscous ``damping``, dry friction (``frictionloss``, a constraint, where our
plant regularises Coulomb friction) and motor actuators whose ``ctrlrange`` is the torque limits. The
payload is a point-mass body at ``payload_com`` in the end-effector frame; ``plant_mass_scale`` scales every
link's mass and inertia. One builder serves every arm, the two-link's URDF too (:mod:`smrac.robot.arms`: its
joints, the rest welded): the human force acts at the end-effector point, through ``xfrc_applied`` on a body
whose centre of mass is that point, and gravity is the arm's (``System.arm.gravity``).

Each step the compiled step (:func:`smrac.step.step`, with ``Model.plant_external``) computes the
admittance and the torque the actuators apply and leaves the arm where it is; :meth:`MujocoPlant.advance`
then moves it one ``mj_step``. With every mismatch off the two plants agree to rounding
(``tests/test_mujoco_plant.py``).
"""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING, Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError

if TYPE_CHECKING:
    from smrac.config import SimConfig
    from smrac.system import System

__all__ = ["INSTALL_HINT", "MujocoPlant", "load_mujoco"]

INSTALL_HINT = "pip install -e '.[mujoco]'"
#: The inertia given to the payload's point mass [kg m²]: MuJoCo needs a positive one.
_POINT_INERTIA = 1e-12
#: The body, at a chain's end-effector frame, that the human force acts on (and the payload's mass).
_FORCE_BODY = "smrac_ee_point"


def load_mujoco() -> Any:
    """The ``mujoco`` module, or ConfigError (field ``plant``) naming the extra to install."""
    try:
        import mujoco
    except ImportError as exc:
        raise ConfigError("plant", "mujoco", f"needs the mujoco package: {INSTALL_HINT}") from exc
    return mujoco


class MujocoPlant:
    """The arm of ``system`` as a MuJoCo model, stepped at the system's dt.

    Raises:
        ConfigError: mujoco is not installed, or it cannot compile the URDF.
    """

    def __init__(self, system: System) -> None:
        mujoco = load_mujoco()
        self._mj = mujoco
        self.model, tip, names = _arm_model(mujoco, system)
        self.data = mujoco.MjData(self.model)
        self._tip = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, tip)
        ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        self._qpos = _as_slice([int(self.model.jnt_qposadr[i]) for i in ids])
        self._qvel = _as_slice([int(self.model.jnt_dofadr[i]) for i in ids])
        self._force = self.data.xfrc_applied[self._tip]  # a view: written in place each step

    def advance(self, q: NDArray[np.float64], qd: NDArray[np.float64], tau: NDArray[np.float64],
                force: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        # (about 40 µs a step on this machine, 33 µs of it mj_step: four stages of MuJoCo's pipeline)
        """One step from (q, q̇) under the actuators' command τ and the human force F at the tip."""
        d = self.data
        d.qpos[self._qpos] = q
        d.qvel[self._qvel] = qd
        d.ctrl[:] = tau
        self._force[: len(force)] = force  # (f_x, f_y) or (f_x, f_y, f_z)
        self._mj.mj_step(self.model, d)
        return d.qpos[self._qpos].copy(), d.qvel[self._qvel].copy()


def _arm_model(mujoco: Any, system: System) -> tuple[Any, str, list[str]]:
    """The arm (the two-link's URDF too) as MuJoCo compiles its URDF: (model, the body the force acts on, joints).

    The URDF loses its visual and collision elements (no mesh is loaded, no contact can arise) and keeps
    its static bodies apart (``fusestatic`` off), so that the end-effector frame stays a body. Every joint
    off the base→ee path (the Panda's fingers) is deleted, which welds its bodies where the joint is at
    zero, as the chain lumps them; so are the equalities that couple such joints (a finger mimic).
    """
    chain, cfg = system.arm.chain, system.config
    root = ElementTree.parse(chain.path).getroot()
    for link in root.findall("link"):
        for e in link.findall("visual") + link.findall("collision"):
            link.remove(e)
    try:
        spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
    except Exception as exc:  # mujoco raises ValueError with its parser's message
        raise ConfigError("urdf", str(chain.path), f"MuJoCo cannot compile it ({exc})") from exc
    spec.compiler.fusestatic = False
    spec.option.timestep = float(system.model.dt)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.gravity = tuple(float(v) for v in system.arm.gravity)  # the arm's own, as our plant's
    names = list(chain.joint_names)
    for joint in list(spec.joints):
        if joint.name not in names:
            spec.delete(joint)
    for equality in list(spec.equalities):
        spec.delete(equality)
    _joints_and_motors(mujoco, spec, names, system, chain.rotor)
    if float(cfg.tool_mass) > 0.0:  # the known tool, a point mass in the ee frame: part of the arm, scaled with it
        tool = [float(v) for v in cfg.tool_com] + [0.0] * (3 - len(cfg.tool_com))
        spec.body(chain.ee_frame).add_body(name="tool", pos=tool, ipos=[0.0, 0.0, 0.0], mass=float(cfg.tool_mass),
                                           inertia=[_POINT_INERTIA] * 3, explicitinertial=True)
    scale = float(cfg.plant_mass_scale)
    for body in spec.bodies:  # the mass and the inertia tensor, given in full or about principal axes
        if body.mass > 0.0:
            body.mass = body.mass * scale
            body.inertia = np.asarray(body.inertia) * scale
            if np.all(np.isfinite(body.fullinertia)):
                body.fullinertia = np.asarray(body.fullinertia) * scale
    # The force acts at the end-effector point: MuJoCo applies xfrc_applied at a body's centre of mass, so
    # it goes on a body whose centre of mass is the ee frame's origin, at every stage of RK4 (where our
    # plant takes J_v(q)ᵀ F). That body is the payload's point mass when it sits at the ee point, else massless,
    # and the payload a body of its own at payload_com in the ee frame.
    payload, offset = float(cfg.payload), _offset(cfg)
    at_point = payload if not any(offset) else 0.0
    spec.body(chain.ee_frame).add_body(name=_FORCE_BODY, pos=[0.0, 0.0, 0.0], ipos=[0.0, 0.0, 0.0],
                                       mass=at_point, inertia=[_POINT_INERTIA if at_point > 0.0 else 0.0] * 3,
                                       explicitinertial=True)
    if payload > 0.0 and any(offset):
        spec.body(chain.ee_frame).add_body(name="payload", pos=offset, ipos=[0.0, 0.0, 0.0], mass=payload,
                                           inertia=[_POINT_INERTIA] * 3, explicitinertial=True)
    return _compiled(spec, chain.path), _FORCE_BODY, names


def _offset(cfg: SimConfig) -> list[float]:
    """The payload's centre of mass in the end-effector frame [m], as 3 numbers (``payload_com``'s z is 0 when
    it gives 2)."""
    offset = [float(v) for v in cfg.payload_com]
    return offset + [0.0] * (3 - len(offset))


def _joints_and_motors(mujoco: Any, spec: Any, names: list[str], system: System, rotor: Any) -> None:
    """The plant's armature (the chain's known ``rotor`` inertias plus the unknown ``armature``), damping and
    friction on each of ``names``, no joint stops, and a motor on each whose ctrlrange is the torque limit (none
    where it is inf)."""
    m = system.model
    joints = {j.name: j for j in spec.joints}
    for name, limit, known in zip(names, m.joint_limits, rotor, strict=True):
        joint = joints[name]
        joint.armature = float(m.armature) + float(known)
        joint.damping = np.array([float(m.damping), 0.0, 0.0])  # linear damping only
        joint.frictionloss = float(m.friction)
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE  # the model has no joint stops either
        actuator = spec.add_actuator()
        actuator.name = f"motor_{name}"
        actuator.target = name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        if np.isfinite(limit):
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.ctrlrange = np.array([-float(limit), float(limit)])
        else:
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _compiled(spec: Any, path: pathlib.Path) -> Any:
    try:
        return spec.compile()
    except Exception as exc:
        raise ConfigError("urdf", str(path), f"MuJoCo cannot compile it ({exc})") from exc


def _as_slice(indices: list[int]) -> slice | list[int]:
    """Consecutive indices as a slice (a view, not a copy), else the list."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return indices
