"""The payload's centre of mass (``payload_com``) and the certificate's bound on it (``payload_com_max``).

- The plant's mass matrix with an offset payload is pinocchio's, the payload appended to the URDF's own
  end-effector frame (the Panda, whose frame is rotated, and a three-link whose ee joint is rotated).
- MuJoCo's model carries the same payload: its mass matrix on the Panda, and short runs on the three-link and
  on the built-in two-link (against the two-link run as a chain on our plant, the same law to 1e-10).
- The chain certificate with payload_com_max holds a run whose payload sits on its sphere, and a run beyond
  it is flagged as not covered.
- The built-in two-link's closed forms refuse an offset, and the fields refuse bad values, in one line.
- At payload_com = 0 and payload_com_max = 0 the plant and the certificate's plant set are today's.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib

import numpy as np
import pytest
from numpy.typing import NDArray

from smrac import _result_cache, forces
from smrac.arm_models import payload_ball, plant_chain
from smrac.chain_setup import chain_probe, chain_setup
from smrac.cli import main
from smrac.config import SimConfig
from smrac.controllers import ControllerPlan, uncovered
from smrac.errors import ConfigError
from smrac.robot import load_chain, resolve_arm
from smrac.robot.chain import Chain, mass_matrix
from smrac.sim import run
from smrac.system import System, build
from smrac.urdf import DEFAULT_URDF
from tests.support.brute_force import worst_of

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

Arr = NDArray[np.float64]
_SEED = 20260424
#: M(q) of our plant against pinocchio's: both sum the same rigid bodies, to rounding.
_M_TOLERANCE = 1e-10
#: Our RK4 against MuJoCo's on a one-second run with an offset payload [m]. Measured: 2.7e-14 m on the
#: three-link and 7.3e-14 m on the two-link (this machine): the same integrator on the same rigid bodies.
_RUN_AGREEMENT = 1e-9
#: The offset payload's effect on the same run [m], so that the agreement above is not vacuous.
_OFFSET_EFFECT = 1e-4
OFFSET = (0.12, -0.3, 0.2)  # [m] in the end-effector frame: every component non-zero


def _as_chain(config: SimConfig, chain: Chain) -> System:
    """``config``'s build with ``chain`` set up as a chain (the two-link's URDF, beside its closed forms)."""
    return build(config, setup=chain_setup(config, chain))


def _panda() -> Chain:
    try:
        source = resolve_arm("panda")
    except ConfigError as exc:  # the robots extra is not installed
        pytest.skip(str(exc))
    return load_chain(source.urdf, source.ee_frame)


def _rotated_three_link(tmp_path: pathlib.Path) -> pathlib.Path:
    """The three-link with its end-effector frame turned (rpy 0.4 −0.3 0.7): ee_R is no longer the identity."""
    text = resolve_arm("three_link").urdf.read_text()
    ee = '<origin xyz="0.5 0 0" rpy="0 0 0"/>'
    assert text.count(ee) == 1
    path = tmp_path / "three_link_turned.urdf"
    path.write_text(text.replace(ee, '<origin xyz="0.5 0 0" rpy="0.4 -0.3 0.7"/>'))
    return path


def _with_plant(chain: Chain, config: SimConfig) -> Chain:
    """``chain`` with the plant's masses (smrac.arm_models.plant_chain): what mass_matrix reads."""
    arrays = plant_chain(config, chain)
    return dataclasses.replace(chain, mass=arrays[4], com=arrays[5], inertia=arrays[6])


def _pinocchio_M(chain: Chain, scale: float, payload: float, offset: tuple[float, ...], qs: Arr) -> list[Arr]:
    """pinocchio's M(q) of ``chain``'s URDF (joints off the chain locked at 0), every body's mass and inertia ×
    ``scale``, with a point mass appended to the end-effector frame's joint at that frame's placement · offset."""
    model = pin.buildModelFromUrdf(str(chain.path))
    off = [model.getJointId(name) for name in model.names[1:] if name not in chain.joint_names]
    if off:
        model = pin.buildReducedModel(model, off, pin.neutral(model))
    for i in range(1, model.njoints):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(body.mass * scale, body.lever, body.inertia * scale)
    frame = model.frames[model.getFrameId(chain.ee_frame)]
    where = frame.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=np.float64))
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(payload, np.zeros(3), np.zeros((3, 3))), where)
    data = model.createData()
    out = []
    for q in qs:
        M = pin.crba(model, data, q)
        out.append(np.triu(M) + np.triu(M, 1).T)
    return out


