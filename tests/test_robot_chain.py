"""smrac.robot.chain (the URDF reader) and smrac.robot.catalog: what a chain holds, and every refusal as a
one-line message naming the field and its value."""

from __future__ import annotations

import importlib.metadata
import math
import pathlib
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest

from smrac.errors import ConfigError, UrdfError
from smrac.robot import ARMS, Chain, load_chain, resolve_arm
from smrac.robot import catalog as catalog_module

DATA = pathlib.Path(__file__).resolve().parent / "data"
REPO = pathlib.Path(__file__).resolve().parent.parent


def _inertial(mass: float = 1.0, xyz: str = "0.2 0 0") -> str:
    return (f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>')


def _link(name: str, inertial: str | None = None) -> str:
    return f'<link name="{name}">{_inertial() if inertial is None else inertial}</link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>{extra}</joint>')


def _arm(*, j1: str = "revolute", j2: str = "revolute", link2: str | None = None, extra: str = "",
         limit: str = '<limit lower="-1" upper="1" effort="10" velocity="2"/>') -> str:
    """base → j1 → link1 → j2 → link2 → tip_joint (fixed) → tip, and ``extra`` elements."""
    return ('<robot name="arm"><link name="base"/>'
            + _joint("j1", "base", "link1", j1, limit) + _link("link1")
            + _joint("j2", "link1", "link2", j2, limit) + (_link("link2") if link2 is None else link2)
            + _joint("tip_joint", "link2", "tip", "fixed") + '<link name="tip"/>' + extra + "</robot>")


Write = Callable[[str], pathlib.Path]


@pytest.fixture()
def write(tmp_path: pathlib.Path) -> Write:
    """Writes a URDF's text to a file in tmp_path; its path."""
    def write(text: str) -> pathlib.Path:
        path = tmp_path / "arm.urdf"
        path.write_text(text, encoding="utf-8")
        return path

    return write


# --- what a chain holds -------------------------------------------------------------------------------


def test_two_link_chain() -> None:
    chain = load_chain(resolve_arm("two_link").urdf)
    assert (chain.name, chain.n, chain.joint_names) == ("smrac_two_link", 2, ("joint1", "joint2"))
    assert (chain.base_frame, chain.ee_frame) == ("base_link", "ee_link")
    assert chain.jtype.tolist() == [0, 0] and chain.axis.tolist() == [[0, 0, 1], [0, 0, 1]]
    assert chain.origin_p.tolist() == [[0, 0, 0], [0.85, 0, 0]] and chain.ee_p.tolist() == [0.85, 0, 0]
    assert np.array_equal(chain.origin_R, np.stack([np.eye(3)] * 2)) and np.array_equal(chain.ee_R, np.eye(3))
    assert chain.mass.tolist() == [1.5, 1.0] and chain.com.tolist() == [[0.85, 0, 0], [0.85, 0, 0]]
    assert np.array_equal(chain.inertia, np.stack([1e-12 * np.eye(3)] * 2))
    assert chain.effort.tolist() == [330, 150] and chain.velocity.tolist() == [20, 20]
    assert chain.lower.tolist() == [-6.2832, -6.2832] and chain.upper.tolist() == [6.2832, 6.2832]
    assert chain.damping.tolist() == [0, 0] and chain.friction.tolist() == [0, 0]


def test_arrays_are_the_kernels_tuple_contiguous_and_read_only() -> None:
    chain = load_chain(DATA / "twisted_chain.urdf", "tool")
    arrays = chain.arrays
    assert all(a is b for a, b in zip(arrays, (chain.jtype, chain.axis, chain.origin_R, chain.origin_p, chain.mass,
                                            chain.com, chain.inertia, chain.ee_R, chain.ee_p, chain.rotor),
                                      strict=True))
    shapes = [(4,), (4, 3), (4, 3, 3), (4, 3), (4,), (4, 3), (4, 3, 3), (3, 3), (3,), (4,)]
    assert not np.any(chain.rotor)  # a URDF has no rotor inertia: rotor_inertia declares it
    assert [a.shape for a in arrays] == shapes
    assert arrays[0].dtype == np.int64 and all(a.dtype == np.float64 for a in arrays[1:])
    assert all(a.flags.c_contiguous and not a.flags.writeable for a in arrays)
    with pytest.raises(ValueError):
        chain.mass[0] = 1.0


