"""What the certified controller guarantees for a configuration, and under which assumptions.

The one place where the pieces of docs/safety.md meet: the switching surface's
certificate (:mod:`smrac.certify.partition`), the braking filter's walls (:mod:`smrac.brake`,
:func:`smrac.controllers.filter_walls`) and the inner-loop margin. ``smrac certify``
prints it; the dashboard shows its verdict.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from smrac import brake
from smrac.arm_models import arm_chain
from smrac.arm_setup import arm_setup
from smrac.chain_setup import chain_probe
from smrac.config import SimConfig
from smrac.controllers import certified_partition, certified_walls, sensor_failure, uncovered
from smrac.errors import ConfigError
from smrac.robot.arms import effort_units
from smrac.text import printable

__all__ = ["CHAIN_ASSUMPTIONS", "FILTER_ASSUMPTIONS", "SafetyReport", "safety_report"]

#: What the end-effector guarantee rests on beyond the partition's own assumptions (docs/safety.md, 3 and 8).
FILTER_ASSUMPTIONS = (
    "the admittance plant is the bare unit mass Δ̈ = U (plant_A = [[0, 1], [0, 0]]): the held, filtered "
    "acceleration is integrated exactly (docs/safety.md, eqs. B1-B9)",
    "the reference acceleration is held over each step and capped, |ẍ_r| ≤ accel_limit and |ẋ_r| ≤ speed_limit "
    "per axis; both caps always meet the braking filter's interval (eq. T1)",
    "the human force is |F| ≤ F_max and held over each step; the controller measures F_meas with "
    "|F_meas − F| ≤ sensor_error and saturates it at F_max",
    "the plant is the arm's URDF (with the known tool and rotor_inertia) with every link's mass (on a chain, and "
    "inertia) scaled by one common factor within 1 ± mass_tolerance, a payload of at most payload_max kg with its "
    "centre of mass within payload_com_max m of the end-effector, and an unknown rotor inertia (armature), "
    "viscous damping and Coulomb friction each between 0 and the configured value",
    "every step starts from the state the loop left (the run starts at rest at x_d): a live change of a "
    "setting restarts the argument",
    "the plant's one-step residual ρ̄ is bounded by seeded sampling of the envelope (eq. T5), times "
    "SAMPLE_FACTOR: sampled, not proven",
    "the torque bound (eq. T6) is exact at each point of a q2 grid; between grid points it adds the grid's "
    "largest step: a sampled Lipschitz margin",
)
#: What a chain's certificate samples where the two-link's has closed forms (docs/safety.md, section 9): it
#: replaces the last of FILTER_ASSUMPTIONS.
CHAIN_ASSUMPTIONS = (
    "the configurations of eqs. T5 and T9 are the box's rays from x_d on the initial configuration's IK branch "
    "and, on a redundant arm, seeded points of the self-motion anywhere in the certified joint range (the range "
    "of the rays and of the posture task's rests over the box, widened by joint_allowance), "
    "with the orientation (spatial arms with 6 or more joints) at its target "
    "and the joint speed the law produces from rest plus, on a redundant arm, a self-motion of any speed "
    "|N q̇| ≤ null_speed_limit (q̇ = J̄ ẋ + N q̇, J̄ the dynamically consistent inverse)",
    "on a redundant arm, the posture task's rest is one branch over the box: its rests along the rays and along "
    "loops round the box's faces, each way, agree to 0.05 rad wherever two paths meet, and keep σ_min(J) ≥ "
    "0.05 m (else the box is refused): sampled, not proven",
    "the box is reached at sampled points only (its corners, edge midpoints, face centres and 64 seeded points, "
    "each by continuation along the ray from x_d; 48 seeded points of the self-motion): sampled, not proven",
    "the torque bound (eq. T9) is exact at each of those configurations over the envelope's commands, speeds "
    "and forces; along each ray it adds the largest step between neighbours, between rays nothing: sampled, "
    "not proven",
)


#: What a chain's run checks at every step, where no bound is proven (docs/safety.md, section 9).
CHAIN_CHECKED = (
    "every joint within the certified joint range: the step stops the arm (status 'the safety stop') before it "
    "commands a torque at a configuration outside it, so every torque a run commands is at a configuration "
    "the certificate's range holds",
    "on a redundant arm, the self-motion's speed |N q̇| within null_speed_limit: the step stops the arm (the "
    "safety stop) before it commands a torque past it, so every torque a run commands is at a speed the "
    "samples cover",
    "every commanded torque within its limit: the step stops the arm (the safety stop) before it applies one "
    "that is not; the last line of defence, where the samples missed a configuration",
)


@dataclasses.dataclass(frozen=True)
class SafetyReport:
    """The certified controller's guarantee for one configuration.

    Attributes:
        feasible: the partition, the filter and the end-effector certificate all hold here.
        reason: one line: what holds, or which assumption fails and by how much.
        guarantee: what exactly is guaranteed, in words.
        partition: the certificate of the switching surface (smrac.certify.partition), as a dict.
        tracking: the end-effector's certificate (smrac.certify.tracking), as a dict; empty if not reached.
        filter_walls: per axis (lo, hi) of Δ_1 [m]; empty when infeasible.
        inner_margin, brake_decel: the extra margin [m] and the braking deceleration [m/s²].
        largest_box: when it does not hold: the largest L around x_d (same settings) for which it does,
            NaN if none was found; the configured L when it holds.
        failures: every assumption that fails, one line each.
        assumptions: every assumption, the partition's and the end-effector's.
        sampled: on a chain, what of the certificate is sampled where the two-link's is derived (one line
            each; empty for the two-link arm).
        checked: what the run checks at every step instead (one line each: a chain's joint range).
        uncovered: what of this configuration's own plant lies outside the declared set (one line each): the
            guarantee is for the declared set, not for this plant.
    """

    feasible: bool
    reason: str
    guarantee: str
    partition: dict[str, Any]
    tracking: dict[str, Any]
    filter_walls: tuple[tuple[float, float], ...]
    inner_margin: float
    brake_decel: float
    largest_box: float
    failures: tuple[str, ...]
    assumptions: tuple[str, ...]
    sampled: tuple[str, ...] = ()
    checked: tuple[str, ...] = ()
    uncovered: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["filter_walls"] = [list(w) for w in self.filter_walls]
        return out


def safety_report(config: SimConfig, *, search_box: bool = True,
                  progress: Callable[[str], None] | None = None) -> SafetyReport:
    """The guarantee of ``controller = certified`` for ``config`` (``search_box``: when it fails, also look
    for the largest L around x_d that holds, telling ``progress`` what it tries)."""
    cert, raised = certified_partition(config)
    phi_note = "" if raised is None else f" (at φ = {raised:.4g}, the smallest that holds at dt = {config.dt:g} s)"
    failures: list[str] = [] if cert.feasible else [f"the switching surface: {cert.reason}"]
    sensor = sensor_failure(config)
    if sensor is not None:
        failures.append(f"the sensor: {sensor}")
    walls: tuple[tuple[float, float], ...] = ()
    tracking: dict[str, Any] = {}
    tracked = None
    probe = None
    on_chain = arm_chain(config) is not None
    try:
        probe = chain_probe(config) if on_chain else None  # for the guarantee's count of samples
        walls, tracked = certified_walls(config, probe or arm_setup(config).plan_arm(config))
        tracking = dataclasses.asdict(tracked)
        failures.extend(tracked.failures)
        for lo, hi in walls:
            brake.validate(lo, hi, float(config.brake_decel), float(config.dt))
    except ConfigError as exc:
        if cert.feasible or exc.field != "controller":  # on a chain a failed partition fails the probe too: said
            failures.append(f"the filter cannot be built: {exc}")
    feasible = not failures
    guarantee = "none"
    if feasible and tracked is not None:
        box = ", ".join(f"{lo:+.4g} ≤ Δ_1{ax} ≤ {hi:+.4g} m" for ax, (lo, hi) in zip("xyz", walls, strict=False))
        units = effort_units(probe.chain if probe is not None else None)
        limits = (", ".join(f"{t:g}" for t in tracked.torque_limit) + f" {units[0]}" if len(set(units)) == 1 else
                  ", ".join(f"{t:g} {unit}" for t, unit in zip(tracked.torque_limit, units, strict=True)))
        guarantee = (f"for every human force with |F| ≤ {config.f_max:g} N and every plant within the declared "
                     f"uncertainty: x_r stays in {box} at every step (exact), the end-effector within "
                     f"{tracked.margin * 1e3:.4g} mm of it (eq. T4), so within ±L = ±{config.limit:g} m of x_d, and "
                     f"the commanded torque within the limits ({limits}; bound {tracked.torque_ratio:.3f} of "
                     f"τ_max); the reference model switches on |Δ_m1 + {cert.velocity_gain:.4g} s·Δ_m2| = "
                     f"{cert.threshold:.5g} m{phi_note} and stays within {cert.position_bound:.6g} m while the "
                     "filter is idle")
        if probe is not None:
            guarantee += (f"; on {printable(probe.chain.name)} the torque and the residual are bounded over "
                          f"{probe.configurations.shape[0] * probe.configurations.shape[1]} sampled configurations "
                          "of the box (what is sampled: smrac certify --details)")
    searched = search_box and not on_chain
    largest = float(config.limit) if feasible else (_largest_box(config, progress) if searched else math.nan)
    held = "holds on sampled configurations (docs/safety.md, section 9)" if on_chain else "holds"
    reason = (held if feasible else failures[0]) if failures or feasible else cert.reason
    return SafetyReport(feasible=feasible, reason=reason, guarantee=guarantee, partition=cert.as_dict(),
                        tracking=tracking, filter_walls=walls, inner_margin=float(config.inner_margin),
                        brake_decel=float(config.brake_decel), largest_box=largest, failures=tuple(failures),
                        assumptions=(*cert.assumptions, *(FILTER_ASSUMPTIONS[:-1] if on_chain else
                                                          FILTER_ASSUMPTIONS), *_plant_assumption(config)),
                        sampled=(*CHAIN_ASSUMPTIONS, *_payload_sampled(config)) if on_chain else (),
                        checked=CHAIN_CHECKED if on_chain else (),
                        uncovered=uncovered(config))


def _payload_sampled(config: SimConfig) -> tuple[str, ...]:
    """How a chain's certificate covers the payload's centre of mass (smrac.arm_models.payload_ball)."""
    if not (config.payload_max > 0.0 and config.payload_com_max > 0.0):
        return ()
    return (f"the payload's centre of mass is sampled at the end-effector and at 14 points of the sphere of radius "
            f"payload_com_max = {config.payload_com_max:g} m around it (± along each of its axes and the 8 "
            "diagonals); every other point of the ball is an extreme plant too (the second moment is quadratic in "
            "the offset), and nothing is checked there: sampled, not proven",)


def _plant_assumption(config: SimConfig) -> tuple[str, ...]:
    if config.plant != "mujoco":
        return ()
    return ("the residual is sampled on smrac's own plant and RK4; this run's plant is MuJoCo's, which agrees "
            "with it to about 1e-13 m over 1 s (tests/test_mujoco_plant.py), not to the certificate's bound",)


def _holds(config: SimConfig) -> bool:
    try:
        report = safety_report(config, search_box=False)
    except ConfigError:
        return False
    return report.feasible


def _largest_box(config: SimConfig, progress: Callable[[str], None] | None = None) -> float:
    """The largest L below the configured one around x_d whose certificate holds (to 1 mm; NaN if none).

    A smaller box is not always easier (the stiff model must hold F_max within it, x* = F_max/K_2 ≤ L),
    so L is scanned downward on a grid first, then refined between the last that holds and the one above."""
    L = float(config.limit)
    grid = [L * (1.0 - k / 20.0) for k in range(1, 20)]
    for k, value in enumerate(grid):
        if progress is not None:
            progress(f"certify: the certificate fails at L = {L:g} m; trying L = {value:.3g} m "
                     f"({k + 1} of {len(grid)})")
        if _holds(dataclasses.replace(config, limit=value)):
            lo, hi = value, (L if k == 0 else grid[k - 1])
            while hi - lo > 1e-3:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if _holds(dataclasses.replace(config, limit=mid)) else (lo, mid)
            return lo
    return math.nan
