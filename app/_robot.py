"""The arm the scene draws: its URDF with mesh files found, and the loop's q mapped onto the URDF's joints.

The loop's ``q`` holds the moving joints of the chain from the base to the end-effector
(:attr:`smrac.robot.chain.Chain.joint_names`, in order); the URDF may actuate more (the
Panda's gripper finger). :meth:`ArmVisual.configuration` places each of the chain's angles
on its URDF joint and leaves the others at zero, which is where the chain reader takes
off-path branches to be (its fingers closed).

Meshes: ``package://NAME/...`` URIs are looked up in the arm's package folders
(:attr:`smrac.robot.catalog.ArmSource.package_dirs`), anything else as yourdfpy's
``filename_handler_magic`` finds it beside the URDF. When a visual mesh cannot be found, or
is a COLLADA (``.dae``) file and ``pycollada`` is not installed, the collision meshes are drawn
instead, in one grey; :attr:`ArmVisual.geometry` says which was drawn.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import pathlib
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import yourdfpy

__all__ = ["COLLISION_GREY", "ArmVisual", "Geometry", "dashboard_arm", "load_arm_visual", "resolve_mesh"]

Geometry = Literal["visual", "collision"]
COLLISION_GREY = (0.78, 0.79, 0.82)  # RGB in [0, 1]: collision meshes carry no material
PACKAGE = "package://"


def resolve_mesh(fname: str, urdf_dir: pathlib.Path, package_dirs: Sequence[pathlib.Path]) -> str:
    """The file a URDF's mesh ``fname`` names: ``package://`` in ``package_dirs`` first, else beside the URDF.

    (``fname``: yourdfpy calls its filename handler with that keyword.)
    """
    if fname.startswith(PACKAGE):
        rest = fname[len(PACKAGE):]
        for folder in package_dirs:
            candidate = pathlib.Path(folder) / rest
            if candidate.is_file():
                return str(candidate)
    return str(yourdfpy.filename_handler_magic(fname, dir=str(urdf_dir)))


def _visuals_loadable(urdf: yourdfpy.URDF, handler: functools.partial[str]) -> bool:
    """Whether every visual mesh of ``urdf`` exists and can be read here (``.dae`` needs pycollada)."""
    collada = importlib.util.find_spec("collada") is not None
    for link in urdf.robot.links:
        for visual in link.visuals:
            mesh = visual.geometry.mesh if visual.geometry is not None else None
            if mesh is None:
                continue
            path = pathlib.Path(handler(fname=mesh.filename))
            if not path.is_file() or (path.suffix.lower() == ".dae" and not collada):
                return False
    return True


@dataclasses.dataclass(frozen=True, eq=False)
class ArmVisual:
    """A loaded URDF for :class:`viser.extras.ViserUrdf`, and how the loop's q maps onto it.

    Attributes:
        urdf: the URDF, its visual (or collision) meshes loaded.
        geometry: which meshes were loaded: ``"visual"`` or ``"collision"``.
        index: (n_urdf,) for each actuated URDF joint, the index in the loop's q of its angle, or −1.
    """

    urdf: yourdfpy.URDF
    geometry: Geometry
    index: npt.NDArray[np.int64]

    def configuration(self, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The URDF's actuated configuration (n_urdf,) for the loop's q (n_joints,) [rad or m]."""
        q = np.asarray(q, dtype=np.float64)
        full = np.zeros(len(self.index))
        moved = self.index >= 0
        full[moved] = q[self.index[moved]]
        return full


def load_arm_visual(urdf_path: pathlib.Path, package_dirs: Sequence[pathlib.Path] = (),
                    joint_names: Sequence[str] | None = None) -> ArmVisual:
    """Load ``urdf_path`` with its meshes for display.

    Args:
        urdf_path: the URDF file.
        package_dirs: folders that ``package://`` URIs are resolved against.
        joint_names: the loop's joints, in q order (a chain's ``joint_names``); None: the URDF's actuated
            joints in their own order (the two-link arm).
    """
    urdf_path = pathlib.Path(urdf_path)
    handler = functools.partial(resolve_mesh, urdf_dir=urdf_path.parent, package_dirs=tuple(package_dirs))
    bare = yourdfpy.URDF.load(str(urdf_path), filename_handler=handler, build_scene_graph=False,
                              load_meshes=False)
    geometry: Geometry = "visual" if _visuals_loadable(bare, handler) else "collision"
    visual = geometry == "visual"
    urdf = yourdfpy.URDF.load(str(urdf_path), filename_handler=handler, build_scene_graph=visual,
                              load_meshes=visual, build_collision_scene_graph=not visual,
                              load_collision_meshes=not visual)
    actuated = list(urdf.actuated_joint_names)
    if joint_names is None:
        index = np.arange(len(actuated), dtype=np.int64)
    else:
        where = {name: k for k, name in enumerate(joint_names)}
        index = np.array([where.get(name, -1) for name in actuated], dtype=np.int64)
    return ArmVisual(urdf, geometry, index)


def dashboard_arm(system: Any) -> pathlib.Path | ArmVisual:
    """What the scene draws for a ``smrac.system.System``: the two-link's URDF file as it is (primitives,
    loaded by ViserUrdf), or a chain's :class:`ArmVisual`, its meshes found in the named arm's package folders."""
    from smrac.robot.catalog import resolve_arm
    from smrac.urdf import DEFAULT_URDF

    config = system.config
    if system.chain is None:
        return pathlib.Path(config.urdf) if config.urdf else DEFAULT_URDF
    package_dirs = resolve_arm(config.arm).package_dirs if config.arm else ()
    return load_arm_visual(system.chain.path, package_dirs, system.chain.joint_names)


_MOVING = ("revolute", "continuous", "prismatic")


def joint_transform(joint: yourdfpy.Joint, value: float) -> npt.NDArray[np.float64]:
    """T_parent_child (4, 4) of a URDF ``joint`` at ``value`` [rad or m]: its origin, then its motion (as
    yourdfpy's ``_forward_kinematics_joint``: a rotation about ``axis`` or a translation along it)."""
    import trimesh.transformations as tra

    origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
    if joint.type == "prismatic":
        return origin @ tra.translation_matrix(value * np.asarray(joint.axis, dtype=np.float64))
    if joint.type in ("revolute", "continuous"):
        return origin @ tra.rotation_matrix(float(value), joint.axis)
    return origin


def moving_joint_values(urdf: yourdfpy.URDF, configuration: npt.NDArray[np.float64]) -> dict[str, float]:
    """Each moving joint's value for the actuated ``configuration``, mimic joints included."""
    actuated = list(urdf.actuated_joint_names)
    values: dict[str, float] = {}
    for name, joint in urdf.joint_map.items():
        if joint.type not in _MOVING:
            continue
        if joint.mimic is not None:
            leader = float(configuration[actuated.index(joint.mimic.joint)]) if joint.mimic.joint in actuated else 0.0
            values[name] = leader * joint.mimic.multiplier + joint.mimic.offset
        else:
            values[name] = float(configuration[actuated.index(name)])
    return values