def test_three_link_reaches_1_7_m_with_ur10e_efforts() -> None:
    chain = load_chain(resolve_arm("three_link").urdf)
    assert chain.n == 3 and chain.jtype.tolist() == [0, 0, 0]
    assert chain.origin_p[1:, 0].sum() + chain.ee_p[0] == pytest.approx(1.7)
    assert chain.effort.tolist() == [330, 150, 56]
    assert np.all(chain.com[:, 1:] == 0) and np.all(chain.mass > 0)


def test_urdf_rpy_is_rz_ry_rx(write: Write) -> None:
    r, p, y = 0.3, -0.7, 1.1
    path = write(_arm().replace('<origin xyz="0.4 0 0" rpy="0 0 0"/>', f'<origin xyz="0.4 0 0" rpy="{r} {p} {y}"/>', 1))
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(load_chain(path).origin_R[0], Rz @ Ry @ Rx, rtol=0, atol=1e-15)


def test_limits_axis_and_dynamics_defaults(write: Write) -> None:
    text = _arm(j2="continuous", limit="").replace('<axis xyz="0 0 1"/>', '<axis xyz="0 3 4"/>', 1)
    text = text.replace('<axis xyz="0 0 1"/>', '<dynamics damping="0.5" friction="0.25"/>', 1)  # j2: no axis
    chain = load_chain(write(text))
    np.testing.assert_array_equal(chain.axis, [[0, 0.6, 0.8], [1, 0, 0]])  # normalised; default x
    assert chain.lower.tolist() == [0, -math.inf] and chain.upper.tolist() == [0, math.inf]
    assert chain.effort.tolist() == [math.inf] * 2 and chain.velocity.tolist() == [math.inf] * 2
    assert chain.damping.tolist() == [0, 0.5] and chain.friction.tolist() == [0, 0.25]


def test_fixed_links_are_lumped_by_the_parallel_axis_theorem(write: Write) -> None:
    point = '<inertial><origin xyz="{}"/><mass value="{}"/><inertia ixx="0" iyy="0" izz="0"/></inertial>'
    extra = (_joint("bolt_joint", "link2", "bolt", "fixed") + f'<link name="bolt">{point.format("0 0 0", 3.0)}</link>'
             + _joint("base_plate", "base", "plate", "fixed") + f'<link name="plate">{point.format("0 0 0", 9)}</link>')
    chain = load_chain(write(_arm(link2=f'<link name="link2">{point.format("0 0 0", 1.0)}</link>', extra=extra)),
                       "tip")
    # 1 kg at the joint, 3 kg at 0.4 m along x: 4 kg at 0.3 m, I_yy = I_zz = 1·0.3² + 3·0.1² = 0.12
    assert chain.mass.tolist() == [1.0, 4.0]  # the plate on the base carries no load: ignored
    np.testing.assert_allclose(chain.com[1], [0.3, 0, 0], atol=1e-15)
    np.testing.assert_allclose(chain.inertia[1], np.diag([0, 0.12, 0.12]), atol=1e-15)


def test_base_frame_cuts_the_chain() -> None:
    chain = load_chain(DATA / "twisted_chain.urdf", "tool", base_frame="link1")
    assert chain.joint_names == ("j2", "j3", "j4") and chain.base_frame == "link1"


def test_a_tree_branching_after_the_ee_is_accepted_and_lumped(write: Write) -> None:
    fingers = "".join(_joint(f"finger{k}", "tip", f"finger{k}", "prismatic") + _link(f"finger{k}", _inertial(0.5))
                      for k in (1, 2))
    chain = load_chain(write(_arm(extra=fingers)), "tip")
    assert chain.joint_names == ("j1", "j2") and chain.mass.tolist() == [1.0, 2.0]  # the fingers ride on link 2


