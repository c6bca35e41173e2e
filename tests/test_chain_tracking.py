"""The end-effector certificate on a chain (smrac/chain_tracking.py, docs/safety.md section 9) against brute force.

1. The torque bound (eq. T9) against the controller's own torque, the compiled law's, at random states of
   its envelope on the sampled configurations: never exceeded, and not vacuous.
2. The claim itself, over seeded random configurations of the redundant planar arm and of the Panda: each
   one the certificate accepts, run on plants at the corners of its declared set under pushes at F_max
   (held in random directions, bang-bang, square waves), never leaves the box and never needs more torque
   than the limits.
3. What it refuses, it names: the Panda's catalogued box asks more of joint 2 than 87 N·m at the default
   caps; a rate limit no jump of the force can meet.
4. The faces: `smrac certify` says which parts are sampled; `smrac run --controller certified` runs a chain.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from smrac import forces
from smrac.certify.chain import ChainBounds
from smrac.chain_setup import chain_probe
from smrac.cli import main
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot.catalog import resolve_arm
from smrac.system import build
from tests.support.brute_force import certified_bases, plant_corner, worst_of


def _config(arm: str, **fields: object) -> SimConfig:
    source = resolve_arm(arm)
    base: dict[str, object] = dict(arm=arm, x_d=source.x_d, limit=source.limit, controller="certified")
    base.update(fields)
    return SimConfig(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(("arm", "fields"), [
    ("three_link", dict(f_max=5.0, payload_max=0.3, mass_tolerance=0.1, sensor_error=0.5)),
    ("panda", dict(f_max=1.5, limit=0.1, accel_limit=3.0, brake_decel=3.0, speed_limit=0.5, payload_max=0.5)),
    ("pr_arm", dict(f_max=2.0, accel_limit=5.0, brake_decel=5.0, speed_limit=0.5, payload_max=0.3,
                    mass_tolerance=0.1, sensor_error=0.2)),
])
def test_the_torque_bound_holds_at_random_states_of_its_envelope(arm: str, fields: dict[str, object]) -> None:
    """Eq. T9 against the compiled law's torque at 24 000 random states of the envelope (speeds, commands,
    forces and sensor errors at and within their bounds, on every sampled configuration)."""
    config = _config(arm, **fields)
    probe = chain_probe(config)
    assert probe is not None
    bounds = ChainBounds(probe)
    speed, accel, f_meas = 0.6, 6.0, config.f_max
    bound, _ = bounds.torque((0.0, 0.0), speed, accel, f_meas)
    _, _, found = bounds.residuals((0.0, 0.0), speed, accel, config.sensor_error)
    assert np.all(np.asarray(found) <= bound)
    assert np.max(np.asarray(found) / bound) > 0.5  # and it is not vacuous


def _table3(rng: np.random.Generator, duration: float, f_max: float, kind: int) -> forces.ForceTable:
    """A push at F_max in 3-D: held in one random direction, or switched to a new one at random times."""
    if kind == 0:
        d = rng.normal(size=3)
        return forces.ForceTable(np.array([0.0, duration]), np.array([f_max * d / np.linalg.norm(d), np.zeros(3)]),
                                 "step 3-D")
    times = [0.0]
    while times[-1] < duration:
        times.append(times[-1] + float(rng.exponential(float(rng.uniform(0.05, 0.5)))))
    d = rng.normal(size=(len(times) - 1, 3))
    f = np.vstack([f_max * d / np.linalg.norm(d, axis=1)[:, None], np.zeros(3)])  # closed at times[-1] >= duration
    return forces.ForceTable(np.array(times), f, "bang-bang 3-D")


def _random(arm: str, rng: np.random.Generator) -> SimConfig | None:
    source = resolve_arm(arm)
    assert source.x_d is not None and source.limit is not None
    spatial = len(source.x_d) == 3
    # (L, ẍ_r cap, F_max) ranges [m, m/s², N]: the planar three-link's posture rest folds beyond L ≈ 0.35 m,
    # which the certified controller refuses; the prismatic-revolute arm's 150 N carriage and 60 N m elbow
    # follow a few m/s² only
    L_range, a_range, f_range = {"panda": ((0.05, 0.12), (1.0, 3.0), (1.0, 6.0)),
                                 "pr_arm": ((0.05, 0.15), (1.0, 6.0), (0.5, 4.0))}.get(
        arm, ((0.12, 0.3), (2.0, 12.0), (2.0, 15.0)))
    L = float(rng.uniform(*L_range))
    x_d = tuple(float(v) for v in np.asarray(source.x_d) + rng.uniform(-0.05, 0.05, len(source.x_d)))
    wn, zeta = rng.uniform(10.0, 40.0), rng.uniform(0.7, 1.3)
    a_cap = float(rng.uniform(*a_range))
    f_max = float(rng.uniform(*f_range))
    K2 = max(f_max / L * 1.3, 20.0)
    try:
        return SimConfig(arm=arm, controller="certified", x_d=x_d, limit=L, kp=wn * wn, kd=2.0 * zeta * wn,
                         dt=float(rng.choice([0.0005, 0.001, 0.002])), accel_limit=a_cap,
                         brake_decel=float(rng.uniform(0.5, 1.0)) * a_cap,
                         speed_limit=float(rng.uniform(0.1, 0.4) if spatial else rng.uniform(0.2, 1.5)),
                         f_max=f_max, payload_max=float(rng.choice([0.0, rng.uniform(0.0, 0.8)])),
                         mass_tolerance=float(rng.choice([0.0, rng.uniform(0.0, 0.2)])),
                         sensor_error=float(rng.choice([0.0, rng.uniform(0.0, 0.5)])),
                         models=(((0.0, 1.0), (-5.0, -9.0)), ((0.0, 1.0), (-K2, -2.2 * math.sqrt(K2) - 1.0))),
                         gamma1=float(rng.uniform(10.0, 2000.0)), gamma2=float(rng.uniform(50.0, 5000.0)),
                         armature=float(rng.choice([0.0, rng.uniform(0.0, 0.05)])),
                         joint_damping=float(rng.choice([0.0, rng.uniform(0.0, 0.5)])),
                         joint_friction=float(rng.choice([0.0, rng.uniform(0.0, 0.3)])), duration=3.0,
                         # the Panda's self-motion reached 0.31 rad/s under 60 s of bang-bang
                         null_speed_limit=float(rng.uniform(0.4, 0.8) if spatial else 1.0))
    except ConfigError:
        return None


@pytest.mark.slow
@pytest.mark.parametrize(("arm", "draws", "seed"), [("three_link", 10, 5), ("panda", 8, 7), ("pr_arm", 16, 9)])
def test_what_the_certificate_accepts_stays_in_the_box_on_the_corners_of_its_plant_set(
        arm: str, draws: int, seed: int) -> None:
    """The brute force: seeded random configurations (x_d, L, gains, dt, caps, F_max, the declared plant set);
    those the certificate accepts, six runs each on plants at the corners of the declared set with a sensor
    bias of the declared size, under pushes at F_max: the end-effector never leaves the box and the
    commanded torque never passes its limit."""
    rng = np.random.default_rng(seed)
    rng_run = np.random.default_rng(seed + 1000)  # the runs' own: the draws do not depend on them
    accepted, runs, worst_ee, worst_tau = 0, 0, 0.0, 0.0
    for base in certified_bases(lambda r: _random(arm, r), rng, draws):
        accepted += 1
        na = len(base.x_d)
        systems = []
        for k in range(6):
            u = rng_run.normal(size=na)
            cfg = plant_corner(base, rng_run, tuple(float(v) for v in base.sensor_error * u / np.linalg.norm(u)))
            if na == 3:
                table = _table3(rng_run, 3.0, cfg.f_max, k % 2)
            else:
                angle = float(rng_run.uniform(0.0, 2.0 * math.pi))
                table = (forces.step_force(3.0, cfg.dt, cfg.f_max, (math.cos(angle), math.sin(angle))) if k % 3 == 0
                         else forces.bang_bang(3.0, cfg.dt, cfg.f_max, int(rng_run.integers(1 << 30)),
                                               mean_hold=float(rng_run.uniform(0.05, 0.6))) if k % 3 == 1 else
                         forces.square_wave(3.0, cfg.dt, cfg.f_max, float(rng_run.uniform(0.2, 3.0))))
            systems.append(build(dataclasses.replace(cfg, force="table", force_table=table)))
        n, ee, tau = worst_of(systems)
        runs, worst_ee, worst_tau = runs + n, max(worst_ee, ee), max(worst_tau, tau)
    assert accepted >= 3, f"only {accepted} configurations were certified: the test tests too little"
    assert worst_ee == 0.0
    assert worst_tau <= 1.0
    print(f"{arm}: {accepted} configurations certified, {runs} runs: 0 mm beyond the box, "
          f"torque ≤ {worst_tau:.3f} τ_max")


def test_the_pandas_catalogued_box_is_refused_and_the_joint_named() -> None:
    """At the default caps (ā = 10 m/s², 1 m/s) the 0.15 m box around the Panda's x_d reaches where keeping
    the hand's orientation needs a near-singular wrist: joint 2 would need more than its 87 N·m."""
    with pytest.raises(ConfigError, match=r"joint 2 of panda may need .* beyond its limit 87 N·m"):
        build(_config("panda", f_max=2.0))


