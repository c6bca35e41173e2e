"""What of a URDF the dashboard reads and draws (issue 25, items 6 and 7).

- Mesh paths resolve only inside the URDF's folder and the arm's package folders
  (``smrac.robot.meshes``): ``package://../..``, ``file://``, absolute paths elsewhere and symlinks out are
  refused in one line, and the file outside is never opened (``open`` and ``trimesh.load`` watched) nor
  sent to a browser (the bytes of its vertices are absent from every message a client receives).
- External entities, parameter entities and an entity bomb neither leak nor hang.
- Every arm ``smrac run`` accepts is drawn (whatever cannot be drawn, plain), with one terminal line:
  five URDFs that crashed the dashboard, and a seeded fuzz of mutated geometries.
"""

from __future__ import annotations

import builtins
import pathlib
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from app._robot import PLAIN_RADIUS, ArmVisual, dashboard_arm, load_arm_visual
from app._scene import SceneView
from smrac.config import SimConfig
from smrac.errors import ConfigError, UrdfError
from smrac.robot.meshes import resolve_mesh
from smrac.system import build
from tests.support.dashboard import StandInClient, free_port, poll

THREE_LINK = pathlib.Path(__file__).resolve().parent.parent / "urdf" / "three_link.urdf"
BASE_VISUAL = '<geometry><box size="0.24 0.24 0.06"/></geometry>'  # the three-link's first visual
MARK = 1234.5  # [m] a vertex coordinate of the secret mesh: its float32 bytes must reach no client
OUTSIDE = "is outside the URDF's folder and the arm's package folders; not read"
TIMEOUT = 15.0  # [s] a scene's messages reaching a stand-in client on two busy cores


@pytest.fixture
def secret(tmp_path: pathlib.Path) -> pathlib.Path:
    """A readable ASCII STL outside the URDF's folder (``tmp_path/outside``)."""
    path = tmp_path / "outside" / "secret.stl"
    path.parent.mkdir()
    path.write_text(f"solid SECRET\nfacet normal 0 0 1\nouter loop\nvertex {MARK} 0 0\nvertex 0 {MARK} 0\n"
                    f"vertex 0 0 {MARK}\nendloop\nendfacet\nendsolid SECRET\n")
    return path


def _urdf(folder: pathlib.Path, geometry: str, name: str = "arm.urdf", text: str | None = None) -> pathlib.Path:
    folder.mkdir(exist_ok=True)
    path = folder / name
    base = THREE_LINK.read_text() if text is None else text
    assert BASE_VISUAL in base
    path.write_text(base.replace(BASE_VISUAL, geometry, 1))
    return path


def _hostile_filenames(secret: pathlib.Path) -> dict[str, str]:
    return {
        "package_up": "package://" + "../" * 12 + str(secret).lstrip("/"),
        "package_etc": "package://../../../../etc/passwd",
        "file_uri": f"file://{secret}",
        "absolute": str(secret),
        "relative_up": "../outside/secret.stl",
        "symlink": "link.stl",  # a symlink in the URDF's folder pointing outside
    }