@pytest.mark.parametrize("arm", ["panda", "turned_three_link"])
def test_the_plants_mass_matrix_with_an_offset_payload_is_pinocchios(arm: str, tmp_path: pathlib.Path) -> None:
    chain = _panda() if arm == "panda" else load_chain(_rotated_three_link(tmp_path), "ee_link")
    assert not np.allclose(chain.ee_R, np.eye(3))  # the offset must be turned into the last joint's frame
    rng = np.random.default_rng(_SEED)
    qs = rng.uniform(-1.5, 1.5, (6, chain.n))
    payload = 0.7
    for offset in (OFFSET, (0.0, 0.0, 0.0)):
        ours = _with_plant(chain, SimConfig(payload=payload, payload_com=offset, plant_mass_scale=1.2))
        theirs = _pinocchio_M(chain, 1.2, payload, offset, qs)
        for q, M in zip(qs, theirs, strict=True):
            mine = mass_matrix(ours, q)
            assert np.all(np.isfinite(mine))
            np.testing.assert_allclose(mine, M, rtol=0, atol=_M_TOLERANCE * max(1.0, float(np.abs(M).max())))
    # and the offset is felt: the same payload at the end-effector point gives another M
    at_point = _with_plant(chain, SimConfig(payload=payload))
    offset_one = _with_plant(chain, SimConfig(payload=payload, payload_com=OFFSET))
    assert np.abs(mass_matrix(offset_one, qs[0]) - mass_matrix(at_point, qs[0])).max() > 0.01


def test_a_planar_arms_offset_across_its_plane_changes_nothing() -> None:
    """A planar arm's joints turn about the base's z (the three-link's ee frame keeps it): a payload's z in that
    frame moves neither its lever in the plane nor the moment of inertia about z, so it is taken, not refused."""
    chain = load_chain(resolve_arm("three_link").urdf, "ee_link")
    assert np.array_equal(chain.ee_R, np.eye(3))
    q = np.random.default_rng(_SEED).uniform(-1.5, 1.5, chain.n)
    flat = mass_matrix(_with_plant(chain, SimConfig(payload=0.7, payload_com=(0.12, -0.3))), q)
    lifted = mass_matrix(_with_plant(chain, SimConfig(payload=0.7, payload_com=(0.12, -0.3, 0.5))), q)
    np.testing.assert_allclose(lifted, flat, rtol=0, atol=1e-12)


def test_mujocos_payload_is_the_plants_on_the_panda() -> None:
    """MuJoCo's mass matrix (mj_fullM) of the model smrac.mujoco_plant compiles, with the payload at OFFSET in
    the Panda's rotated end-effector frame, is our plant's."""
    from smrac.mujoco_plant import MujocoPlant

    _panda()
    config = SimConfig(arm="panda", x_d=(0.45, 0.0, 0.45), limit=0.15, controller="compliant", plant="mujoco",
                       payload=0.7, payload_com=OFFSET, duration=0.1)
    system = build(config)
    assert system.arm.arrays is not None
    plant = MujocoPlant(system)
    ours = dataclasses.replace(system.arm.chain, mass=system.arm.arrays[1][4], com=system.arm.arrays[1][5],
                               inertia=system.arm.arrays[1][6])
    rng = np.random.default_rng(_SEED)
    for q in rng.uniform(-1.5, 1.5, (4, system.arm.chain.n)):
        plant.data.qpos[:] = q
        mujoco.mj_forward(plant.model, plant.data)
        M = np.zeros((plant.model.nv, plant.model.nv))
        mujoco.mj_fullM(plant.model, plant.data, M)
        np.testing.assert_allclose(mass_matrix(ours, q), M, rtol=0, atol=_M_TOLERANCE * float(np.abs(M).max()))


def _hand(config: SimConfig) -> Arr:
    return np.tile(np.asarray(config.x_d) + np.array([0.2, -0.15]), (round(config.duration / config.dt), 1))


def test_mujoco_and_our_plant_agree_with_an_offset_payload_on_the_three_link() -> None:
    base = SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, plane="vertical", controller="compliant",
                     duration=1.0, payload=0.5, payload_com=OFFSET)
    ours = run(build(base), hands=_hand(base))
    theirs = run(build(dataclasses.replace(base, plant="mujoco")), hands=_hand(base))
    at_point = run(build(dataclasses.replace(base, payload_com=(0.0, 0.0))), hands=_hand(base))
    ee = ours.system.layout.columns("ee")
    assert ours.summary.status == theirs.summary.status == "ok" and np.all(np.isfinite(theirs.log))
    assert np.abs(ours.log[:, ee] - theirs.log[:, ee]).max() <= _RUN_AGREEMENT
    assert np.abs(ours.log[:, ee] - at_point.log[:, ee]).max() > _OFFSET_EFFECT