def test_a_rate_limit_that_a_jumping_force_breaks_is_refused() -> None:
    with pytest.raises(ConfigError, match="the rate limit is not certified"):
        build(_config("three_link", f_max=5.0, torque_rate_limit=1000.0))


def test_certify_on_a_chain_says_what_is_sampled(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certify", "--arm", "three_link", "--f-max", "5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("smrac certify: holds on sampled configurations (exit 0)")
    assert "; 4 of its parts are sampled, not proven; 3 are checked at run time: smrac certify --details" in out
    assert "torque (eq. T9, sampled configurations)" in out
    assert main(["certify", "--arm", "three_link", "--f-max", "5", "--details"]) == 0
    out = capsys.readouterr().out
    assert "sampled, not proven (a chain" in out and "the dynamically consistent inverse" in out


def test_run_certified_on_a_chain(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--arm", "three_link", "--controller", "certified", "--f-max", "5",
                 "--scenario", "constant", "--force", "5", "0", "--duration", "1"]) == 0
    out = capsys.readouterr().out
    assert "derived tracking margin" in out


def test_a_spatial_arms_sensor_bias_has_three_axes() -> None:
    system = build(SimConfig(arm="panda", x_d=(0.45, 0.0, 0.45), limit=0.15, sensor_bias=(0.1, -0.2, 0.5)))
    m = system.model
    assert (m.sensor_on, m.sensor_bias_x, m.sensor_bias_y, m.sensor_bias_z) == (True, 0.1, -0.2, 0.5)


