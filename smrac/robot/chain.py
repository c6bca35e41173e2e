"""Read a serial arm from its URDF: the moving joints from a base link to an end-effector link.

The file is read with the standard library's XML parser; no mesh is loaded and nothing heavier than numpy
is imported (:mod:`smrac.urdf` says why). The result is a :class:`Chain`: for the ``n`` moving joints
from ``base_frame`` to ``ee_frame``, contiguous arrays that the compiled kernels of
:mod:`smrac.robot.dynamics` take as they are (:attr:`Chain.arrays`).

Conventions (the URDF's own):
    - A joint's frame is its child link's frame: ``T_child = T_parent · T_origin · T_motion(q)``, with
      ``T_origin = (R = Rz(y) Ry(p) Rx(r), xyz)`` from ``<origin xyz rpy>`` and ``T_motion`` a rotation
      by ``q`` about ``<axis>`` (revolute, continuous) or a translation by ``q`` along it (prismatic).
      The axis is normalised; it is ``1 0 0`` when absent.
    - Fixed joints are folded into the transforms of the moving joints around them: ``origin_R/p[i]``
      go from moving joint ``i − 1``'s frame (the base frame for ``i = 0``) to joint ``i``'s frame at
      ``q_i = 0``, and ``ee_R/p`` from the last moving joint's frame to the end-effector's.
    - Body ``i`` is everything joint ``i`` moves and joint ``i + 1`` does not: its child link, the links
      rigidly attached to it, and every branch off the base→ee path that hangs from it (a gripper's
      fingers, say), taken rigid at its joints' zero. Their inertias are lumped into one (parallel-axis
      theorem) about the body's centre of mass, in joint ``i``'s frame. Links rigidly attached to the
      base, and branches hanging from it, carry no load and are ignored.

Every error a file can cause is a one-line :class:`~smrac.errors.UrdfError` (a ConfigError) naming the
field (``urdf``, ``ee_frame`` or ``base_frame``) and its value.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import TypeAlias
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from smrac.errors import UrdfError
from smrac.urdf import parse_xml

__all__ = ["PRISMATIC", "REVOLUTE", "Chain", "ChainArrays", "load_chain"]

REVOLUTE = 0  #: ``Chain.jtype`` of a revolute or continuous joint
PRISMATIC = 1  #: ``Chain.jtype`` of a prismatic joint

FloatArray: TypeAlias = NDArray[np.float64]
IntArray: TypeAlias = NDArray[np.int64]
#: What the kernels take: (jtype, axis, origin_R, origin_p, mass, com, inertia, ee_R, ee_p).
ChainArrays: TypeAlias = tuple[
    IntArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray
]

_MOVING = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
_REFUSED = ("floating", "planar")
_FEW = 8  # how many link names an error lists


@dataclasses.dataclass(frozen=True, eq=False)
class Chain:
    """The moving joints of a serial arm, base first, as read by :func:`load_chain`. Arrays are read-only.

    Attributes:
        jtype: (n,) int64, 0 revolute/continuous, 1 prismatic.
        axis: (n, 3) unit joint axis, in the joint's frame.
        origin_R, origin_p: (n, 3, 3), (n, 3) the fixed transform from the previous moving joint's frame
            (the base frame for joint 0) to this joint's frame at q = 0, fixed joints folded in [m].
        mass: (n,) body i's mass [kg].
        com: (n, 3) body i's centre of mass in joint i's frame [m].
        inertia: (n, 3, 3) body i's rotational inertia about its centre of mass, joint i's axes [kg m²].
        ee_R, ee_p: (3, 3), (3,) the transform from the last moving joint's frame to the ee frame [m].
        lower, upper: (n,) position limits [rad or m]; ±inf for continuous joints.
        velocity, effort: (n,) limits [rad/s or m/s], [N m or N]; inf where the URDF gives none.
        damping, friction: (n,) ``<dynamics>`` coefficients; 0 where absent.
        name: the robot's name; joint_names: the n moving joints; ee_frame, base_frame: link names.
        path: the URDF read.
    """

    jtype: IntArray
    axis: FloatArray
    origin_R: FloatArray
    origin_p: FloatArray
    mass: FloatArray
    com: FloatArray
    inertia: FloatArray
    ee_R: FloatArray
    ee_p: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    effort: FloatArray
    damping: FloatArray
    friction: FloatArray
    name: str
    joint_names: tuple[str, ...]
    ee_frame: str
    base_frame: str
    path: pathlib.Path

    @property
    def n(self) -> int:
        """The number of moving joints."""
        return len(self.joint_names)

    @property
    def arrays(self) -> ChainArrays:
        """The tuple the kernels of :mod:`smrac.robot.dynamics` take, in their order."""
        return (self.jtype, self.axis, self.origin_R, self.origin_p, self.mass, self.com, self.inertia,
                self.ee_R, self.ee_p)


# --- reading numbers and transforms --------------------------------------------------------------------


def _numbers(where: str, e: ElementTree.Element, attribute: str, default: str, count: int) -> FloatArray:
    """``count`` finite floats from ``e``'s ``attribute`` (``default`` when absent), or UrdfError naming it."""
    text = e.get(attribute, default)
    words = text.replace(",", " ").split()
    try:
        values = np.array([float(w) for w in words], dtype=np.float64)
    except ValueError:
        raise _RefusedError(f"{where} <{e.tag} {attribute}={text!r}>: not a number") from None
    if values.shape != (count,):
        raise _RefusedError(f"{where} <{e.tag} {attribute}={text!r}>: needs {count} number{'s' * (count > 1)}")
    if not np.all(np.isfinite(values)):
        raise _RefusedError(f"{where} <{e.tag} {attribute}={text!r}>: not a finite number")
    return values


