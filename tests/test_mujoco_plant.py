"""MuJoCo as the plant (``--plant mujoco``): its own URDF parser, RK4, joints, armature, damping and motors.

With every mismatch off it must match our plant to 1e-6 m over 1 s of the paper run (the issue's bar; it
does to rounding). With a heavier plant, a payload, rotor inertia and damping in both, the two plants
still agree: MuJoCo is an independent check of how our plant models each of them.
"""

from __future__ import annotations

import builtins
import dataclasses
import pathlib
from typing import Any

import numpy as np
import pytest

from smrac.cli import main
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.layout import COL
from smrac.sim import run
from smrac.system import build

pytest.importorskip("mujoco")

EE = [COL["ee_x"], COL["ee_y"]]


def test_mujoco_matches_our_plant_on_the_paper_run() -> None:
    ours = run(build(SimConfig(duration=1.0)))
    theirs = run(build(SimConfig(duration=1.0, plant="mujoco")))
    assert theirs.summary.status == "ok"
    assert np.abs(ours.log[:, EE] - theirs.log[:, EE]).max() <= 1e-6
    assert np.abs(ours.log[:, EE] - theirs.log[:, EE]).max() <= 1e-12  # in fact to rounding


def test_mujoco_agrees_on_a_plant_the_model_does_not_know() -> None:
    mismatch = {"plant_mass_scale": 1.3, "payload": 0.5, "armature": 0.02, "joint_damping": 0.5}
    base = SimConfig(duration=1.0, controller="compliant", force="constant", constant_force=(15.0, 10.0),
                     **mismatch)  # type: ignore[arg-type]
    ours, theirs = run(build(base)), run(build(dataclasses.replace(base, plant="mujoco")))
    exact = run(build(SimConfig(duration=1.0, controller="compliant", force="constant", constant_force=(15.0, 10.0))))
    assert np.abs(ours.log[:, EE] - theirs.log[:, EE]).max() <= 1e-9
    # and the mismatch is real: the heavier plant is 1e-4 m or more from the exact one
    assert np.abs(ours.log[:, EE] - exact.log[:, EE]).max() > 1e-4


def test_mujoco_saturates_at_its_ctrlrange_as_our_actuators_do() -> None:
    cfg = SimConfig(duration=0.5, controller="stiff", force="constant", constant_force=(20.0, 0.0),
                    torque_limit=(12.0,))
    ours = run(build(cfg), raise_on_failure=False)
    theirs = run(build(dataclasses.replace(cfg, plant="mujoco")), raise_on_failure=False)
    assert ours.summary.saturated_fraction > 0.1
    assert np.abs(ours.log[:, EE] - theirs.log[:, EE]).max() <= 1e-9


def test_without_the_package_it_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    real = builtins.__import__

    def no_mujoco(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(ConfigError, match=r"plant = 'mujoco': needs the mujoco package: pip install -e '.\[mujoco\]'"):
        run(build(SimConfig(duration=0.01, plant="mujoco")))
    assert main(["run", "--plant", "mujoco", "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["smrac: error: plant = 'mujoco': needs the mujoco package: pip install -e '.[mujoco]'"]


@pytest.mark.parametrize(("command", "out"), [(["sweep", "--grid", "gamma2=100,200"], "s.parquet"),
                                              (["worst", "--maxiter", "1"], "w.csv")])
def test_the_batch_commands_refuse_the_mujoco_plant(command: list[str], out: str, tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*command, "--plant", "mujoco", "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("smrac: error: plant = 'mujoco'") and "smrac run or smrac compare" in err[-1]
    assert not any("Traceback" in line for line in err)
