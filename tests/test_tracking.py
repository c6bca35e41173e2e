"""The end-effector certificate (smrac/certify/tracking.py, two_link.py; docs/safety.md section 8) by brute force.

1. The loop's bound (eq. T4) against the recursion it bounds, run on random and on worst-case inputs.
2. The torque bound (eq. T6) against the controller's own torque at random states of its envelope.
3. The issue's counterexamples: configurations the old certificate called safe are refused, in one line.
4. The claim itself: random configurations the certificate accepts, run on plants at the corners of their
   declared uncertainty under forces at F_max, never leave the box and never saturate.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from smrac import forces, plant
from smrac.arm_models import arm_geometry
from smrac.certify import tracking, two_link
from smrac.cli import main
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.system import build
from tests.support.brute_force import certified_bases, plant_corner, worst_of

ARM = arm_geometry(None)


def _phi(kp: float, kd: float, h: float) -> np.ndarray:
    return np.array([[1.0 - 0.5 * h * h * kp, h - 0.5 * h * h * kd], [-h * kp, 1.0 - h * kd]])


@pytest.mark.parametrize(("kp", "kd", "h"), [(400.0, 40.0, 1e-3), (25.0, 10.0, 1e-2), (2000.0, 30.0, 2e-3)])
def test_the_loop_bound_holds_on_the_recursion_and_is_reached(kp: float, kd: float, h: float) -> None:
    """ẽ_k+1 = Φẽ_k + b(u_k − u_k+1) + ρ_k from rest (eq. T3): random |u| ≤ ā and |ρ| ≤ ρ̄ never pass the bound
    of eq. T4, and the sign pattern that aligns every term with the bound's reaches it to 1e-9."""
    G = tracking.loop_gains(kp, kd, h)
    assert G is not None
    Phi, b = _phi(kp, kd, h), np.array([0.5 * h * h, h])
    a_cap, rho = 7.0, np.array([2e-7, 3e-4])
    rows = np.array([[1.0, 0.0], [0.0, 1.0], [kp, kd]])
    bound = a_cap * G[:, 0] + G[:, 1] * rho[0] + G[:, 2] * rho[1]
    rng = np.random.default_rng(5)
    n = 4000
    for trial in range(20):
        u = rng.choice([-a_cap, a_cap], n) if trial % 2 else rng.uniform(-a_cap, a_cap, n)
        r = rng.uniform(-1.0, 1.0, (n, 2)) * rho
        e, prev, worst = np.zeros(2), 0.0, np.zeros(3)
        for k in range(n):
            e = -b * u[k] if k == 0 else Phi @ e + b * (prev - u[k]) + r[k - 1]
            prev = u[k]
            worst = np.maximum(worst, np.abs(rows @ e))
        assert np.all(worst <= bound * (1 + 1e-12))
    # the worst case for the position row: ẽ_K = −b u_K + Σ (Φ^{i−1} − Φ^i) b u_K−i + Σ Φ^j ρ_K−1−j
    K = 6000
    powers = [np.eye(2)]
    for _ in range(K + 1):
        powers.append(Phi @ powers[-1])
    u = np.zeros(K + 1)
    u[K] = -a_cap * np.sign(b[0])
    for i in range(1, K + 1):
        u[K - i] = a_cap * np.sign(((powers[i - 1] - powers[i]) @ b)[0])
    r = np.array([rho * np.sign(powers[j][0]) for j in range(K)])[::-1]  # r[K−1−j] aligned with Φ^j's row
    e, prev = np.zeros(2), 0.0
    for k in range(K + 1):
        e = -b * u[k] if k == 0 else Phi @ e + b * (prev - u[k]) + r[k - 1]
        prev = u[k]
    assert e[0] == pytest.approx(bound[0], rel=1e-9)


def test_the_torque_bound_holds_at_random_states_of_its_envelope() -> None:
    """Eq. T6 against the controller's torque, the compiled kernel's, at 20 000 random states."""
    config = SimConfig(payload_max=0.3, mass_tolerance=0.1, sensor_error=0.5)
    m = plant.arm_model(config, ARM)
    radii, speed, accel = (0.35, 1.6), 1.2, 14.0
    bound, _ = two_link.torque_bound(m, radii, 1.0, speed, accel, config.f_max)
    _, _, found = two_link.sample_residuals([m], radii, 1.0, speed, accel, 0.0, n=20_000)
    assert np.all(np.asarray(found) <= bound)
    assert np.all(np.asarray(found) > 0.5 * bound)  # and it is not vacuous


