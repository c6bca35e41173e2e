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
from smrac.urdf import Refusal, check_inertia, check_limit, check_mass, check_tree, listed, parse_xml, quoted

__all__ = ["PRISMATIC", "REVOLUTE", "Chain", "ChainArrays", "load_chain"]

REVOLUTE = 0  #: ``Chain.jtype`` of a revolute or continuous joint
PRISMATIC = 1  #: ``Chain.jtype`` of a prismatic joint

FloatArray: TypeAlias = NDArray[np.float64]
IntArray: TypeAlias = NDArray[np.int64]
#: What the kernels take: (jtype, axis, origin_R, origin_p, mass, com, inertia, ee_R, ee_p, rotor).
ChainArrays: TypeAlias = tuple[
    IntArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    FloatArray,
]

_MOVING = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
_REFUSED = ("floating", "planar")
#: The most moving joints a chain may have: a 500-joint arm took 327 s and 541 MB for 0.1 s of a run;
#: the catalogue's largest is the Panda's 7.
MAX_JOINTS = 32
#: M(q)'s largest condition number at the configurations it is checked at: past it the controller's Cholesky
#: factor and the plant's articulated-body pivots keep fewer than 6 of float64's 16 digits.
_MAX_CONDITION = 1e10
_CONFIGURATIONS = 8  # seeded configurations M(q) is checked at, besides q = 0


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
        damping, friction: (n,) ``<dynamics>`` coefficients; 0 where absent. Read, and not simulated: both
            plants take ``joint_damping`` and ``joint_friction``, one value for every joint (``notes``).
        name: the robot's name; joint_names: the n moving joints; ee_frame, base_frame: link names.
        path: the URDF read.
        notes: what the file holds that is read and not used, one line each, for a run to print.
        rotor: (n,) each joint's rotor inertia I_a [kg m²], reflected through its gear: M(q) + diag(I_a) is the
            arm's inertia. A URDF has none (zeros); ``rotor_inertia`` declares it (:func:`smrac.arm_models.with_known`).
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
    notes: tuple[str, ...] = ()
    rotor: FloatArray | None = None  # None: zeros (__post_init__)

    def __post_init__(self) -> None:
        rotor = np.zeros(len(self.joint_names)) if self.rotor is None else np.array(self.rotor, dtype=np.float64)
        rotor.setflags(write=False)  # as every array here: one type for numba, one compiled step
        object.__setattr__(self, "rotor", rotor)

    @property
    def n(self) -> int:
        """The number of moving joints."""
        return len(self.joint_names)

    @property
    def arrays(self) -> ChainArrays:
        """The tuple the kernels of :mod:`smrac.robot.dynamics` take, in their order."""
        assert self.rotor is not None  # __post_init__
        return (self.jtype, self.axis, self.origin_R, self.origin_p, self.mass, self.com, self.inertia,
                self.ee_R, self.ee_p, self.rotor)


# --- reading numbers and transforms --------------------------------------------------------------------


def _numbers(where: str, e: ElementTree.Element, attribute: str, default: str, count: int) -> FloatArray:
    """``count`` finite floats from ``e``'s ``attribute`` (``default`` when absent), or UrdfError naming it."""
    text = e.get(attribute, default)
    words = text.replace(",", " ").split()
    try:
        values = np.array([float(w) for w in words], dtype=np.float64)
    except ValueError:
        raise _RefusedError(f"{where} <{e.tag} {attribute}={quoted(text)}>: not a number") from None
    if values.shape != (count,):
        raise _RefusedError(f"{where} <{e.tag} {attribute}={quoted(text)}>: needs {count} "
                            f"number{'s' * (count > 1)}")
    if not np.all(np.isfinite(values)):
        raise _RefusedError(f"{where} <{e.tag} {attribute}={quoted(text)}>: not a finite number")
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


_RefusedError = Refusal  # what is wrong with the file, to become UrdfError("urdf", path, reason)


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
        raise _RefusedError(f"joint {quoted(name)} needs <parent link> and <child link>")
    R, p = _origin(f"joint {quoted(name)}", e.find("origin"))
    return _Joint(name, kind, str(parent.get("link")), str(child.get("link")), R, p, e)