def test_a_branch_off_the_path_is_ignored_when_the_ee_is_named(write: Write) -> None:
    side = _joint("side_joint", "link1", "side") + _link("side", _inertial(0.5))
    chain = load_chain(write(_arm(extra=side)), "tip")
    assert chain.joint_names == ("j1", "j2") and chain.mass.tolist() == [1.5, 1.0]  # side: rigid on link 1


def test_panda_ee_is_the_tcp_with_hand_and_fingers_on_link7() -> None:
    pytest.importorskip("pinocchio")
    try:
        source = resolve_arm("panda")
    except ConfigError as exc:
        pytest.skip(f"the Panda needs example-robot-data (in the test extra): {exc}")
    chain = load_chain(source.urdf, source.ee_frame)
    assert chain.n == 7 and chain.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert chain.mass[6] == pytest.approx(0.735522 + 0.73 + 2 * 0.015, abs=1e-12)
    assert chain.ee_p == pytest.approx([0, 0, 0.107 + 0.1034])  # the flange, then the TCP
    assert chain.effort.tolist() == [87.0] * 4 + [12.0] * 3
    flange = load_chain(source.urdf, "panda_link8")
    assert np.array_equal(flange.mass, chain.mass) and np.array_equal(flange.inertia, chain.inertia)
    assert source.package_dirs and (source.package_dirs[0] / "example-robot-data").is_dir()
    with pytest.raises(UrdfError) as refused:  # the hand branches into the TCP and two fingers
        load_chain(source.urdf)
    assert str(refused.value) == str(UrdfError("urdf", str(source.urdf), (  # a long path, shortened
        "branches at link 'panda_hand' (into 'panda_hand_tcp', 'panda_leftfinger', 'panda_rightfinger') "
        "before its tip: name the end-effector link with ee_frame")))


# --- every refusal: one line, naming the field and the value ----------------------------------------------


def _refusal(path: pathlib.Path, ee_frame: str | None = None, base_frame: str | None = None) -> str:
    with pytest.raises(ConfigError) as refused:
        load_chain(path, ee_frame, base_frame)
    message = str(refused.value)
    assert "\n" not in message
    return message


def _urdf_says(path: pathlib.Path, reason: str, **frames: str) -> None:
    assert _refusal(path, **frames) == str(UrdfError("urdf", str(path), reason))  # "urdf = '<path>': reason"


def test_refuses_a_closed_loop(write: Write) -> None:
    path = write(_arm(extra=_joint("loop", "base", "link2", "fixed")))
    _urdf_says(path, "link 'link2' has two parents ('j2' and 'loop'): a closed loop, not a serial chain")


def test_refuses_two_links_of_one_name(write: Write) -> None:
    _urdf_says(write(_arm(extra=_link("link1"))), "has two links named 'link1'")


def test_refuses_a_tree_without_a_root(write: Write) -> None:
    path = write(_arm(extra=_joint("loop", "tip", "base", "fixed")))
    _urdf_says(path, "has no root link: its joints form a loop")


def test_refuses_an_unknown_ee_frame(write: Write) -> None:
    path = write(_arm())
    assert _refusal(path, "hand") == f"ee_frame = 'hand': no such link in {path} (links: 'base', 'link1', " \
                                     "'link2', 'tip')"


def test_refuses_an_unknown_base_frame(write: Write) -> None:
    path = write(_arm())
    assert _refusal(path, base_frame="world").startswith("base_frame = 'world': no such link in ")


def test_refuses_an_ee_not_below_the_base(write: Write) -> None:
    path = write(_arm())
    assert _refusal(path, "link1", "link2") == f"ee_frame = 'link1': is not below base_frame 'link2' in {path}"


