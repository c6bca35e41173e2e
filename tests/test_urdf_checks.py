"""What a URDF must be before either reader (smrac.robot.chain, smrac.urdf) walks or simulates it: one tree
(one root, no loop, every joint's links declared, names unique), physical masses and inertias (MuJoCo's
checks), a non-singular mass matrix, no mimic joint on the arm, a sane number of joints; and a compiled
step that reports a non-finite state instead of raising. Every refusal is one short line naming the field."""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import re
import signal
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from smrac.config import SimConfig
from smrac.errors import ConfigError, UrdfError
from smrac.robot import load_chain
from smrac.robot.arms import ChainArm
from smrac.robot.two_link import load_arm
from smrac.sim import run
from smrac.system import build
from smrac.urdf import DEFAULT_URDF

_SECONDS = 5  # a reader that has not answered by then is walking a loop (it grew 30-90 MB/s)


@contextlib.contextmanager
def _within(seconds: float) -> Iterator[None]:
    """Raise TimeoutError in the block after ``seconds`` (a hang is a failure, not a stuck suite)."""
    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _inertial(mass: str = "1.0", ixx: str = "0.01", iyy: str = "0.02", izz: str = "0.03", ixy: str = "0") -> str:
    return (f'<inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _link(name: str, inertial: str | None = None) -> str:
    return f'<link name="{name}">{_inertial() if inertial is None else inertial}</link>'


_LIMIT = '<limit lower="-3" upper="3" effort="10" velocity="2"/>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = _LIMIT) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>{extra}</joint>')


def _arm(*, link2: str | None = None, j2: str = _LIMIT, extra: str = "") -> str:
    """base → j1 → link1 → j2 → link2 → tip_joint (fixed) → tip, and ``extra`` elements."""
    return ('<robot name="arm"><link name="base"/>' + _joint("j1", "base", "link1") + _link("link1")
            + _joint("j2", "link1", "link2", extra=j2) + (_link("link2") if link2 is None else link2)
            + _joint("tip_joint", "link2", "tip", "fixed") + '<link name="tip"/>' + extra + "</robot>")


Write = Callable[[str], pathlib.Path]


@pytest.fixture()
def write(tmp_path: pathlib.Path) -> Write:
    def write(text: str) -> pathlib.Path:
        path = tmp_path / "arm.urdf"
        path.write_text(text, encoding="utf-8")
        return path

    return write


def _chain_refusal(path: pathlib.Path, ee_frame: str | None = None) -> str:
    with _within(_SECONDS), pytest.raises(UrdfError) as info:
        load_chain(path, ee_frame)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400 + len(str(path))
    return message


def _arm_refusal(path: pathlib.Path) -> str:
    with _within(_SECONDS), pytest.raises(UrdfError) as info:
        load_arm(path)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400 + len(str(path))
    return message


def _says(path: pathlib.Path, reason: str) -> str:
    return f"urdf = '{path}': {reason}"


# --- 1. the tree, checked before it is walked ------------------------------------------------------------

_LOOP_BESIDE_A_ROOT = ('<robot name="r"><link name="root"/>' + _link("x") + _link("ee") + _link("a")
                       + _joint("root_x", "root", "x") + _joint("ee_a", "ee", "a") + _joint("a_ee", "a", "ee")
                       + "</robot>")


@pytest.mark.parametrize("ee_frame", ["ee", None])
def test_a_loop_beside_the_root_is_refused_not_walked_forever(write: Write, ee_frame: str | None) -> None:
    path = write(_LOOP_BESIDE_A_ROOT)
    assert _chain_refusal(path, ee_frame) == _says(
        path, "links 'ee', 'a' form a closed loop apart from the root link 'root' (joints 'ee_a', 'a_ee')")


def _two_link(*edits: tuple[str, str]) -> str:
    text = DEFAULT_URDF.read_text(encoding="utf-8")
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


