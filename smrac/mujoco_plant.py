"""MuJoCo as an independent plant (``--plant mujoco``): the controller runs its own model, MuJoCo moves the arm.

MuJoCo compiles the same URDF with its own parser, and steps it with its own RK4 integrator, joints,
rotor inertia (``armature``), viscous ``damping``, dry friction (``frictionloss``, a constraint, where our
plant regularises Coulomb friction) and motor actuators whose ``ctrlrange`` is the torque limits. The
payload is a point-mass body at the end-effector; ``plant_mass_scale`` scales every link's mass and
inertia. The human force acts at link 2's centre of mass, its tip, through ``xfrc_applied``.

Each step the compiled step (:func:`smrac.step.step`, with ``Model.plant_external``) computes the
admittance and the torque the actuators apply and leaves the arm where it is; :meth:`MujocoPlant.advance`
then moves it one ``mj_step``. With every mismatch off the two plants agree to rounding
(``tests/test_mujoco_plant.py``).
"""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from smrac.errors import ConfigError

if TYPE_CHECKING:
    from smrac.system import System

__all__ = ["INSTALL_HINT", "MujocoPlant", "load_mujoco"]

INSTALL_HINT = "pip install -e '.[mujoco]'"
#: The inertia given to the payload's point mass [kg m²]: MuJoCo needs a positive one.
_POINT_INERTIA = 1e-12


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
        cfg, m = system.config, system.model
        from smrac.urdf import DEFAULT_URDF

        path = pathlib.Path(cfg.urdf) if cfg.urdf else DEFAULT_URDF
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as exc:  # mujoco raises ValueError with its parser's message
            raise ConfigError("urdf", str(path), f"MuJoCo cannot compile it ({exc})") from exc
        spec.option.timestep = float(m.dt)
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
        spec.option.gravity = (0.0, -float(m.g), 0.0)  # the paper's vertical plane: g along −y
        assert system.arm is not None, "build() runs MuJoCo for the two-link arm only"
        names = list(system.arm.joint_names)
        joints = {j.name: j for j in spec.joints}
        for name, limit in zip(names, m.tau_max, strict=True):
            joint = joints[name]
            joint.armature = float(m.armature)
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
        scale = float(cfg.plant_mass_scale)
        for body in spec.bodies:
            if body.mass > 0.0:
                body.mass = body.mass * scale
                body.inertia = np.asarray(body.inertia) * scale
        if cfg.payload > 0.0:  # a point mass at the end-effector frame
            spec.body(system.arm.ee_link).add_body(name="payload", pos=[0.0, 0.0, 0.0], mass=float(cfg.payload),
                                                   inertia=[_POINT_INERTIA] * 3)
        try:
            self.model = spec.compile()
        except Exception as exc:
            raise ConfigError("urdf", str(path), f"MuJoCo cannot compile it ({exc})") from exc
        self.data = mujoco.MjData(self.model)
        self._tip = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "link2")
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
        self._force[0], self._force[1] = force[0], force[1]
        self._mj.mj_step(self.model, d)
        return d.qpos[self._qpos].copy(), d.qvel[self._qvel].copy()


def _as_slice(indices: list[int]) -> slice | list[int]:
    """Consecutive indices as a slice (a view, not a copy), else the list."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return indices
