"""MuJoCo as the plant (``--plant mujoco``): its own URDF parser, RK4, joints, armature, damping and motors.

With every mismatch off it must match our plant to 1e-6 m over 1 s of the paper run (the issue's bar; it
does to rounding). With a heavier plant, a payload, rotor inertia and damping in both, the two plants
still agree: MuJoCo is an independent check of how our plant models each of them. The same holds on any
chain (the planar three-link and the Panda, fingers welded): 1e-9 m over 1 s, and the compare battery's
verdicts on the Panda are the same on either plant.
"""

from __future__ import annotations

import builtins
import dataclasses
import pathlib
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac.cli import main
from smrac.compare import BATTERY, Case, compare, verdicts
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.layout import COL
from smrac.robot import resolve_arm
from smrac.sim import RunResult, run
from smrac.system import build

mujoco = pytest.importorskip("mujoco")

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


# --- any chain: the three-link (planar, redundant) and the Panda (7 joints, its fingers welded) -----------

#: Both plants integrate the same equations with classic RK4 at the same dt, τ and F held over the step,
#: so what is left is rounding in two different dynamics algorithms (our CRBA/RNEA against MuJoCo's),
#: carried by the closed loop for 1 000 steps: measured near 1e-13 m. 1e-9 m is the issue's bar, with room
#: for MuJoCo's diagonalised inertias. A modelling difference is far above it: the Panda's force applied
#: at the hand body's centre of mass, 0.1 m from the ee point, moves the ee by 4e-3 m in this run.
_CHAIN_AGREEMENT = 1e-9
#: A mismatch the controller does not know moves the arm by at least this much [m] in 1 s.
_MISMATCH_EFFECT = 1e-4
_MISMATCH = {"plant_mass_scale": 1.3, "payload": 0.5, "armature": 0.02, "joint_damping": 0.5}


def _chain_config(arm: str, mismatch: bool) -> SimConfig:
    """A one-second run pulled by a hand held off x_d (in x, y and z for the Panda, so that f_z acts)."""
    extra: dict[str, Any] = _MISMATCH if mismatch else {}
    if arm == "three_link":
        return SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, plane="vertical", controller="compliant",
                         duration=1.0, **extra)
    try:
        resolve_arm("panda")
    except ConfigError as exc:  # the robots extra is not installed
        pytest.skip(str(exc))
    return SimConfig(arm="panda", x_d=(0.45, 0.0, 0.45), limit=0.15, controller="compliant", duration=1.0,
                     **extra)


def _hand(cfg: SimConfig) -> NDArray[np.float64]:
    offset = np.array([0.2, -0.15, 0.1][: len(cfg.x_d)])
    return np.tile(np.asarray(cfg.x_d) + offset, (round(cfg.duration / cfg.dt), 1))


def _ee(result: RunResult) -> NDArray[np.float64]:
    return result.log[:, result.system.layout.columns("ee")]


@pytest.mark.parametrize("mismatch", [False, True], ids=["exact", "heavier-payload-armature-damping"])
@pytest.mark.parametrize("arm", ["three_link", "panda"])
def test_mujoco_matches_our_plant_on_a_chain(arm: str, mismatch: bool) -> None:
    cfg = _chain_config(arm, mismatch)
    ours = run(build(cfg), hands=_hand(cfg))
    theirs = run(build(dataclasses.replace(cfg, plant="mujoco")), hands=_hand(cfg))
    assert ours.summary.status == theirs.summary.status == "ok"
    assert ours.log.shape == theirs.log.shape and np.all(np.isfinite(theirs.log))
    assert np.abs(_ee(ours) - _ee(theirs)).max() <= _CHAIN_AGREEMENT
    assert np.abs(ours.column("q1") - theirs.column("q1")).max() <= _CHAIN_AGREEMENT
    assert np.abs(_ee(ours) - _ee(ours)[0]).max() > 0.05  # and the hand did move the arm
    if mismatch:  # the mismatch is real: the heavier plant is far from the exact one
        exact = run(build(_chain_config(arm, False)), hands=_hand(cfg))
        assert np.abs(_ee(ours) - _ee(exact)).max() > _MISMATCH_EFFECT


@pytest.mark.parametrize("arm", ["three_link", "panda"])
def test_the_mujoco_model_is_the_chain(arm: str) -> None:
    """Its joints are the chain's (the Panda's fingers welded), its motors' ctrlrange the torque limits (the
    URDF's effort), its gravity the chain's, its mass the plant's, and the force point the ee frame."""
    from smrac.mujoco_plant import MujocoPlant
    from smrac.robot import forward_kinematics

    cfg = dataclasses.replace(_chain_config(arm, True), plant="mujoco")
    system = build(cfg)
    assert system.arm.arrays is not None
    plant = MujocoPlant(system)
    model, data = plant.model, plant.data
    assert model.nv == model.nu == system.arm.chain.n
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 1], system.arm.chain.effort)
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 0], -system.arm.chain.effort)
    np.testing.assert_array_equal(model.opt.gravity, system.arm.arrays[2])
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and model.opt.timestep == cfg.dt
    moving = model.body_mass[model.body_weldid != 0].sum()  # everything not welded to the world
    assert moving == pytest.approx(1.3 * system.arm.chain.mass.sum() + 0.5, rel=1e-12)
    q = system.initial_state()[system.layout.Q]
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    p, _ = forward_kinematics(system.arm.chain, q)
    np.testing.assert_allclose(data.xipos[plant._tip], p, rtol=0, atol=1e-12)


def _short(case: Case, seconds: float) -> Case:
    """``case`` over its first ``seconds``: the whole battery on two plants fits in a test."""
    def configure(cfg: SimConfig) -> SimConfig:
        return dataclasses.replace(case.configure(cfg), duration=seconds)

    def hands(cfg: SimConfig) -> NDArray[np.float64] | None:
        points = case.hands(cfg)
        return None if points is None else points[: round(seconds / cfg.dt)]

    return Case(case.name, case.kind, configure, hands)


#: [s] of each battery input: long enough for the step, the square wave and the bang-bang to push the
#: unbounded controllers out of the box and for the hand paths to load the spring.
_BATTERY_S = 1.0


def test_the_compare_verdicts_on_the_panda_agree_between_the_plants() -> None:
    base = _chain_config("panda", False)
    battery = [_short(case, _BATTERY_S) for case in BATTERY]
    ours = compare(base, cases=battery)
    theirs = compare(dataclasses.replace(base, plant="mujoco"), cases=battery)
    assert [(r.controller, r.case, r.status) for r in ours] == [(r.controller, r.case, r.status) for r in theirs]
    v_ours, v_theirs = verdicts(ours), verdicts(theirs)
    assert v_ours.keys() == v_theirs.keys()
    for name, mine in v_ours.items():
        for key, value in mine.items():
            other = v_theirs[name][key]
            if isinstance(value, float):  # mm and ratios: to the plants' agreement, and NaN where both are
                assert other == pytest.approx(value, rel=1e-6, abs=1e-6, nan_ok=True), (name, key)
            else:
                assert other == value, (name, key)
    # the battery tells the controllers apart: some are safe on every force here, some are not
    safe = {name: v["safe_on_every_force"] for name, v in v_ours.items()}
    assert any(safe.values()) and not all(safe.values()), safe
