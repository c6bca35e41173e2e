"""The dashboard's start on generated URDFs (issue 25, "Done when"): the fuzz of ``tests/test_urdf_fuzz.py``
(every element missing or duplicated, every attribute NaN, negative, huge, zero, empty or not a number,
the joints made cyclic) run on an arm that also has visuals, collisions, a mesh, materials and a mimic
finger. Each file gives what ``smrac run`` gives: the same one-line refusal, or a drawn arm (the scene
built and posed; what cannot be drawn drawn plain, said in one terminal line); never a traceback or a
hang. The counts are printed and recorded as the test's properties.
"""

from __future__ import annotations

import pathlib
import random
from collections.abc import Iterator

import numpy as np
import pytest
import viser

import tests.test_urdf_fuzz as fuzz
from app._robot import dashboard_arm
from app._scene import SceneView
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.system import build
from tests.support.dashboard import free_port

_SEED = 2506
_STL = ("solid m\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\n"
        "endsolid m\n")
_BASE = (fuzz._BASE
         .replace('<robot name="fuzz">', '<robot name="fuzz"><material name="grey"><color rgba="0.5 0.5 0.5 1"/>'
                  '</material>', 1)
         .replace('<link name="base"/>', '<link name="base"><visual><origin xyz="0 0 -0.05"/><geometry>'
                  '<box size="0.2 0.2 0.05"/></geometry><material name="grey"/></visual></link>', 1)
         .replace('izz="0.025"/></inertial></link>', 'izz="0.025"/></inertial><visual><origin xyz="0.2 0 0" '
                  'rpy="0 1.57 0"/><geometry><cylinder radius="0.03" length="0.4"/></geometry></visual>'
                  '<collision><geometry><mesh filename="meshes/part.stl" scale="1 1 1"/></geometry></collision>'
                  '</link>', 1)
         .replace('<link name="tip"/>', '<link name="tip"><visual><geometry><sphere radius="0.02"/></geometry>'
                  '<material name="red"><color rgba="1 0 0 1"/></material></visual></link>', 1)
         .replace('<limit lower="0" upper="0.04" effort="5" velocity="1"/></joint>',
                  '<limit lower="0" upper="0.04" effort="5" velocity="1"/>'
                  '<mimic joint="j2" multiplier="0.01" offset="0"/></joint>', 1))


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server
    server.stop()


def _outcome(path: pathlib.Path, server: viser.ViserServer) -> str:
    """"refused" (one line), or "drawn"; anything else fails the test."""
    with fuzz._within(fuzz._HANG):
        x_d = fuzz._x_d(path)
        try:
            system = build(SimConfig(urdf=str(path), ee_frame=fuzz._EE, x_d=x_d, limit=0.02, duration=0.004))
        except ConfigError as exc:  # what smrac run refuses, the dashboard's start refuses alike
            assert "\n" not in str(exc), str(exc)
            return "refused"
        arm = dashboard_arm(system)  # what it accepts is drawn: a ConfigError here fails the test
        line = arm.terminal_line
        assert line is None or "\n" not in line, line
        server.scene.reset()
        scene = SceneView(server, arm, x_d=x_d, limit=0.02, phi=0.2, n_joints=system.model.n_joints)
        scene.pose_arm(np.full(system.model.n_joints, 0.2))
    return "drawn" if line is None else "drawn, a line said"


def test_the_dashboard_draws_or_refuses_every_generated_urdf(tmp_path: pathlib.Path, server: viser.ViserServer,
                                                             monkeypatch: pytest.MonkeyPatch,
                                                             record_property: pytest.RecordProperty) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "part.stl").write_text(_STL)
    base = tmp_path / "base.urdf"
    base.write_text(_BASE, encoding="utf-8")
    assert _outcome(base, server) == "drawn"
    monkeypatch.setattr(fuzz, "_BASE", _BASE)  # the same mutations, of this arm
    mutants = fuzz._mutants(random.Random(_SEED))
    counts = {"generated": len(mutants), "refused": 0, "drawn": 0, "drawn, a line said": 0, "tracebacks": 0,
              "hangs": 0}
    failures: list[str] = []
    for k, (what, text) in enumerate(mutants):
        path = tmp_path / f"m{k:03d}.urdf"
        path.write_text(text, encoding="utf-8")
        try:
            counts[_outcome(path, server)] += 1
        except TimeoutError:
            counts["hangs"] += 1
            failures.append(f"{what}: hangs")
        except Exception as exc:  # every other exception is the failure being counted
            counts["tracebacks"] += 1
            failures.append(f"{what}: {type(exc).__name__}: {str(exc)[:200]}")
    for key, value in counts.items():
        record_property(key, value)
    print(f"dashboard URDF fuzz (seed {_SEED}): {counts}")
    assert not failures, "\n".join(failures)
    assert counts["drawn"] >= 10 and counts["drawn, a line said"] >= 10 and counts["refused"] >= 40
