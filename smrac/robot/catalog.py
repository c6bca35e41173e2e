"""The arms smrac knows by name: where each one's URDF is, and which of its links is the end-effector.

==============  ===================================================  ================
name            URDF                                                 end-effector
==============  ===================================================  ================
``two_link``    ``urdf/two_link.urdf`` (the paper's arm, Sec. 5.1)   ``ee_link``
``three_link``  ``urdf/three_link.urdf`` (planar, redundant)         ``ee_link``
``pr_arm``      ``urdf/pr_arm.urdf`` (planar, prismatic + revolute)  ``ee_link``
``panda``       Franka Emika Panda, from ``example-robot-data``      ``panda_hand_tcp``
==============  ===================================================  ================

An arm is one row of :data:`_CATALOG`: every face (the command line's choices, SimConfig's help, the dashboard)
reads the names from :data:`ARMS`, and the tests' oracles (pinocchio, MuJoCo) run on each.

The Panda's end-effector is ``panda_hand_tcp``, the tool centre point between the fingertips 0.1034 m
beyond the flange (``panda_link8``): it is the frame Franka's own controller reports as the end-effector
(``O_T_EE``) with the hand mounted, and the point a person pushing on the gripper moves. The hand and its
fingers are part of the arm's last body (:mod:`smrac.robot.chain`, fingers at zero opening) whichever
frame is chosen, so the choice moves only the point of J and p.

The Panda's files come with the ``example-robot-data`` wheel (the ``robots`` extra), under its cmeel
prefix; they are found through the wheel's metadata, without importing it or pinocchio.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import pathlib

from smrac.errors import ConfigError

__all__ = ["ARMS", "INSTALL_HINT", "ArmSource", "arm_box", "resolve_arm"]

INSTALL_HINT = "pip install 'smrac[robots]'"
_URDF_DIR = pathlib.Path(__file__).resolve().parent.parent.parent / "urdf"
_ROBOT_DATA = "example-robot-data"
_SHARE = pathlib.PurePosixPath("cmeel.prefix/share")  # holds example-robot-data/, what package:// names
_PANDA = "example-robot-data/robots/panda_description/urdf/panda.urdf"


@dataclasses.dataclass(frozen=True)
class ArmSource:
    """Where an arm's description is.

    Attributes:
        urdf: the URDF file.
        ee_frame: the link taken as the end-effector.
        package_dirs: the folders that ``package://`` mesh URIs are resolved against (empty: no meshes).
    """

    urdf: pathlib.Path
    ee_frame: str
    package_dirs: tuple[pathlib.Path, ...] = ()
    home: tuple[float, ...] | None = None  # the seed of the initial configuration's IK [rad]
    x_d: tuple[float, ...] | None = None  # a desired location [m] this arm reaches well, with room for the box
    limit: float | None = None  # [m] a safety box L around x_d that it covers


@dataclasses.dataclass(frozen=True)
class _Entry:
    """A catalogued arm: its URDF (a file of urdf/, or ``None`` for the Panda's, found in example-robot-data),
    its end-effector, the seed of its initial IK, and a desired location x_d [m] with a safety box L [m] that it
    covers (None: SimConfig's default, the paper's L = 1 m), read without the arm's files (:func:`arm_box`)."""

    urdf: str | None
    ee_frame: str
    x_d: tuple[float, ...]
    limit: float | None = None
    home: tuple[float, ...] | None = None


_CATALOG = {
    "two_link": _Entry("two_link.urdf", "ee_link", (0.0, 0.3)),
    # L = 0.25 m: over a larger box the posture task's rest folds (at L = 0.4 m its rests at (−0.4, 0.5) m
    # lie 3.2 rad apart by the path taken there), which the certified controller refuses (issue 24)
    "three_link": _Entry("three_link.urdf", "ee_link", (0.0, 0.9), 0.25, home=(1.2, -1.4, -1.0)),
    # the carriage near the middle of its travel, the link 30° up: |y| = 0.3 m of l = 0.6 m keeps det J = l cos q2
    # ≥ 0.39 m over the box
    "pr_arm": _Entry("pr_arm.urdf", "ee_link", (0.5, 0.3), 0.15, home=(0.0, 0.6)),
    # in front of Franka's own "ready" posture (the home), and a box of ±0.15 m that it covers
    "panda": _Entry(None, "panda_hand_tcp", (0.45, 0.0, 0.45), 0.15,
                    home=(0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)),
}
ARMS = tuple(_CATALOG)


def arm_box(name: str) -> tuple[tuple[float, ...], float | None]:
    """The catalogued x_d [m] and L [m] (None: the default L) of the arm called ``name``, without its files.

    Raises:
        ConfigError: (field ``arm``) an unknown name.
    """
    if name not in _CATALOG:
        raise ConfigError("arm", name, f"is not a known arm (known: {', '.join(ARMS)})")
    entry = _CATALOG[name]
    return entry.x_d, entry.limit


def resolve_arm(name: str) -> ArmSource:
    """The :class:`ArmSource` of the arm called ``name`` (one of :data:`ARMS`).

    Raises:
        ConfigError: (field ``arm``) an unknown name, or ``panda`` without example-robot-data installed.
    """
    x_d, limit = arm_box(name)
    entry = _CATALOG[name]
    if entry.urdf is None:  # the Panda, home: Franka's own "ready" posture
        share = _robot_data_share()
        return ArmSource(share / _PANDA, entry.ee_frame, (share,), home=entry.home, x_d=x_d, limit=limit)
    return ArmSource(_URDF_DIR / entry.urdf, entry.ee_frame, home=entry.home, x_d=x_d, limit=limit)


def _robot_data_share() -> pathlib.Path:
    """The installed example-robot-data's ``share`` folder, or ConfigError naming the extra."""
    try:
        distribution = importlib.metadata.distribution(_ROBOT_DATA)
    except importlib.metadata.PackageNotFoundError:
        raise ConfigError("arm", "panda", f"needs the example-robot-data package: {INSTALL_HINT}") from None
    share = pathlib.Path(str(distribution.locate_file(str(_SHARE))))
    if not (share / _PANDA).is_file():
        raise ConfigError("arm", "panda", f"example-robot-data {distribution.version} has no {_PANDA} "
                          f"under {share}: {INSTALL_HINT}")
    return share