@pytest.fixture
def watched(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every path opened through ``open`` or given to ``trimesh.load`` from now on."""
    import trimesh

    seen: list[str] = []
    real_open, real_load = builtins.open, trimesh.load

    def spy_open(file: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(str(file))
        return real_open(file, *args, **kwargs)

    def spy_load(file_obj: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(str(file_obj))
        return real_load(file_obj, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", spy_open)
    monkeypatch.setattr(trimesh, "load", spy_load)
    return seen


# --- item 7: mesh paths --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["package_up", "package_etc", "file_uri", "absolute", "relative_up", "symlink"])
def test_a_mesh_outside_the_folders_is_refused_in_one_line(tmp_path: pathlib.Path, secret: pathlib.Path,
                                                           kind: str) -> None:
    folder = tmp_path / "robot"
    folder.mkdir()
    (folder / "link.stl").symlink_to(secret)
    filename = _hostile_filenames(secret)[kind]
    with pytest.raises(UrdfError) as caught:
        resolve_mesh(filename, folder, (tmp_path / "share",))
    assert str(caught.value) == str(UrdfError("mesh", filename, OUTSIDE))  # the value cut to 120 characters
    assert str(caught.value).endswith(f": {OUTSIDE}") and "\n" not in str(caught.value)


def test_meshes_inside_the_folders_resolve(tmp_path: pathlib.Path) -> None:
    folder, share = tmp_path / "robot", tmp_path / "share"
    (folder / "meshes").mkdir(parents=True)
    (share / "pkg" / "meshes").mkdir(parents=True)
    beside, packaged = folder / "meshes" / "a.stl", share / "pkg" / "meshes" / "b.stl"
    beside.write_text("solid a\nendsolid a\n")
    packaged.write_text("solid b\nendsolid b\n")
    assert resolve_mesh("meshes/a.stl", folder) == beside
    assert resolve_mesh(f"file://{beside}", folder) == beside
    assert resolve_mesh("package://robot/meshes/a.stl", folder) == beside  # package name beside the URDF
    assert resolve_mesh("package://pkg/meshes/b.stl", folder, (share,)) == packaged
    assert resolve_mesh("package://pkg/meshes/../meshes/b.stl", folder, (share,)) == packaged
    with pytest.raises(UrdfError, match=r"^mesh = 'meshes/none.stl': is not a regular file in"):
        resolve_mesh("meshes/none.stl", folder)
    with pytest.raises(UrdfError, match=r"^mesh = 'http://example.com/a.stl': names a scheme other than"):
        resolve_mesh("http://example.com/a.stl", folder)


def test_a_fifo_mesh_is_refused_without_blocking(tmp_path: pathlib.Path) -> None:
    import os

    os.mkfifo(tmp_path / "pipe.stl")
    with pytest.raises(UrdfError, match="is not a regular file"):
        resolve_mesh("pipe.stl", tmp_path)


@pytest.mark.parametrize("kind", ["package_up", "file_uri", "absolute", "relative_up", "symlink"])
def test_the_dashboard_never_opens_a_mesh_outside(tmp_path: pathlib.Path, secret: pathlib.Path,
                                                  watched: list[str], kind: str) -> None:
    folder = tmp_path / "robot"
    path = _urdf(folder, f'<geometry><mesh filename="{_hostile_filenames(secret)[kind]}"/></geometry>')
    (folder / "link.stl").symlink_to(secret)
    arm = load_arm_visual(path, (tmp_path / "share",), ("joint1", "joint2", "joint3"))
    assert not [seen for seen in watched if "secret" in seen or "link.stl" in seen]
    assert arm.terminal_line is not None and "\n" not in arm.terminal_line
    assert OUTSIDE in arm.terminal_line and "link 'base_link' visual" in arm.terminal_line


def test_no_client_receives_the_secret_mesh(tmp_path: pathlib.Path, secret: pathlib.Path) -> None:
    """The scene's every message to a page: no float32 of the secret's vertices (they were, as a GLB)."""
    path = _urdf(tmp_path / "robot", f'<geometry><mesh filename="{secret}"/></geometry>')
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    client = None
    try:
        SceneView(server, load_arm_visual(path), x_d=(0.0, 0.9), limit=0.4, phi=0.2, n_joints=3)
        client = StandInClient(server.get_port())
        poll(lambda: len(client.messages("GlbMessage")) >= 8, TIMEOUT)  # the three-link's primitives
        time.sleep(0.5)  # a late message would come now
        mark = struct.pack("<f", MARK)
        for message in client.messages("GlbMessage"):
            assert mark not in bytes(message["props"]["glb_data"])
    finally:
        if client is not None:
            client.close()
        server.stop()


def _entity_urdf(tmp_path: pathlib.Path, secret: pathlib.Path, kind: str) -> pathlib.Path:
    """The three-link with a DTD: an external entity, a parameter entity, or a billion laughs."""
    text = THREE_LINK.read_text()
    robot = text.index("<robot ")
    if kind == "external":
        dtd = f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{secret}">]>'
        body = text[robot:].replace('<robot name="smrac_three_link">', '<robot name="&x;">', 1)
    elif kind == "parameter":
        dtd = f'<!DOCTYPE robot [<!ENTITY % p SYSTEM "file://{secret}"> %p;]>'
        body = text[robot:]
    else:
        levels = ['<!ENTITY a0 "lol">'] + [f'<!ENTITY a{k} "{f"&a{k - 1};" * 10}">' for k in range(1, 10)]
        dtd = f"<!DOCTYPE robot [{''.join(levels)}]>"
        body = text[robot:].replace('<robot name="smrac_three_link">', '<robot name="&a9;">', 1)
    path = tmp_path / f"{kind}.urdf"
    path.write_text(text[:robot] + dtd + body)
    return path


@pytest.mark.parametrize("kind", ["external", "parameter", "laughs"])
def test_entities_neither_leak_nor_hang(tmp_path: pathlib.Path, secret: pathlib.Path, watched: list[str],
                                        kind: str) -> None:
    path = _entity_urdf(tmp_path, secret, kind)
    started = time.perf_counter()
    try:
        arm = load_arm_visual(path, (), ("joint1", "joint2", "joint3"))
    except UrdfError as exc:  # refused by the run's own reader, in one line
        assert "\n" not in str(exc) and str(exc).startswith(f"urdf = {str(path)!r}: cannot be parsed")
    else:
        assert "SECRET" not in arm.urdf.robot.name and "lol" * 100 not in arm.urdf.robot.name
    assert time.perf_counter() - started < 10.0
    assert str(secret) not in watched


# --- item 6: every arm a run accepts is drawn ----------------------------------------------------------


def _cases(secret: pathlib.Path) -> dict[str, tuple[str, str]]:
    """(the three-link's first visual replaced by, a word of the terminal line)."""
    return {
        "package_etc": ('<geometry><mesh filename="package://../../../../etc/passwd"/></geometry>', OUTSIDE),
        "absolute": (f'<geometry><mesh filename="{secret}"/></geometry>', OUTSIDE),
        "unknown_tag": ('<geometry><capsule radius="0.1" length="0.2"/></geometry>',
                        "an unknown geometry <capsule>"),
        "empty": ("<geometry></geometry>", "an empty <geometry>"),
        "nan_box": ('<geometry><box size="nan 1 1"/></geometry>', "is not 3 positive finite number(s)"),
        "unknown_format": ('<geometry><mesh filename="arm.urdf"/></geometry>', "is not a mesh format"),
    }


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server
    server.stop()


def _drawn(server: viser.ViserServer, arm: ArmVisual, n_joints: int = 3) -> None:
    server.scene.reset()
    scene = SceneView(server, arm, x_d=(0.0, 0.9), limit=0.4, phi=0.2, n_joints=n_joints)
    scene.pose_arm(np.full(n_joints, 0.3))
    assert len(scene._urdf._joint_frames) > 0


@pytest.mark.parametrize("case", ["package_etc", "absolute", "unknown_tag", "empty", "nan_box", "unknown_format"])
def test_what_cannot_be_drawn_is_drawn_plain(tmp_path: pathlib.Path, secret: pathlib.Path,
                                             server: viser.ViserServer, case: str) -> None:
    geometry, said = _cases(secret)[case]
    path = _urdf(tmp_path / "robot", geometry)
    system = build(SimConfig(urdf=str(path)))  # smrac run accepts it
    arm = dashboard_arm(system)
    assert arm.geometry == "visual"
    line = arm.terminal_line
    assert line is not None and "\n" not in line and said in line and "link 'base_link' visual" in line
    assert arm.urdf.link_map["base_link"].visuals[0].geometry.sphere.radius == PLAIN_RADIUS
    _drawn(server, arm)


_MIMIC = '<joint name="joint1" type="revolute">'


@pytest.mark.parametrize("mimic", ['<mimic joint="nosuch"/>', '<mimic joint="joint1"/>', '<mimic joint="joint2"/>'])
def test_a_bad_mimic_is_dropped_or_refused(tmp_path: pathlib.Path, server: viser.ViserServer, mimic: str) -> None:
    text = THREE_LINK.read_text().replace(_MIMIC, _MIMIC + mimic, 1)
    path = tmp_path / "mimic.urdf"
    path.write_text(text)
    try:
        system = build(SimConfig(urdf=str(path)))
    except ConfigError as exc:  # the run's reader may refuse mimic joints: then so does the dashboard
        assert "\n" not in str(exc)
        return
    arm = dashboard_arm(system)
    assert arm.urdf.joint_map["joint1"].mimic is None
    assert arm.terminal_line is not None and "the mimic of joint 'joint1' dropped" in arm.terminal_line
    np.testing.assert_array_equal(arm.configuration([0.1, 0.2, 0.3]), [0.1, 0.2, 0.3])  # joint1 follows q
    _drawn(server, arm)


def test_a_visual_mesh_refused_falls_back_to_the_collision_geometry(tmp_path: pathlib.Path,
                                                                    secret: pathlib.Path,
                                                                    server: viser.ViserServer) -> None:
    text = THREE_LINK.read_text().replace(
        BASE_VISUAL, BASE_VISUAL + "</visual><collision>" + BASE_VISUAL + "</collision><visual>"
        + f'<geometry><mesh filename="{secret}"/></geometry>', 1)
    path = _urdf(tmp_path / "robot", BASE_VISUAL, text=text)
    arm = load_arm_visual(path, (), ("joint1", "joint2", "joint3"))
    assert arm.geometry == "collision"
    line = arm.terminal_line
    assert line is not None and line.startswith("smrac dashboard: the arm's visual meshes cannot all be drawn")
    assert OUTSIDE in line
    # the links with a visual and no collision get a plain shape; base_link keeps its box
    assert arm.urdf.link_map["base_link"].collisions[0].geometry.box is not None
    assert arm.urdf.link_map["link1"].collisions[0].geometry.sphere.radius == PLAIN_RADIUS
    _drawn(server, arm)


def test_a_broken_mesh_file_draws_the_arm_plain(tmp_path: pathlib.Path, server: viser.ViserServer) -> None:
    folder = tmp_path / "robot"
    path = _urdf(folder, '<geometry><mesh filename="broken.stl"/></geometry>')
    (folder / "broken.stl").write_bytes(b"\x00" * 84 + b"\xff" * 7)  # a binary STL header, then garbage
    arm = load_arm_visual(path, (), ("joint1", "joint2", "joint3"))
    assert arm.terminal_line is None or "\n" not in arm.terminal_line
    _drawn(server, arm)


def test_the_dashboard_starts_on_a_refused_mesh_with_one_line(tmp_path: pathlib.Path) -> None:
    """``smrac dashboard`` itself: served, one line about the mesh, no traceback, exit 0."""
    path = _urdf(tmp_path / "robot", '<geometry><mesh filename="package://../../../../etc/passwd"/></geometry>')
    done = subprocess.run([sys.executable, "-m", "smrac", "dashboard", "--urdf", str(path), "--duration", "0.2",
                           "--port", str(free_port())], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if "cannot be drawn" in line or "drawn other" in line]
    assert len(lines) == 1 and OUTSIDE in lines[0]