_TIP_JOINT = '<joint name="ee_joint" type="fixed">\n    <parent link="link2"/>\n    <child link="ee_link"/>'


def test_the_two_link_reader_refuses_a_loop_below_its_root(write: Write) -> None:
    # ee_joint goes back to link1: base → link1 → link2 → link1 → ... (it walked this forever)
    path = write(_two_link((_TIP_JOINT, _TIP_JOINT.replace('<child link="ee_link"/>', '<child link="link1"/>'))))
    assert _arm_refusal(path) == _says(path, "link 'link1' has two parents ('joint1' and 'ee_joint'): "
                                             "a closed loop, not a serial chain")


def test_the_two_link_reader_refuses_a_loop_beside_its_root(write: Write) -> None:
    loop = (_joint("x_y", "x", "y", "fixed") + _joint("y_x", "y", "x", "fixed")
            + '<link name="x"/><link name="y"/></robot>')
    path = write(_two_link(("</robot>", loop)))
    assert _arm_refusal(path) == _says(path, "links 'x', 'y' form a closed loop apart from the root link "
                                             "'base_link' (joints 'x_y', 'y_x')")


@pytest.mark.parametrize("reader", ["chain", "arm"])
def test_both_readers_refuse_two_joints_of_one_name(write: Write, reader: str) -> None:
    if reader == "chain":
        path = write(_arm(extra=_link("l3") + _joint("j2", "tip", "l3", "fixed")))
        assert _chain_refusal(path) == _says(path, "has two joints named 'j2'")
    else:
        path = write(_two_link(('<joint name="ee_joint"', '<joint name="joint2"')))
        assert _arm_refusal(path) == _says(path, "has two joints named 'joint2'")


def test_the_two_link_reader_refuses_two_links_of_one_name(write: Write) -> None:
    path = write(_two_link(('<link name="ee_link">', '<link name="link1">')))
    assert _arm_refusal(path) == _says(path, "has two links named 'link1'")


def test_the_two_link_reader_refuses_a_joint_to_an_undeclared_link(write: Write) -> None:
    path = write(_two_link(('<child link="ee_link"/>', '<child link="nowhere"/>')))
    assert _arm_refusal(path) == _says(path, "joint 'ee_joint' names link 'nowhere', which is not a <link>")


# --- 3. a singular or non-physical mass matrix, refused when the arm is read -----------------------------

def test_a_massless_last_moving_link_is_refused(write: Write) -> None:
    path = write(_arm(link2=_link("link2", _inertial(mass="0", ixx="0", iyy="0", izz="0"))))
    assert _chain_refusal(path) == _says(path, "moving body of joint 'j2' (link 'link2') has mass 0 kg: a "
                                               "moving body needs a positive mass")


def test_a_mass_matrix_singular_at_some_configuration_is_refused(write: Write) -> None:
    # link2 is a point mass on joint 2's axis: nothing resists joint 2 (M's last row is zero)
    point = '<inertial><origin xyz="0 0 0"/><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" ' \
            'iyz="0" izz="0"/></inertial>'
    path = write(_arm(link2=f'<link name="link2">{point}</link>'))
    message = _chain_refusal(path)
    assert message.startswith(_says(path, "its mass matrix M(q) is singular or ill-conditioned at q = ("))
    assert message.endswith("): check the moving links' <inertial>")


def test_absurd_masses_are_refused(write: Write) -> None:
    path = write(_arm(link2=_link("link2", _inertial(mass="1e300"))))
    assert _chain_refusal(path) == _says(path, "link 'link2' <mass value='1e300'>: is beyond 1e+06 kg")


@pytest.mark.parametrize(("scale", "reason"), [
    (1e-300, "must be a finite number in [0.001, 1000]"), (1e300, "must be a finite number in [0.001, 1000]"),
    (1e-9, "must be a finite number in [0.001, 1000]"), (float("inf"), "must be finite"),
    (float("nan"), "must be finite"),
])
def test_an_absurd_plant_mass_scale_is_refused(scale: float, reason: str) -> None:
    with pytest.raises(ConfigError, match=f"^plant_mass_scale = {re.escape(str(scale))}: {re.escape(reason)}$"):
        SimConfig(plant_mass_scale=scale)


