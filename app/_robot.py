"""The arm the scene draws: its URDF with mesh files found, and the loop's q mapped onto the URDF's joints.

The loop's ``q`` holds the moving joints of the chain from the base to the end-effector
(:attr:`smrac.robot.chain.Chain.joint_names`, in order); the URDF may actuate more (the
Panda's gripper finger). :meth:`ArmVisual.configuration` places each of the chain's angles
on its URDF joint and leaves the others at zero, which is where the chain reader takes
off-path branches to be (its fingers closed).

Meshes (:mod:`smrac.robot.meshes`): a mesh file is read only from inside the URDF's folder or the arm's
package folders (:attr:`smrac.robot.catalog.ArmSource.package_dirs`), symlinks and ``..`` resolved first;
``package://../..``, ``file://`` and absolute paths elsewhere are refused unread. The file is parsed with
the same reader as ``smrac run`` (:func:`smrac.urdf.parse_xml`: no external entity is read, an entity
bomb is refused), so the dashboard draws every arm a run accepts. Whatever cannot be drawn is drawn as a
plain shape (:data:`PLAIN_RADIUS` sphere), said in one line (:attr:`ArmVisual.notes`):

- a visual mesh refused, missing or unreadable here (a COLLADA ``.dae`` without ``pycollada``): the
  collision geometry is drawn instead, in one grey (:attr:`ArmVisual.geometry` says which), and a link
  with visuals and no collision gets a plain shape;
- a collision mesh refused or missing, an unknown or empty ``<geometry>``, a primitive with a size that
  is not a positive finite number: a plain shape in its place;
- a file yourdfpy fails on all the same (a broken mesh file, a colour it cannot convert, a joint limit
  it reads where the run's reader does not): drawn bare, every mesh plain and no material or limit;
- a ``<mimic>`` that names no moving joint of the URDF, or sits on one of the loop's own joints (which
  the loop moves independently): dropped, so that the joint follows q.
"""

from __future__ import annotations

import dataclasses
import logging
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import yourdfpy

from app._drawable import PLAIN_RADIUS, Geometry, bare, drawable, lxml_root, notes_line
from smrac.errors import UrdfError
from smrac.robot import meshes
from smrac.text import printable
from smrac.urdf import parse_xml

__all__ = ["COLLISION_GREY", "PLAIN_RADIUS", "ArmVisual", "Geometry", "dashboard_arm", "load_arm_visual",
           "resolve_mesh"]

COLLISION_GREY = (0.78, 0.79, 0.82)  # RGB in [0, 1]: collision meshes carry no material


def resolve_mesh(fname: str, urdf_dir: pathlib.Path, package_dirs: Sequence[pathlib.Path]) -> str:
    """The file a URDF's mesh ``fname`` names, inside the URDF's folder or a package folder, else ``""``
    (which yourdfpy takes for a missing file: it draws nothing and reads nothing).

    The filename handler yourdfpy calls (with that keyword); :func:`load_arm_visual` has already replaced
    each mesh it keeps by its resolved file, so this is the second check, not the search.
    """
    try:
        return str(meshes.resolve_mesh(fname, urdf_dir, package_dirs))
    except UrdfError:
        return ""


@dataclasses.dataclass(frozen=True, eq=False)
class ArmVisual:
    """A loaded URDF for :class:`viser.extras.ViserUrdf`, and how the loop's q maps onto it.

    Attributes:
        urdf: the URDF, its visual (or collision) meshes loaded.
        geometry: which meshes were loaded: ``"visual"`` or ``"collision"``.
        index: (n_urdf,) for each actuated URDF joint, the index in the loop's q of its angle, or −1.
        notes: what is drawn other than the URDF says (a plain shape, a mimic dropped), one entry each.
    """

    urdf: yourdfpy.URDF
    geometry: Geometry
    index: npt.NDArray[np.int64]
    notes: tuple[str, ...] = ()

    def configuration(self, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The URDF's actuated configuration (n_urdf,) for the loop's q (n_joints,) [rad or m]."""
        q = np.asarray(q, dtype=np.float64)
        full = np.zeros(len(self.index))
        moved = self.index >= 0
        full[moved] = q[self.index[moved]]
        return full

    @property
    def terminal_line(self) -> str | None:
        """The one line the terminal shows about how the arm is drawn, or None when it is drawn as given."""
        return notes_line(self.notes, self.geometry)


def load_arm_visual(urdf_path: pathlib.Path, package_dirs: Sequence[pathlib.Path] = (),
                    joint_names: Sequence[str] | None = None) -> ArmVisual:
    """Load ``urdf_path`` with its meshes for display; whatever cannot be drawn is drawn plain (module doc).

    Args:
        urdf_path: the URDF file.
        package_dirs: folders that ``package://`` URIs are resolved against.
        joint_names: the loop's joints, in q order (a chain's ``joint_names``); None: the URDF's actuated
            joints in their own order (the two-link arm).

    Raises:
        UrdfError: the file cannot be read or parsed (as ``smrac run`` says it).
    """
    urdf_path = pathlib.Path(urdf_path)
    root, geometry, notes = drawable(parse_xml(urdf_path), urdf_path.parent, package_dirs, joint_names)

    def handler(fname: str) -> str:  # yourdfpy calls it with fname=
        return resolve_mesh(fname, urdf_path.parent, tuple(package_dirs))

    try:
        urdf = _load(root, geometry, handler)
    except UrdfError:
        raise
    except Exception as exc:  # a broken mesh file, a colour or a number yourdfpy fails on: draw it bare
        logging.getLogger(__name__).debug("yourdfpy failed on %s", urdf_path, exc_info=True)
        notes.append(f"yourdfpy cannot load it as given ({type(exc).__name__}: {printable(exc)}); every mesh "
                     "drawn plain, without materials")
        try:
            urdf = _load(bare(root), geometry, handler)
        except Exception as again:  # what yourdfpy refuses that the run's reader accepts
            raise UrdfError("urdf", str(urdf_path), f"cannot be drawn ({type(again).__name__}: "
                            f"{printable(again)})") from again
    actuated = list(urdf.actuated_joint_names)
    if joint_names is None:
        index = np.arange(len(actuated), dtype=np.int64)
    else:
        where = {name: k for k, name in enumerate(joint_names)}
        index = np.array([where.get(name, -1) for name in actuated], dtype=np.int64)
    return ArmVisual(urdf, geometry, index, tuple(notes))


def _load(root: Any, geometry: Geometry, handler: Any) -> yourdfpy.URDF:
    """yourdfpy's URDF of the drawable ``root``, its ``geometry`` meshes loaded (yourdfpy's own parser of
    the element, ``URDF._parse_robot``: the file itself was read by :func:`smrac.urdf.parse_xml`)."""
    visual = geometry == "visual"
    robot = yourdfpy.URDF._parse_robot(xml_element=lxml_root(root))
    return yourdfpy.URDF(robot=robot, filename_handler=handler, build_scene_graph=visual, load_meshes=visual,
                         build_collision_scene_graph=not visual, load_collision_meshes=not visual)


def dashboard_arm(system: Any) -> ArmVisual:
    """What the scene draws for a ``smrac.system.System``: its URDF loaded for display, the two-link's
    (primitives) as a chain's, a named arm's meshes found in its package folders."""
    from smrac.robot.catalog import resolve_arm

    config, arm = system.config, system.arm
    package_dirs = resolve_arm(config.arm).package_dirs if config.arm else ()
    return load_arm_visual(arm.urdf, package_dirs, arm.joint_names)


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