def _read_inertial(name: str, e: ElementTree.Element | None) -> _Inertial | None:
    if e is None:
        return None
    where = f"link {quoted(name)}"
    mass_e = e.find("mass")
    if mass_e is None or mass_e.get("value") is None:
        raise _RefusedError(f"{where} <inertial> has no <mass value>")
    mass = _number(where, mass_e, "value", 0.0)
    check_mass(where, mass, mass_e.get("value"))
    R, com = _origin(where, e.find("origin"))
    I_e = e.find("inertia")
    I = np.zeros((3, 3))
    if I_e is not None:
        xx, xy, xz, yy, yz, zz = (_number(where, I_e, k, 0.0) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
        I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        check_inertia(where, I)
    return _Inertial(mass, com, R @ I @ R.T)


def _parse(path: pathlib.Path) -> ElementTree.Element:
    root = parse_xml(path)
    if root.tag != "robot":
        raise UrdfError("urdf", str(path), f"is not a URDF (its root element is <{root.tag}>, not <robot>)")
    return root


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
            moving link has no ``<inertial>``. And before anything walks the tree: two joints share a
            name, a joint names a link that is not one, a loop stands apart from the root. And what is not
            physical (MuJoCo's checks): a mass negative or beyond MAX_MASS, an inertia not positive
            semi-definite or breaking the triangle inequality, a moving body without mass, a negative
            ``<limit effort velocity>`` or ``<dynamics>``; M(q) not finite or singular at a seeded
            configuration; a moving joint of the arm that mimics another; more than MAX_JOINTS joints.
    """
    path = pathlib.Path(path)
    root = _parse(path)
    try:
        return _chain(root, path, ee_frame, base_frame)
    except _RefusedError as exc:
        raise UrdfError("urdf", str(path), str(exc)) from None


def _chain(root: ElementTree.Element, path: pathlib.Path, ee_frame: str | None, base_frame: str | None) -> Chain:
    link_names = [e.get("name") for e in root.findall("link")]
    joints = [_read_joint(e) for e in root.findall("joint")]
    tree_root = check_tree(link_names, [(j.name, j.parent, j.child) for j in joints])  # before any walk
    link_elements = {str(e.get("name")): e for e in root.findall("link")}
    links = list(link_elements)
    parent_of = {joint.child: joint for joint in joints}
    children: dict[str, list[_Joint]] = {name: [] for name in links}
    for joint in joints:
        children[joint.parent].append(joint)

    for field, frame in (("base_frame", base_frame), ("ee_frame", ee_frame)):
        if frame is not None and frame not in link_elements:
            raise UrdfError(field, frame, f"no such link in {path} (links: {listed(links)})")
    base = tree_root if base_frame is None else base_frame
    if ee_frame is None:
        ee = base
        while children[ee]:
            if len(children[ee]) > 1:
                raise _RefusedError(f"branches at link {quoted(ee)} (into {listed([j.child for j in children[ee]])})"
                                    " before its tip: name the end-effector link with ee_frame")
            ee = children[ee][0].child
    else:
        ee = ee_frame

    path_joints: list[_Joint] = []  # base → ee
    link = ee
    while link != base:
        if link not in parent_of:
            raise UrdfError("ee_frame", ee, f"is not below base_frame {quoted(base)} in {path}")
        path_joints.append(parent_of[link])
        link = parent_of[link].parent
    path_joints.reverse()
    for joint in path_joints:
        _check_kind(joint)
    moving = [j for j in path_joints if j.kind in _MOVING]
    if not moving:
        raise _RefusedError(f"has no moving joint between base_frame {quoted(base)} and ee_frame {quoted(ee)}")
    if len(moving) > MAX_JOINTS:
        raise _RefusedError(f"has {len(moving)} moving joints between base_frame {quoted(base)} and ee_frame "
                            f"{quoted(ee)}: smrac takes at most {MAX_JOINTS}")
    for joint in moving:
        mimic = joint.element.find("mimic")
        if mimic is not None:  # off the arm, a mimic joint rides rigid at its zero, as every branch does
            raise _RefusedError(f"joint {quoted(joint.name)} mimics joint {quoted(mimic.get('joint'))}: smrac "
                                "simulates every moving joint of the arm as independent, so it refuses mimic joints")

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
            raise _RefusedError(f"moving link {quoted(joint.child)} (joint {quoted(joint.name)}) has no <inertial>")
        mass[i], com[i], inertia[i] = _lumped([(e, R, p) for e, R, p in inertials if e is not None])
        if not mass[i] > 0.0:  # MuJoCo's "mass and inertia of moving bodies must be larger than mjMINVAL"
            raise _RefusedError(f"moving body of joint {quoted(joint.name)} (link {quoted(joint.child)}) has mass "
                                f"{mass[i]:g} kg: a moving body needs a positive mass")

    axis, lower, upper, velocity, effort, damping, friction = (np.empty((n, 3)), *(np.empty(n) for _ in range(6)))
    for i, joint in enumerate(moving):
        where = f"joint {quoted(joint.name)}"
        axis_e = joint.element.find("axis")
        a = np.array([1.0, 0.0, 0.0]) if axis_e is None else _numbers(where, axis_e, "xyz", "1 0 0", 3)
        norm = float(np.linalg.norm(a))
        if not norm > 0.0:
            raise _RefusedError(f"{where} <axis xyz={quoted(axis_e.get('xyz') if axis_e is not None else '')}>: "
                                "is zero")
        axis[i] = a / norm
        limit = joint.element.find("limit")
        if joint.kind == "continuous":
            lower[i], upper[i] = -math.inf, math.inf
        else:
            lower[i], upper[i] = _number(where, limit, "lower", 0.0), _number(where, limit, "upper", 0.0)
        for attribute, values in (("velocity", velocity), ("effort", effort)):
            values[i] = check_limit(where, attribute, _number(where, limit, attribute, 0.0),
                                    None if limit is None else limit.get(attribute))
        dynamics = joint.element.find("dynamics")
        for attribute, values in (("damping", damping), ("friction", friction)):
            values[i] = _number(where, dynamics, attribute, 0.0)
            if values[i] < 0.0:
                raise _RefusedError(f"{where} <dynamics {attribute}="
                                    f"{quoted(dynamics.get(attribute) if dynamics is not None else '')}>: "
                                    "must not be negative")
    dynamic = [j.name for j, b, f in zip(moving, damping, friction, strict=True) if b != 0.0 or f != 0.0]
    notes = (f"urdf: the <dynamics damping friction> of joint{'s' * (len(dynamic) > 1)} {listed(dynamic)} is not "
             "simulated; both plants take --joint-damping and --joint-friction instead (one value for every joint)",
             ) if dynamic else ()

    def frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
        a = np.ascontiguousarray(a)
        a.setflags(write=False)
        return a

    chain = Chain(
        jtype=frozen(np.array([_MOVING[j.kind] for j in moving], dtype=np.int64)),  # type: ignore[arg-type]
        axis=frozen(axis), origin_R=frozen(origin_R), origin_p=frozen(origin_p),  # type: ignore[arg-type]
        mass=frozen(mass), com=frozen(com), inertia=frozen(inertia),  # type: ignore[arg-type]
        ee_R=frozen(ee_R), ee_p=frozen(ee_p),  # type: ignore[arg-type]
        lower=frozen(lower), upper=frozen(upper), velocity=frozen(velocity),  # type: ignore[arg-type]
        effort=frozen(effort), damping=frozen(damping), friction=frozen(friction),  # type: ignore[arg-type]
        name=root.get("name", ""), joint_names=tuple(j.name for j in moving), ee_frame=ee, base_frame=base,
        path=path, notes=notes,
    )
    _check_mass_matrix(chain)
    return chain


def _check_mass_matrix(chain: Chain) -> None:
    """Refusal unless M(q) is finite, positive definite and not too ill-conditioned (_MAX_CONDITION) at q = 0
    and at seeded configurations within the joints' ranges: a singular M made the controller's Cholesky and
    the plant's pivots divide by zero."""
    rng = np.random.default_rng(0)
    lower = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
    for k in range(_CONFIGURATIONS + 1):
        q = np.zeros(chain.n) if k == 0 else rng.uniform(np.minimum(lower, upper), np.maximum(lower, upper))
        M = mass_matrix(chain, q)
        at = "(" + ", ".join(f"{v:.3g}" for v in q) + ")"
        if not np.all(np.isfinite(M)):
            raise _RefusedError(f"its mass matrix M(q) is not finite at q = {at}: check the moving links' "
                                "<inertial> and <origin>")
        eigenvalues = np.linalg.eigvalsh(M)
        if not eigenvalues[0] > eigenvalues[-1] / _MAX_CONDITION:
            raise _RefusedError(f"its mass matrix M(q) is singular or ill-conditioned at q = {at} (eigenvalues "
                                f"{eigenvalues[0]:.3g} to {eigenvalues[-1]:.3g}): check the moving links' <inertial>")


def mass_matrix(chain: Chain, q: FloatArray) -> FloatArray:
    """M(q) (n, n) [kg m²] in numpy, ``Σ_i m_i J_v,iᵀ J_v,i + J_ω,iᵀ I_i J_ω,i`` over the bodies' centre-of-mass
    Jacobians: the reader's own check, without the compiled kernels (:mod:`smrac.robot.dynamics` has those)."""
    n = chain.n
    R, p = np.eye(3), np.zeros(3)
    frames: list[tuple[FloatArray, FloatArray]] = []
    for i in range(n):  # T_i = T_{i−1} · T_origin,i · T_motion(q_i)
        p, R = R @ chain.origin_p[i] + p, R @ chain.origin_R[i]
        if chain.jtype[i] == REVOLUTE:
            R = R @ _rotation(chain.axis[i], float(q[i]))
        else:
            p = p + R @ chain.axis[i] * float(q[i])
        frames.append((R, p))
    M = np.zeros((n, n))
    for b in range(n):
        Rb, pb = frames[b]
        c, I = Rb @ chain.com[b] + pb, Rb @ chain.inertia[b] @ Rb.T
        Jv, Jw = np.zeros((3, n)), np.zeros((3, n))
        for j in range(b + 1):
            Rj, pj = frames[j]
            z = Rj @ chain.axis[j]
            if chain.jtype[j] == REVOLUTE:
                Jw[:, j], Jv[:, j] = z, np.cross(z, c - pj)
            else:
                Jv[:, j] = z
        M += chain.mass[b] * Jv.T @ Jv + Jw.T @ I @ Jw
    return M


def _rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rodrigues: the rotation by ``angle`` [rad] about the unit ``axis``."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _check_kind(joint: _Joint) -> None:
    if joint.kind in _REFUSED:
        raise _RefusedError(f"joint {quoted(joint.name)} is {joint.kind}: only revolute, continuous, prismatic and "
                            "fixed joints make a serial arm")
    if joint.kind not in _MOVING and joint.kind != "fixed":
        raise _RefusedError(f"joint {quoted(joint.name)} has type {quoted(joint.kind)}, "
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