def test_mujoco_carries_the_offset_on_the_built_in_two_link() -> None:
    """The built-in two-link runs its closed forms, which cannot hold an offset; MuJoCo can: its run follows
    the two-link run as a chain on our plant (the same law, smrac.robot's plant with the payload lumped)."""
    base = SimConfig(duration=1.0, controller="compliant", plane="vertical", payload=0.3, payload_com=(0.6, 0.0))
    theirs = run(build(dataclasses.replace(base, plant="mujoco")), hands=_hand(base))
    assert theirs.system.arm.arrays is None  # the closed forms, with MuJoCo as the plant
    ours = run(_as_chain(base, load_chain(DEFAULT_URDF)), hands=_hand(base))
    at_point = run(_as_chain(dataclasses.replace(base, payload_com=(0.0, 0.0)), load_chain(DEFAULT_URDF)),
                   hands=_hand(base))
    ee = ours.system.layout.columns("ee")
    assert ours.summary.status == theirs.summary.status == "ok" and np.all(np.isfinite(theirs.log))
    assert np.abs(ours.log[:, ee] - theirs.log[:, ee]).max() <= _RUN_AGREEMENT
    assert np.abs(ours.log[:, ee] - at_point.log[:, ee]).max() > _OFFSET_EFFECT


#: The three-link at its catalogued box, where its certificate holds with an offset payload (0.1 kg, 0.1 m).
_CERTIFIED = SimConfig(arm="three_link", x_d=resolve_arm("three_link").x_d or (0.0, 0.9),
                       limit=resolve_arm("three_link").limit or 0.25, controller="certified", f_max=5.0,
                       accel_limit=3.0, brake_decel=3.0, speed_limit=0.5, payload_max=0.1, payload_com_max=0.1,
                       duration=3.0)


def _plan(system: System) -> ControllerPlan:
    assert system.plan is not None
    return system.plan


def test_the_certificate_covers_a_payload_on_its_sphere_and_flags_one_beyond() -> None:
    """Built with the certificate (it holds), then run with 0.1 kg on the sphere of radius payload_com_max: at
    a diagonal (sampled) and at a point between the samples, under a held push and bang-bang at F_max. The
    end-effector stays in the box and the torque within its limits. A centre of mass beyond the sphere is not
    covered, and the run says so."""
    R = _CERTIFIED.payload_com_max
    d = R / math.sqrt(3.0)
    between = (R * math.cos(0.5) * math.cos(0.3), R * math.sin(0.5) * math.cos(0.3), R * math.sin(0.3))
    systems = []
    for k, where in enumerate([(d, d, -d), (-d, d, d), between, (0.0, -R, 0.0)]):
        cfg = dataclasses.replace(_CERTIFIED, payload=_CERTIFIED.payload_max, payload_com=where)
        assert uncovered(cfg) == ()
        table = (forces.step_force(3.0, cfg.dt, cfg.f_max, (math.cos(k), math.sin(k))) if k % 2 == 0
                 else forces.bang_bang(3.0, cfg.dt, cfg.f_max, _SEED + k, mean_hold=0.3))
        systems.append(build(dataclasses.replace(cfg, force="table", force_table=table)))
    runs, beyond_mm, torque_ratio = worst_of(systems)
    assert runs == 4 and beyond_mm == 0.0 and torque_ratio <= 1.0
    # the certificate did take the sphere: its margin is wider than for the same payload at the end-effector
    # (measured: 5.06 mm against 2.50 mm)
    sphere, at_point = (_plan(systems[0]).tracking,
                        _plan(build(dataclasses.replace(_CERTIFIED, payload_com_max=0.0))).tracking)
    assert sphere is not None and at_point is not None
    assert sphere.margin > 1.5 * at_point.margin
    outside = dataclasses.replace(_CERTIFIED, payload=0.1, payload_com=(0.0, 0.0, 0.11))
    expected = ("the plant's payload has its centre of mass 0.11 m from the end-effector, beyond payload_com_max "
                "= 0.1 m: the certificate does not cover this run")
    assert uncovered(outside) == (expected,)
    assert expected in _plan(build(outside)).notes
    assert uncovered(dataclasses.replace(outside, payload=0.0)) == ()  # no payload, nothing to place


def test_the_certificates_plant_set_samples_the_sphere_and_is_todays_at_zero() -> None:
    probe = chain_probe(dataclasses.replace(_CERTIFIED, payload_com_max=0.0, mass_tolerance=0.1))
    assert probe is not None
    chain = probe.chain
    today = [(s, p) for s in (0.9, 1.1) for p in (0.0, 0.1)]
    assert [(s, p) for _, s, p in probe.vertices] == today
    for (arrays, s, p) in probe.vertices:  # at the end-effector point, as before payload_com
        mass = chain.mass * s
        mass[-1] += p
        np.testing.assert_array_equal(arrays[4], mass)
        lumped = (chain.mass[-1] * s * chain.com[-1] + p * chain.ee_p) / (chain.mass[-1] * s + p)
        np.testing.assert_allclose(arrays[5][-1], lumped, rtol=0, atol=1e-15)
    points = np.array(payload_ball(0.1))
    assert points.shape == (15, 3) and np.array_equal(points[0], np.zeros(3))  # today's, and the sphere's 14
    np.testing.assert_allclose(np.linalg.norm(points[1:], axis=1), 0.1, rtol=1e-15)
    assert np.allclose(points.sum(axis=0), 0.0)  # symmetric: ± along each axis, every diagonal
    assert len({tuple(p) for p in points}) == 15
    assert payload_ball(0.0) == ((0.0, 0.0, 0.0),)
    probe = chain_probe(_CERTIFIED)
    assert probe is not None
    assert [(s, p) for _, s, p in probe.vertices] == [(1.0, 0.0)] + [(1.0, 0.1)] * 15