@pytest.mark.parametrize("argv", [
    ["--dt", "0.01", "--kp", "25", "--kd", "10"],
    ["--kp", "0.01", "--kd", "0.2"],
    ["--brake-decel", "40"],
    ["--torque-rate-limit", "1000"],
])
def test_the_issues_counterexamples_are_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """Each was accepted with "holds" while the arm left the box (or needed torque no actuator has)."""
    code = main(["run", "--controller", "certified", "--scenario", "constant", "--force", "20", "0",
                 "--duration", "1", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "has no end-effector certificate here" in err[0]


def test_certify_names_what_fails_and_by_how_much(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certify", "--torque-limit", "60"]) == 4  # the verdict's own exit status (EXIT_NOT_CERTIFIED)
    out = capsys.readouterr().out
    assert "safety (controller certified" in out and "does NOT hold" in out
    assert "fails:" in out and "N·m" in out
    assert "SINGULAR_CLEARANCE" not in out


def _random_config(rng: np.random.Generator) -> SimConfig | None:
    wn, zeta = rng.uniform(5.0, 60.0), rng.uniform(0.6, 1.5)
    L = rng.uniform(0.2, 0.7)
    angle, radius = rng.uniform(0.3, 2.8), rng.uniform(0.6, 1.2)
    a_cap = rng.uniform(2.0, 20.0)
    f_max = rng.uniform(5.0, 30.0)
    K2 = max(f_max / L * 1.3, 20.0)
    try:
        return SimConfig(controller="certified", kp=wn * wn, kd=2.0 * zeta * wn,
                         dt=float(rng.choice([0.0005, 0.001, 0.002, 0.005])), limit=L,
                         x_d=(radius * math.cos(angle), radius * math.sin(angle)), accel_limit=a_cap,
                         brake_decel=rng.uniform(0.5, 1.0) * a_cap, speed_limit=rng.uniform(0.2, 2.0), f_max=f_max,
                         payload_max=float(rng.choice([0.0, rng.uniform(0.0, 0.5)])),
                         mass_tolerance=float(rng.choice([0.0, rng.uniform(0.0, 0.3)])),
                         sensor_error=float(rng.choice([0.0, rng.uniform(0.0, 1.0)])),
                         models=(((0.0, 1.0), (-5.0, -9.0)), ((0.0, 1.0), (-K2, -2.2 * math.sqrt(K2) - 1.0))),
                         gamma1=float(rng.uniform(10.0, 2000.0)), gamma2=float(rng.uniform(50.0, 5000.0)),
                         torque_limit=(float(rng.uniform(40.0, 300.0)),), duration=4.0)
    except ConfigError:
        return None


def test_what_the_certificate_accepts_stays_in_the_box_on_the_corners_of_its_plant_set() -> None:
    """The brute force: seeded random configurations (40 drawn; those the certificate accepts, ten runs each
    on plants at the corners of the declared set with a sensor bias of the declared size, under pushes at
    F_max in eight directions, bang-bang and square waves): the end-effector never leaves the box and the
    commanded torque never passes its limit."""
    rng = np.random.default_rng(11)
    accepted, runs, worst_ee, worst_tau = 0, 0, 0.0, 0.0
    for base in certified_bases(_random_config, rng, 40):
        accepted += 1
        systems = []
        for k in range(10):
            sensor = base.sensor_error * np.array([math.cos(k), math.sin(k)])
            cfg = plant_corner(base, rng, (float(sensor[0]), float(sensor[1])))
            angle = 2.0 * math.pi * k / 8
            table = (forces.step_force(4.0, cfg.dt, cfg.f_max, (math.cos(angle), math.sin(angle))) if k % 3 == 0 else
                     forces.bang_bang(4.0, cfg.dt, cfg.f_max, int(rng.integers(1 << 30)),
                                      mean_hold=float(rng.uniform(0.05, 0.6))) if k % 3 == 1 else
                     forces.square_wave(4.0, cfg.dt, cfg.f_max, float(rng.uniform(0.2, 3.0))))
            systems.append(build(dataclasses.replace(cfg, force="table", force_table=table)))
        n, ee, tau = worst_of(systems)
        runs, worst_ee, worst_tau = runs + n, max(worst_ee, ee), max(worst_tau, tau)
    assert accepted >= 5, f"only {accepted} configurations were certified: the test tests too little"
    assert worst_ee == 0.0
    assert worst_tau <= 1.0
    print(f"{accepted} configurations certified, {runs} runs: 0 mm beyond the box, torque ≤ {worst_tau:.3f} τ_max")


def test_the_sweeps_certified_column_is_the_whole_certificate() -> None:
    """A sweep's `certified` column said True wherever the partition held, whatever the gains or dt."""
    from smrac.certify.verdict import certified_here

    assert certified_here(SimConfig())
    assert not certified_here(SimConfig(kp=0.01, kd=0.2))  # the partition holds, the end-effector's does not
    assert not certified_here(SimConfig(torque_limit=(60.0,)))


def _walk_in_numpy(bound: np.ndarray, steps: np.ndarray, lim: np.ndarray, c: int) -> tuple[int, int]:
    """The walk as numpy states it (the code the compiled ``two_link._widest`` replaced): the oracle."""
    top, step = bound[c].copy(), np.zeros(bound.shape[1])
    if not np.all(top <= lim):
        return -1, -1
    lo = hi = c
    grew = True
    while grew:
        grew = False
        for k in (lo - 1, hi + 1):
            if not 0 <= k < bound.shape[0]:
                continue
            new_top = np.maximum(top, bound[k])
            new_step = np.maximum(step, steps[min(k, lo - 1 if k < lo else hi)])
            if np.all(new_top + new_step <= lim):
                top, step = new_top, new_step
                lo, hi = min(lo, k), max(hi, k)
                grew = True
    return lo, hi


def test_the_compiled_walk_of_the_torque_profile_is_numpys() -> None:
    """Random profiles of 1–7 joints with NaN rows, infinite steps and limits at and around their values:
    the compiled walk stops where numpy's does, and what it returns fits and cannot grow on either side."""
    rng = np.random.default_rng(23)
    for trial in range(400):
        n, joints = int(rng.integers(1, 60)), int(rng.integers(1, 8))
        bound = np.cumsum(rng.normal(size=(n, joints)), axis=0) + rng.uniform(0.0, 5.0)
        if trial % 5 == 0:
            bound[rng.integers(n)] = np.nan
        with np.errstate(invalid="ignore"):
            steps = np.abs(np.diff(bound, axis=0))
        steps[np.isnan(steps)] = math.inf
        lim = np.nanmax(bound, axis=0) * rng.uniform(0.5, 1.2, joints) if trial % 3 else bound[rng.integers(n)]
        c = int(rng.integers(n))
        lo, hi = two_link._widest(bound, steps, lim, c)
        assert (lo, hi) == _walk_in_numpy(bound, steps, lim, c)
        if lo >= 0:
            assert np.all(bound[lo:hi + 1].max(axis=0) + (steps[lo:hi].max(axis=0) if hi > lo else 0.0) <= lim)


def _fixed_points(config: SimConfig, accelerate: bool) -> tuple[tracking.TrackingCertificate, int, object]:
    """The certificate at ``config`` with or without the secant guess, the residual calls it took, and its
    bounds' residual, uncounted (eq. T7)."""
    from smrac.certify.two_link import FILTER_SINGULAR_CLEARANCE
    from smrac.workspace import singular_band

    seen: dict[str, object] = {}
    original = tracking.fixed_point

    def counted(cfg: SimConfig, bounds: tracking.ArmBounds,
                samples: int) -> tuple[object, tracking.TrackingCertificate]:
        asked = bounds.residuals
        calls = [0]

        def residuals(*args: float) -> tuple[float, float, tuple[float, ...]]:
            calls[0] += 1
            return asked(*args)  # type: ignore[arg-type]

        bounds.residuals = residuals  # type: ignore[method-assign]
        seen.update(calls=calls, asked=asked)
        return original(cfg, bounds, samples, accelerate=accelerate)

    two_link.fixed_point = counted  # type: ignore[assignment]
    try:
        _, cert = two_link.certify_tracking(config, ARM, singular_band(ARM)[1] + FILTER_SINGULAR_CLEARANCE)
    finally:
        two_link.fixed_point = original
    return cert, seen["calls"][0], seen["asked"]  # type: ignore[index]


def test_the_secant_guess_ends_where_the_plain_rounds_end_and_its_premise_holds() -> None:
    """The fixed point's secant guess (eq. T7) against the plain rounds on 40 random configurations: the
    same verdict, the margin within 5 %, fewer residuals asked in all; and where the certificate holds, the
    residual asked again at the envelope it reports is within the one it assumed (the induction's premise)."""
    rng = np.random.default_rng(23)
    fast_calls = plain_calls = held = 0
    for _ in range(40):
        config = _random_config(rng)
        if config is None:
            continue
        fast, n_fast, asked = _fixed_points(config, True)
        plain, n_plain, _ = _fixed_points(config, False)
        fast_calls, plain_calls = fast_calls + n_fast, plain_calls + n_plain
        assert fast.holds == plain.holds, (config, fast.failures, plain.failures)
        if not fast.holds:
            continue
        held += 1
        assert fast.margin == pytest.approx(plain.margin, rel=0.05)
        found_x, found_v, _ = asked(fast.radii, fast.speed_bound + fast.velocity_margin, fast.command_accel,  # type: ignore[operator]
                                    config.sensor_error)
        assert tracking.SAMPLE_FACTOR * found_x <= fast.residual[0]
        assert tracking.SAMPLE_FACTOR * found_v <= fast.residual[1]
    assert held >= 5, f"only {held} configurations were certified: the test tests too little"
    assert fast_calls < plain_calls
    print(f"{held} certified; residuals asked: {fast_calls} with the secant guess, {plain_calls} without")