def test_a_sweeps_certified_column_on_a_chain_is_its_certificate() -> None:
    from smrac.certify.verdict import certified_here

    assert certified_here(_config("three_link", f_max=5.0))
    assert not certified_here(_config("three_link", f_max=5.0, torque_rate_limit=1000.0))
    assert not certified_here(_config("three_link"))  # F_max = 20 N: the partition itself fails at L = 0.25 m


def test_a_prismatic_joints_effort_is_a_force_in_newtons(capsys: pytest.CaptureFixture[str]) -> None:
    """The prismatic-revolute arm's first joint pushes with a force: the run's summary, certify's torque line and
    its guarantee give it in N and the revolute joint's in N·m (all were N·m); the two-link's stay one N·m."""
    from smrac.robot.arms import effort_units

    assert build(SimConfig(arm="pr_arm", duration=0.01)).arm.effort_units == ("N", "N·m")
    assert build(SimConfig(duration=0.01)).arm.effort_units == ("N·m", "N·m")
    assert effort_units(None) == ("N·m", "N·m")
    assert main(["run", "--arm", "pr_arm", "--duration", "0.2"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("  max |τ|: "))
    assert re.match(r"^  max \|τ\|: \d+\.\d\d N, \d+\.\d\d N·m commanded, ", line), line
    assert main(["certify", "--arm", "pr_arm", "--f-max", "2", "--accel-limit", "5", "--brake-decel", "5",
                 "--speed-limit", "0.5"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"bound/limit per joint [\d.]+/150 N, [\d.]+/60 N·m \(largest", out), out
    assert "the commanded torque within the limits (150 N, 60 N·m; bound" in out
    assert main(["run", "--duration", "0.2"]) == 0
    assert re.search(r"  max \|τ\|: \d+\.\d\d, \d+\.\d\d N·m commanded", capsys.readouterr().out)