def test_payload_com_max_is_part_of_the_certificates_key() -> None:
    """The result cache (smrac._result_cache) keys on the whole configuration; the in-process certificate
    cache on its fields, which include payload_com_max and not payload_com (the plant's, checked by uncovered)."""
    from smrac.controllers import _TRACKING_FIELDS

    assert "payload_com_max" in _TRACKING_FIELDS and "payload_com" not in _TRACKING_FIELDS
    a = SimConfig(arm="three_link", x_d=(0.0, 0.9), limit=0.4, payload_max=0.1)
    b = dataclasses.replace(a, payload_com_max=0.05)
    assert _result_cache.key("certify", a, [], sources=pathlib.Path(__file__).parent / "support") != \
        _result_cache.key("certify", b, [], sources=pathlib.Path(__file__).parent / "support")


def test_the_built_in_two_link_refuses_an_offset_it_cannot_carry(capsys: pytest.CaptureFixture[str]) -> None:
    chains = "(--arm three_link, or a two-joint URDF with rotational inertia, which runs as one)"
    with pytest.raises(ConfigError) as refused:
        build(SimConfig(payload=0.3, payload_com=(0.6, 0.0)))
    assert str(refused.value) == ("payload_com = (0.6, 0.0): the built-in two-link's closed forms hold a payload "
                                  f"at its tip only: run it with --plant mujoco, or on a chain {chains}")
    with pytest.raises(ConfigError) as refused:
        build(SimConfig(urdf=str(DEFAULT_URDF), controller="certified", payload_max=0.3, payload_com_max=0.1))
    assert str(refused.value) == ("payload_com_max = 0.1: the built-in two-link's certificate covers a payload at "
                                  f"its tip only: certify a chain {chains}")
    # certify says it does not hold (exit 4), and why, as for any filter it cannot build
    assert main(["certify", "--payload-max", "0.3", "--payload-com-max", "0.1"]) == 4
    fails = [line for line in capsys.readouterr().out.splitlines() if line.lstrip().startswith("fails:")]
    assert fails == [f"  fails: the filter cannot be built: payload_com_max = 0.1: the built-in two-link's "
                     f"certificate covers a payload at its tip only: certify a chain {chains}"]


@pytest.mark.parametrize(("fields", "message"), [
    (dict(payload_com=(0.1,)), "payload_com = (0.1,): must be 2 or 3 numbers"),
    (dict(payload_com=(0.1, 0.0, 0.0, 0.0)), "payload_com = (0.1, 0.0, 0.0, 0.0): must be 2 or 3 numbers"),
    (dict(payload_com=(0.1, math.nan)), "payload_com = (0.1, nan): must be finite numbers"),
    (dict(payload_com=(True, 0.0)), "payload_com = (True, 0.0): must be numbers, not true or false"),
    (dict(payload_com=(1.5, 1.5, 0.0)), "payload_com = (1.5, 1.5, 0.0): lies 2.121 m from the end-effector, "
                                        "beyond 2 m: that is another arm, not a tool"),
    (dict(payload_com_max=-0.1), "payload_com_max = -0.1: must lie in [0, 2] m"),
    (dict(payload_com_max=2.5), "payload_com_max = 2.5: must lie in [0, 2] m"),
    (dict(payload_com_max=math.inf), "payload_com_max = inf: must be finite"),
    (dict(payload_com_max="0.1"), "payload_com_max = '0.1': must be a number"),
])
def test_the_fields_refuse_bad_values_in_one_line(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as refused:
        SimConfig(**fields)  # type: ignore[arg-type]
    assert str(refused.value) == message


def test_the_flags_set_the_fields() -> None:
    from smrac.cli._flags import add_config_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    args = parser.parse_args(["--payload-com", "0.1", "-0.2", "0.05", "--payload-com-max", "0.3"])
    config = config_from_args(args)
    assert (config.payload_com, config.payload_com_max) == ((0.1, -0.2, 0.05), 0.3)
    assert SimConfig().payload_com == (0.0, 0.0, 0.0) and SimConfig().payload_com_max == 0.0