def test_refuses_a_chain_without_a_moving_joint(write: Write) -> None:
    path = write(_arm())
    _urdf_says(path, "has no moving joint between base_frame 'link2' and ee_frame 'tip'", base_frame="link2")


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_refuses_floating_and_planar_joints(write: Write, kind: str) -> None:
    _urdf_says(write(_arm(j2=kind)), f"joint 'j2' is {kind}: only revolute, continuous, prismatic and fixed "
                                     "joints make a serial arm")


def test_refuses_an_unknown_joint_type(write: Write) -> None:
    _urdf_says(write(_arm(j2="ball")), "joint 'j2' has type 'ball', not revolute, continuous, prismatic or fixed")


def test_refuses_a_moving_link_without_inertial(write: Write) -> None:
    _urdf_says(write(_arm(link2='<link name="link2"/>')), "moving link 'link2' (joint 'j2') has no <inertial>")


@pytest.mark.parametrize(("value", "reason"), [
    ("0.4 nan 0", "not a finite number"),
    ("0.4 inf 0", "not a finite number"),
    ("0.4 abc 0", "not a number"),
    ("0.4 0", "needs 3 numbers"),
])
def test_refuses_a_bad_number_naming_the_attribute(write: Write, value: str, reason: str) -> None:
    path = write(_arm().replace('xyz="0.4 0 0"', f'xyz="{value}"', 1))
    _urdf_says(path, f"joint 'j1' <origin xyz={value!r}>: {reason}")


def test_refuses_a_bad_mass(write: Write) -> None:
    path = write(_arm(link2=_link("link2", _inertial(mass=math.inf)).replace("inf", "1e400")))
    _urdf_says(path, "link 'link2' <mass value='1e400'>: not a finite number")


def test_refuses_a_bad_limit(write: Write) -> None:
    path = write(_arm(limit='<limit lower="-1" upper="one" effort="10" velocity="2"/>'))
    _urdf_says(path, "joint 'j1' <limit upper='one'>: not a number")


def test_refuses_a_directory(tmp_path: pathlib.Path) -> None:
    _urdf_says(tmp_path, "is a directory, not a URDF file")


def test_refuses_a_missing_file(tmp_path: pathlib.Path) -> None:
    _urdf_says(tmp_path / "nothing.urdf", "no such file")


def test_refuses_malformed_xml(write: Write) -> None:
    path = write(_arm()[:-3])
    message = _refusal(path)
    assert message.startswith(f"urdf = {str(path)!r}: cannot be parsed (not well-formed XML: ")


def test_refuses_a_branch_before_the_tip_without_ee_frame(write: Write) -> None:
    path = write(_arm(extra=_joint("side_joint", "link1", "side") + _link("side")))
    _urdf_says(path, "branches at link 'link1' (into 'link2', 'side') before its tip: name the end-effector "
                     "link with ee_frame")


# --- the catalog ----------------------------------------------------------------------------------------


def test_catalog_names_the_project_arms() -> None:
    assert ARMS == ("two_link", "three_link", "pr_arm", "panda")
    for name in ("two_link", "three_link", "pr_arm"):
        source = resolve_arm(name)
        assert (source.urdf, source.ee_frame, source.package_dirs) == (REPO / "urdf" / f"{name}.urdf", "ee_link", ())
        assert isinstance(load_chain(source.urdf, source.ee_frame), Chain)


def test_catalog_refuses_an_unknown_arm() -> None:
    with pytest.raises(ConfigError) as refused:
        resolve_arm("ur5")
    assert str(refused.value) == "arm = 'ur5': is not a known arm (known: two_link, three_link, pr_arm, panda)"


def test_catalog_says_how_to_install_the_panda(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> importlib.metadata.Distribution:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(catalog_module.importlib.metadata, "distribution", missing)
    with pytest.raises(ConfigError) as refused:
        resolve_arm("panda")
    assert str(refused.value) == "arm = 'panda': needs the example-robot-data package: pip install 'smrac[robots]'"


def test_importing_smrac_robot_loads_no_numba_scipy_or_trimesh() -> None:
    code = "import sys, smrac.robot; print(sorted({'numba', 'scipy', 'trimesh', 'pinocchio'} & set(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