def _number(where: str, e: ElementTree.Element | None, attribute: str, default: float) -> float:
    if e is None or e.get(attribute) is None:
        return default
    return float(_numbers(where, e, attribute, "", 1)[0])


def _rpy(r: float, p: float, y: float) -> FloatArray:
    """R = Rz(y) Ry(p) Rx(r), the URDF convention."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _origin(where: str, e: ElementTree.Element | None) -> tuple[FloatArray, FloatArray]:
    """(R, p) of an ``<origin>`` (identity when absent)."""
    if e is None:
        return np.eye(3), np.zeros(3)
    xyz = _numbers(where, e, "xyz", "0 0 0", 3)
    rpy = _numbers(where, e, "rpy", "0 0 0", 3)
    return _rpy(*rpy), xyz


class _RefusedError(Exception):
    """What is wrong with the file, to become UrdfError("urdf", path, reason)."""


# --- the tree ------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    R: FloatArray
    p: FloatArray
    element: ElementTree.Element


@dataclasses.dataclass(frozen=True)
class _Inertial:
    mass: float
    com: FloatArray  # in the link's frame
    inertia: FloatArray  # about the com, in the link's frame


def _read_joint(e: ElementTree.Element) -> _Joint:
    name = e.get("name")
    if name is None:
        raise _RefusedError("a <joint> has no name")
    kind = e.get("type", "")
    parent, child = e.find("parent"), e.find("child")
    if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
        raise _RefusedError(f"joint {name!r} needs <parent link> and <child link>")
    R, p = _origin(f"joint {name!r}", e.find("origin"))
    return _Joint(name, kind, str(parent.get("link")), str(child.get("link")), R, p, e)


def _read_inertial(name: str, e: ElementTree.Element | None) -> _Inertial | None:
    if e is None:
        return None
    where = f"link {name!r}"
    mass_e = e.find("mass")
    if mass_e is None or mass_e.get("value") is None:
        raise _RefusedError(f"{where} <inertial> has no <mass value>")
    mass = _number(where, mass_e, "value", 0.0)
    if mass < 0.0:
        raise _RefusedError(f"{where} <mass value={mass_e.get('value')!r}>: must not be negative")
    R, com = _origin(where, e.find("origin"))
    I_e = e.find("inertia")
    I = np.zeros((3, 3))
    if I_e is not None:
        xx, xy, xz, yy, yz, zz = (_number(where, I_e, k, 0.0) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
        I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return _Inertial(mass, com, R @ I @ R.T)


def _parse(path: pathlib.Path) -> ElementTree.Element:
    root = parse_xml(path)
    if root.tag != "robot":
        raise UrdfError("urdf", str(path), f"is not a URDF (its root element is <{root.tag}>, not <robot>)")
    return root


def _listed(names: list[str]) -> str:
    shown = ", ".join(repr(n) for n in names[:_FEW])
    return shown + (f" and {len(names) - _FEW} more" if len(names) > _FEW else "")


def load_chain(path: str | pathlib.Path, ee_frame: str | None = None, base_frame: str | None = None) -> Chain:
    """Read the serial chain from ``base_frame`` (default: the root link) to ``ee_frame`` (default: the tip).

    Args:
        path: the URDF file.
        ee_frame: the end-effector link; by default the last link of the tree, which must then not branch.
        base_frame: the link the arm is fixed to; by default the tree's root.

    Raises:
        UrdfError: the file is missing, a directory or malformed XML; a number is unparsable or not
            finite; two links share a name; a link has two parents (a closed loop); a frame does not exist
            or the ee is not below the base; the tree branches before its tip and no ee_frame is given; a
            joint is floating, planar or of no known type; no moving joint lies between base and ee; a
            moving link has no ``<inertial>``.
    """
    path = pathlib.Path(path)
    root = _parse(path)
    try:
        return _chain(root, path, ee_frame, base_frame)
    except _RefusedError as exc:
        raise UrdfError("urdf", str(path), str(exc)) from None


def _chain(root: ElementTree.Element, path: pathlib.Path, ee_frame: str | None, base_frame: str | None) -> Chain:
    link_elements: dict[str, ElementTree.Element] = {}
    for e in root.findall("link"):
        name = e.get("name")
        if name is None or name in link_elements:
            raise _RefusedError("has a <link> without a name" if name is None else f"has two links named {name!r}")
        link_elements[name] = e
    links = list(link_elements)
    joints = [_read_joint(e) for e in root.findall("joint")]
    parent_of: dict[str, _Joint] = {}
    children: dict[str, list[_Joint]] = {name: [] for name in links}
    for joint in joints:
        for end in (joint.parent, joint.child):
            if end not in link_elements:
                raise _RefusedError(f"joint {joint.name!r} names link {end!r}, which is not a <link>")
        if joint.child in parent_of:
            raise _RefusedError(f"link {joint.child!r} has two parents ({parent_of[joint.child].name!r} and "
                                f"{joint.name!r}): a closed loop, not a serial chain")
        parent_of[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise _RefusedError(f"has {len(roots)} root links ({_listed(roots)}), needs one" if roots
                            else "has no root link: its joints form a loop")

    for field, frame in (("base_frame", base_frame), ("ee_frame", ee_frame)):
        if frame is not None and frame not in link_elements:
            raise UrdfError(field, frame, f"no such link in {path} (links: {_listed(links)})")
    base = roots[0] if base_frame is None else base_frame
    if ee_frame is None:
        ee = base
        while children[ee]:
            if len(children[ee]) > 1:
                raise _RefusedError(f"branches at link {ee!r} (into {_listed([j.child for j in children[ee]])}) "
                                    "before its tip: name the end-effector link with ee_frame")
            ee = children[ee][0].child
    else:
        ee = ee_frame

    path_joints: list[_Joint] = []  # base → ee
    link = ee
    while link != base:
        if link not in parent_of:
            raise UrdfError("ee_frame", ee, f"is not below base_frame {base!r} in {path}")
        path_joints.append(parent_of[link])
        link = parent_of[link].parent
    path_joints.reverse()
    for joint in path_joints:
        _check_kind(joint)
    moving = [j for j in path_joints if j.kind in _MOVING]
    if not moving:
        raise _RefusedError(f"has no moving joint between base_frame {base!r} and ee_frame {ee!r}")

    # Each moving joint's transform from the previous moving joint's frame, fixed joints folded in.
    n = len(moving)
    origin_R, origin_p = np.empty((n, 3, 3)), np.empty((n, 3))
    R, p = np.eye(3), np.zeros(3)
    i = 0
    for joint in path_joints:
        R, p = R @ joint.R, R @ joint.p + p
        if joint.kind in _MOVING:
            origin_R[i], origin_p[i] = R, p
            R, p = np.eye(3), np.zeros(3)
            i += 1
    ee_R, ee_p = R, p

    # Body i: every link joint i moves and joint i + 1 does not, with its transform from joint i's frame.
    on_path = {j.name for j in path_joints}
    mass, com, inertia = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for i, joint in enumerate(moving):
        parts = _body(joint.child, children, on_path, moving[i + 1] if i + 1 < n else None)
        inertials = [(_read_inertial(name, link_elements[name].find("inertial")), R, p) for name, R, p in parts]
        first = inertials[0][0]
        if first is None:
            raise _RefusedError(f"moving link {joint.child!r} (joint {joint.name!r}) has no <inertial>")
        mass[i], com[i], inertia[i] = _lumped([(e, R, p) for e, R, p in inertials if e is not None])

    axis, lower, upper, velocity, effort, damping, friction = (np.empty((n, 3)), *(np.empty(n) for _ in range(6)))
    for i, joint in enumerate(moving):
        where = f"joint {joint.name!r}"
        axis_e = joint.element.find("axis")
        a = np.array([1.0, 0.0, 0.0]) if axis_e is None else _numbers(where, axis_e, "xyz", "1 0 0", 3)
        norm = float(np.linalg.norm(a))
        if not norm > 0.0:
            raise _RefusedError(f"{where} <axis xyz={axis_e.get('xyz') if axis_e is not None else ''!r}>: is zero")
        axis[i] = a / norm
        limit = joint.element.find("limit")
        if joint.kind == "continuous":
            lower[i], upper[i] = -math.inf, math.inf
        else:
            lower[i], upper[i] = _number(where, limit, "lower", 0.0), _number(where, limit, "upper", 0.0)
        velocity[i] = _positive_or_inf(_number(where, limit, "velocity", math.inf))
        effort[i] = _positive_or_inf(_number(where, limit, "effort", math.inf))
        dynamics = joint.element.find("dynamics")
        damping[i] = _number(where, dynamics, "damping", 0.0)
        friction[i] = _number(where, dynamics, "friction", 0.0)

    def frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
        a = np.ascontiguousarray(a)
        a.setflags(write=False)
        return a

    return Chain(
        jtype=frozen(np.array([_MOVING[j.kind] for j in moving], dtype=np.int64)),  # type: ignore[arg-type]
        axis=frozen(axis), origin_R=frozen(origin_R), origin_p=frozen(origin_p),  # type: ignore[arg-type]
        mass=frozen(mass), com=frozen(com), inertia=frozen(inertia),  # type: ignore[arg-type]
        ee_R=frozen(ee_R), ee_p=frozen(ee_p),  # type: ignore[arg-type]
        lower=frozen(lower), upper=frozen(upper), velocity=frozen(velocity),  # type: ignore[arg-type]
        effort=frozen(effort), damping=frozen(damping), friction=frozen(friction),  # type: ignore[arg-type]
        name=root.get("name", ""), joint_names=tuple(j.name for j in moving), ee_frame=ee, base_frame=base,
        path=path,
    )


def _check_kind(joint: _Joint) -> None:
    if joint.kind in _REFUSED:
        raise _RefusedError(f"joint {joint.name!r} is {joint.kind}: only revolute, continuous, prismatic and fixed "
                            "joints make a serial arm")
    if joint.kind not in _MOVING and joint.kind != "fixed":
        raise _RefusedError(f"joint {joint.name!r} has type {joint.kind!r}, "
                            "not revolute, continuous, prismatic or fixed")


def _body(
    link: str, children: dict[str, list[_Joint]], on_path: set[str], next_moving: _Joint | None
) -> list[tuple[str, FloatArray, FloatArray]]:
    """The links that ride on ``link`` up to (not past) ``next_moving``, with (R, p) from ``link``'s frame.

    Off-path joints, moving or not, are taken rigid at their zero: such a branch (a gripper's fingers)
    rides on the body it hangs from.
    """
    parts = [(link, np.eye(3), np.zeros(3))]
    stack = [(link, np.eye(3), np.zeros(3))]
    while stack:
        name, R, p = stack.pop()
        for joint in children[name]:
            if joint is next_moving:
                continue
            if joint.name not in on_path:
                _check_kind(joint)
            elif joint.kind != "fixed":  # pragma: no cover - only next_moving is a moving path joint here
                continue
            child = (joint.child, R @ joint.R, R @ joint.p + p)
            parts.append(child)
            stack.append(child)
    return parts


def _lumped(parts: list[tuple[_Inertial, FloatArray, FloatArray]]) -> tuple[float, FloatArray, FloatArray]:
    """Total mass, centre of mass and inertia about it of rigidly joined inertials (parallel-axis theorem)."""
    m = sum(e.mass for e, _, _ in parts)
    coms = [R @ e.com + p for e, R, p in parts]
    c = sum((e.mass * x for (e, _, _), x in zip(parts, coms, strict=True)), np.zeros(3)) / m if m > 0 else coms[0]
    I = np.zeros((3, 3))
    for (e, R, _), x in zip(parts, coms, strict=True):
        d = x - c
        I += R @ e.inertia @ R.T + e.mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return float(m), c, I


def _positive_or_inf(value: float) -> float:
    """URDF writes 0 for "not given" in ``<limit velocity effort>``."""
    return value if value > 0.0 else math.inf