def test_the_two_link_step_reports_a_singular_plant_as_non_finite() -> None:
    """What the readers refuse can still reach the compiled step (a library caller's own Model): its
    determinant of zero is a "non-finite" status, not a ZeroDivisionError."""
    system = build(SimConfig(duration=0.01))
    broken = dataclasses.replace(system, model=system.model._replace(pm1=0.0, pm2=0.0))
    result = run(broken, raise_on_failure=False)
    assert result.status.detail == "the state became non-finite", result.status


def test_the_chain_step_reports_a_singular_model_or_plant_as_non_finite(write: Write) -> None:
    system = build(SimConfig(urdf=str(write(_arm())), x_d=(1.1, 0.2), limit=0.05, duration=0.01))
    arm = system.arm
    assert isinstance(arm, ChainArm)
    mass, inertia = _massless(arm.chain.arrays)[4:7:2]
    for broken_arm in (dataclasses.replace(arm, chain=dataclasses.replace(arm.chain, mass=mass, inertia=inertia)),
                       dataclasses.replace(arm, plant=_massless(arm.plant))):
        broken = dataclasses.replace(system, arm=broken_arm)
        result = run(broken, raise_on_failure=False)
        assert result.status.detail == "the state became non-finite", result.status


def _massless(arrays: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """The chain's arrays with no mass or inertia anywhere."""
    jtype, axis, origin_R, origin_p, mass, com, inertia, ee_R, ee_p, rotor = arrays
    zero_mass, zero_inertia = np.zeros_like(mass), np.zeros_like(inertia)
    for new, old in ((zero_mass, mass), (zero_inertia, inertia)):  # the same array types: no new compile
        new.setflags(write=old.flags.writeable)
    return (jtype, axis, origin_R, origin_p, zero_mass, com, zero_inertia, ee_R, ee_p, rotor)


# --- 4. physical validity, as MuJoCo checks it ----------------------------------------------------------

@pytest.mark.parametrize(("inertia", "reason"), [
    ({"ixx": "-0.5"}, "link 'link2' <inertia>: its principal moments (-0.5, 0.02, 0.03) kg m² must not be "
                      "negative"),
    ({"ixy": "0.05"}, "link 'link2' <inertia>: its principal moments (-0.0352, 0.03, 0.0652) kg m² must not "
                      "be negative"),
    ({"izz": "0.5"}, "link 'link2' <inertia>: its principal moments (0.01, 0.02, 0.5) kg m² break the "
                     "triangle inequality (a + b ≥ c)"),
])
def test_a_non_physical_inertia_is_refused(write: Write, inertia: dict[str, str], reason: str) -> None:
    path = write(_arm(link2=_link("link2", _inertial(**inertia))))
    assert _chain_refusal(path) == _says(path, reason)


def test_the_two_link_reader_refuses_a_negative_inertia(write: Write) -> None:
    text = _two_link()
    old = '<inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>'
    path = write(text.replace(old, old.replace('ixx="1e-12"', 'ixx="-1"'), 1))
    assert _arm_refusal(path) == _says(path, "link 'link1' <inertia>: its principal moments (-1, 1e-12, 1e-12) "
                                             "kg m² must not be negative")


def test_a_negative_effort_is_refused_not_taken_as_no_limit(write: Write) -> None:
    path = write(_arm(j2='<limit lower="-3" upper="3" effort="-5" velocity="2"/>'))
    assert _chain_refusal(path) == _says(path, "joint 'j2' <limit effort='-5'>: must not be negative "
                                               "(0 means no limit)")
    path = write(_two_link(('effort="150"', 'effort="-5"')))
    assert _arm_refusal(path) == _says(path, "joint 'joint2' <limit effort='-5'>: must not be negative "
                                             "(0 means no limit)")


def test_a_negative_velocity_limit_is_refused(write: Write) -> None:
    path = write(_arm(j2='<limit lower="-3" upper="3" effort="5" velocity="-2"/>'))
    assert _chain_refusal(path) == _says(path, "joint 'j2' <limit velocity='-2'>: must not be negative "
                                               "(0 means no limit)")


def test_urdf_joint_dynamics_is_said_to_be_ignored(write: Write) -> None:
    """Both plants take joint damping and friction from --joint-damping / --joint-friction, one value for
    every joint: the URDF's own <dynamics> is not simulated, and the run says so in one line."""
    dyn = _LIMIT + '<dynamics damping="0.5" friction="0.1"/>'
    system = build(SimConfig(urdf=str(write(_arm(j2=dyn))), x_d=(1.1, 0.2), limit=0.05, duration=0.01))
    notes = [w for w in system.warnings if "<dynamics" in w]
    assert notes == ["urdf: the <dynamics damping friction> of joint 'j2' is not simulated; both plants take "
                     "--joint-damping and --joint-friction instead (one value for every joint)"]


def test_negative_joint_dynamics_is_refused(write: Write) -> None:
    path = write(_arm(j2=_LIMIT + '<dynamics damping="-1"/>'))
    assert _chain_refusal(path) == _says(path, "joint 'j2' <dynamics damping='-1'>: must not be negative")


# --- 5. mimic joints ------------------------------------------------------------------------------------

def test_a_mimic_joint_on_the_arm_is_refused(write: Write) -> None:
    path = write(_arm(j2=_LIMIT + '<mimic joint="j1" multiplier="1"/>'))
    assert _chain_refusal(path) == _says(path, "joint 'j2' mimics joint 'j1': smrac simulates every moving "
                                               "joint of the arm as independent, so it refuses mimic joints")


def test_a_mimic_joint_off_the_arm_rides_rigid_as_before(write: Write) -> None:
    finger = _link("finger") + _joint("finger_joint", "link2", "finger", "prismatic",
                                      _LIMIT + '<mimic joint="j2"/>')
    chain = load_chain(write(_arm(extra=finger)), "tip")
    assert chain.joint_names == ("j1", "j2")


# --- 13. a huge arm, a huge name ------------------------------------------------------------------------

def test_too_many_moving_joints_are_refused_at_once(write: Write) -> None:
    n = 500
    parts = ['<robot name="long"><link name="l0"/>']
    for i in range(n):
        parts.append(_joint(f"j{i}", f"l{i}", f"l{i + 1}") + _link(f"l{i + 1}"))
    path = write("".join(parts) + "</robot>")
    assert _chain_refusal(path) == _says(path, "has 500 moving joints between base_frame 'l0' and ee_frame "
                                               "'l500': smrac takes at most 32")


def test_a_huge_name_is_cut_in_the_message(write: Write) -> None:
    """A 10⁶-character entity in a name made a 1 MB error line: quoted values are cut to 80 characters."""
    entity = f'<!DOCTYPE robot [<!ENTITY big "{"x" * 1_000_000}">]>'
    cut = "'" + "x" * 77 + "...'"
    path = write(entity + _arm(extra='<joint name="&big;" type="screw"><parent link="tip"/><child link="tip2"/>'
                                     '</joint><link name="tip2"/>'))
    assert _chain_refusal(path) == _says(path, f"joint {cut} has type 'screw', not revolute, continuous, "
                                               "prismatic or fixed")
    path = write(_two_link(('<?xml version="1.0"?>', '<?xml version="1.0"?>' + entity),
                           ('<joint name="joint2"', '<joint name="&big;"'), ('effort="150"', 'effort="-5"')))
    assert _arm_refusal(path) == _says(path, f"joint {cut} <limit effort='-5'>: must not be negative "
                                             "(0 means no limit)")
