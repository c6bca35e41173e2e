"""The skeptic's brute force (issue 24, item 5): seeded random configurations of every arm, certified or refused,
and on each certified one long runs at F_max on plants at the corners of its declared set.

For each arm (the built-in two-link, ``three_link``, ``panda``, the planar four-link of
``benchmarks/data/four_link.urdf`` and the prismatic-revolute ``pr_arm``) a configuration is drawn (x_d within
reach, L, F_max, the caps ā, a_b and v̄_c, the PD gains, dt, Γ, the stiff model, the declared plant set:
mass_tolerance, payload_max, sensor_error, rotor inertia, damping and friction; with ``--tools``, on the chains,
also a known tool and a known rotor inertia, both in the model, from a stream of their own so that a seed's other
draws stay as they were) and built with ``controller="certified"``: a refusal is counted, not run. A certified one
is run ``--per-config`` times (30–60 s each, or ``--duration``), one run per corner of its plant set
(``plant_mass_scale`` 1 ± mass_tolerance, ``payload`` 0 or payload_max, a sensor bias of exactly sensor_error in a
random direction), under either

- **bang-bang**: F_max in a random direction, held 0.05–1 s, switched (as benchmarks/long_pushes.py),
- **a wall slide**: F_max pushing out through the box's wall that faces the base, its direction swept back
  and forth along the wall (in 3-D the sweep's direction also turns within the wall's plane), so that the
  reference slides along the wall and into its corners, or
- **a rotation**: F_max turning steadily (the paper's force at F_max, any rate and sense, in 3-D in a random
  plane), so that the reference goes round the box's walls, the far ones too, for tens of seconds.

Each run is checked against what the certificate claims: the end-effector inside the box
(``Summary.ee_violation``), the commanded |τ| ≤ τ_max (``Summary.max_torque_ratio``), the tracking error
``|x_k − x_r,k+1|`` per axis (eq. T4, from the log's ``ee_*`` and ``xr_*`` columns) within the certificate's
derived margin ē (``System.plan.tracking.margin``), and no stop but the safety stops (``LEFT_RANGE``,
``OVER_LIMIT``, and any other status that starts "the safety stop: "), which are safe and counted apart as
"the monitor fired". Anything else is a **break**, printed
at once with a line that reproduces it.

    python benchmarks/brute_force.py [--runs 1000] [--arms two_link,three_link,panda,four_link,pr_arm]
        [--duration S] [--seed 0] [--workers 1] [--per-config 4] [--plant smrac|mujoco] [--time-limit S] [--tools]
    python benchmarks/brute_force.py --replay ARM:CONFIG:RUN [--seed 0] [--duration S] [--tools]
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import dataclasses
import math
import multiprocessing
import pathlib
import sys
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from smrac import controllers, forces
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot.catalog import resolve_arm
from smrac.sim import RunResult, run
from smrac.step import SINGULAR, STATUS
from smrac.system import System, build

__all__ = ["ARMS", "FORCES", "FOUR_LINK", "ConfigOutcome", "RunRecord", "bang_bang", "certify", "draw", "evaluate",
           "force_kind", "rotation", "run_one", "wall_slide"]

FOUR_LINK = pathlib.Path(__file__).resolve().parent / "data" / "four_link.urdf"
ARMS = ("two_link", "three_link", "panda", "four_link", "pr_arm")  # appended: each arm's seeds keep their index
#: [m] the end-effector may pass L by this: the log's x against x_d ± L in float64 (L ≤ 1 m), nothing more.
EE_TOLERANCE = 1e-9
#: |τ|/τ_max and the share of ē may pass 1 by this: float rounding, nothing more.
RATIO_TOLERANCE = 1e-9
#: The forces a configuration's runs take in turn (:func:`force_kind`).
FORCES = ("bang-bang", "wall slide", "rotation")
#: [s] the wall slide's and the rotation's forces are sampled this often (zero-order hold between samples).
SLIDE_STEP = 0.01
#: The safety stops (smrac.step: LEFT_RANGE, OVER_LIMIT, and any later one): their text starts so.
SAFETY_STOP = "the safety stop: "


# --- the draws ---------------------------------------------------------------------------------------------


Matrix2 = tuple[tuple[float, float], tuple[float, float]]


def _stiff_models(f_max: float, L: float, stiffer: float) -> tuple[Matrix2, ...]:
    """The paper's compliant model and a stiff one that holds F_max within L (K2 ≥ ``stiffer`` F_max/L), as the
    suite's brute force draws them (tests/test_tracking.py, where ``stiffer`` = 1.3: the partition's sampled
    loop then often needs a hair more than L)."""
    K2 = max(f_max / L * stiffer, 20.0)
    return ((0.0, 1.0), (-5.0, -9.0)), ((0.0, 1.0), (-K2, -2.2 * math.sqrt(K2) - 1.0))


def _polar(rng: np.random.Generator, radii: tuple[float, float], angles: tuple[float, float]) -> tuple[float, float]:
    r, a = float(rng.uniform(*radii)), float(rng.uniform(*angles))
    return r * math.cos(a), r * math.sin(a)


def _choose(rng: np.random.Generator, p_zero: float, low: float, high: float) -> float:
    """0 with probability ``p_zero``, else uniform in [low, high]."""
    return 0.0 if rng.uniform() < p_zero else float(rng.uniform(low, high))


def _around_home(rng: np.random.Generator, arm: str, limit: tuple[float, float], f_max: tuple[float, float],
                 accel: tuple[float, float], spread: float, speed: tuple[float, float], payload: tuple[float, float],
                 mass: float, sensor: float, planes: bool) -> dict[str, object]:
    """A catalogued arm's draw around its own x_d (±``spread`` per axis): L, F_max and the caps uniform in their
    ranges, then dt, a payload of at most ``payload[1]`` kg (none with probability ``payload[0]``), a mass
    tolerance up to ``mass``, a sensor error up to ``sensor`` N, and the plane if ``planes``; in that order."""
    source = resolve_arm(arm)
    assert source.x_d is not None
    L, f, a = float(rng.uniform(*limit)), float(rng.uniform(*f_max)), float(rng.uniform(*accel))
    x_d = np.asarray(source.x_d) + rng.uniform(-spread, spread, len(source.x_d))
    fields: dict[str, object] = dict(
        arm=arm, x_d=tuple(float(v) for v in x_d), limit=L, f_max=f, accel_limit=a,
        speed_limit=float(rng.uniform(*speed)), dt=float(rng.choice([0.0005, 0.001, 0.002])),
        payload_max=_choose(rng, payload[0], 0.0, payload[1]), mass_tolerance=_choose(rng, 0.4, 0.0, mass),
        sensor_error=_choose(rng, 0.5, 0.0, sensor))
    if planes:
        fields["plane"] = str(rng.choice(["horizontal", "vertical"]))
    return fields


def draw(arm: str, rng: np.random.Generator, tools: np.random.Generator | None = None) -> SimConfig:
    """A random certified-controller configuration of ``arm`` (one of :data:`ARMS`); with ``tools`` (a generator
    of its own), on a chain also a known tool (``tool_mass``, ``tool_com``) and ``rotor_inertia``, each present
    with probability 0.6.

    Raises:
        ConfigError: the draw is not a valid SimConfig (e.g. a PD loop unstable at its dt).
    """
    fields: dict[str, object]
    if arm == "two_link":  # the paper's arm, l1 = l2 = 0.85 m, 330/150 N·m
        L = float(rng.uniform(0.1, 0.6))
        f_max = float(rng.uniform(5.0, 30.0))
        a_cap = float(rng.uniform(2.0, 15.0))
        fields = dict(x_d=_polar(rng, (0.4, 1.35), (0.0, math.pi)), limit=L, f_max=f_max, accel_limit=a_cap,
                      speed_limit=float(rng.uniform(0.2, 1.5)),
                      dt=float(rng.choice([0.0005, 0.001, 0.002, 0.005])),
                      payload_max=_choose(rng, 0.4, 0.0, 0.5), mass_tolerance=_choose(rng, 0.4, 0.0, 0.3),
                      sensor_error=_choose(rng, 0.5, 0.0, 1.0),
                      plane=str(rng.choice(["horizontal", "vertical"])))
        if rng.uniform() < 0.5:
            fields["torque_limit"] = (float(rng.uniform(60.0, 330.0)),)
        wn_range = (8.0, 60.0)
    elif arm in ("three_link", "four_link"):
        spatial_reach = (0.55, 1.3) if arm == "three_link" else (0.5, 1.05)
        angles = (0.9, 2.3) if arm == "three_link" else (0.3, 1.3)  # around where the home posture points
        L = float(rng.uniform(0.1, 0.45) if arm == "three_link" else rng.uniform(0.08, 0.35))
        f_max = float(rng.uniform(2.0, 15.0) if arm == "three_link" else rng.uniform(1.5, 8.0))
        a_cap = float(rng.uniform(1.5, 12.0) if arm == "three_link" else rng.uniform(0.5, 3.0))
        speed = float(rng.uniform(0.2, 1.2) if arm == "three_link" else rng.uniform(0.1, 0.6))
        fields = dict(x_d=_polar(rng, spatial_reach, angles), limit=L, f_max=f_max, accel_limit=a_cap,
                      speed_limit=speed, dt=float(rng.choice([0.0005, 0.001, 0.002])),
                      payload_max=_choose(rng, 0.4, 0.0, 0.6), mass_tolerance=_choose(rng, 0.4, 0.0, 0.2),
                      sensor_error=_choose(rng, 0.5, 0.0, 0.5),
                      plane=str(rng.choice(["horizontal", "vertical"])))
        if arm == "three_link":
            fields["arm"] = arm
        else:
            fields["urdf"] = str(FOUR_LINK)
        wn_range = (10.0, 40.0)
    elif arm == "panda":
        fields = _around_home(rng, arm, (0.04, 0.13), (0.5, 4.0), (0.5, 3.0), 0.06, (0.1, 0.4),
                              (0.5, 0.5), 0.15, 0.4, planes=False)
        wn_range = (10.0, 40.0)
    elif arm == "pr_arm":  # the catalog's prismatic-revolute arm: a 150 N carriage, a 0.6 m link on a 60 N m elbow
        fields = _around_home(rng, arm, (0.05, 0.2), (0.5, 5.0), (0.5, 6.0), 0.1, (0.1, 0.8),
                              (0.4, 0.5), 0.2, 0.4, planes=True)
        wn_range = (10.0, 40.0)
    else:
        raise ConfigError("arms", arm, f"is not one of {', '.join(ARMS)}")
    wn, zeta = float(rng.uniform(*wn_range)), float(rng.uniform(0.7, 1.3))
    fields.update(controller="certified", kp=wn * wn, kd=2.0 * zeta * wn,
                  brake_decel=float(rng.uniform(0.5, 1.0)) * float(fields["accel_limit"]),  # type: ignore[arg-type]
                  models=_stiff_models(float(fields["f_max"]), float(fields["limit"]),  # type: ignore[arg-type]
                                       float(rng.uniform(1.3, 2.0))),
                  gamma1=float(rng.uniform(10.0, 2000.0)), gamma2=float(rng.uniform(50.0, 5000.0)),
                  armature=_choose(rng, 0.6, 0.0, 0.05), joint_damping=_choose(rng, 0.6, 0.0, 0.5),
                  joint_friction=_choose(rng, 0.6, 0.0, 0.3))
    if tools is not None and arm != "two_link":  # the two-link's closed forms carry neither
        heavy = arm == "panda"
        direction = tools.normal(size=3)
        fields.update(tool_mass=_choose(tools, 0.4, 0.0, 1.0 if heavy else 0.5),
                      tool_com=tuple(float(v) for v in direction / np.linalg.norm(direction)
                                     * tools.uniform(0.0, 0.1)),
                      rotor_inertia=_choose(tools, 0.4, 0.0, 0.15 if heavy else 0.05))
    return SimConfig(**fields)  # type: ignore[arg-type]


# --- the forces --------------------------------------------------------------------------------------------


def bang_bang(seed: int, duration: float, f_max: float, axes: int) -> forces.ForceTable:
    """F_max in a random direction (uniform on the circle or sphere), held 0.05–1 s, then another: seeded."""
    rng = np.random.default_rng(seed)
    t = [0.0]
    while t[-1] < duration:
        t.append(t[-1] + float(rng.uniform(0.05, 1.0)))
    d = rng.normal(size=(len(t), axes))
    f = f_max * d / np.linalg.norm(d, axis=1)[:, None]
    f[-1] = 0.0  # the closing row (t >= duration): a table ends with a zero row
    return forces.ForceTable(np.array(t), f, f"bang-bang seed {seed}")


def base_wall(x_d: Sequence[float]) -> NDArray[np.float64]:
    """The outward normal of the box's wall that faces the base: along the axis on which x_d is farthest from
    it, pointing back toward it (on the two-link's default x_d = (0, 0.3) m, −y: the wall the certificate
    moves in, eq. T6)."""
    x = np.asarray(x_d, dtype=np.float64)
    a = int(np.argmax(np.abs(x)))
    n = np.zeros(x.shape[0])
    n[a] = -1.0 if x[a] > 0.0 else 1.0
    return n


def wall_slide(seed: int, duration: float, f_max: float, x_d: Sequence[float]) -> forces.ForceTable:
    """|F| = F_max out through the base-facing wall, its direction swung back and forth along the wall.

    ``F(t) = F_max (cos φ(t) n + sin φ(t) u(t))``, n the wall's outward normal (:func:`base_wall`),
    ``φ(t) = α · tri(t / T + θ)`` a triangle wave of amplitude α ∈ [0.3, 1.4] rad and period T ∈ [1, 8] s; u the
    wall's tangent (in 3-D ``u(t)`` turns within the wall's plane at ω ∈ [0.05, 0.5] rad/s). Seeded.
    """
    rng = np.random.default_rng(seed)
    n = base_wall(x_d)
    axes = n.shape[0]
    alpha, period, phase = float(rng.uniform(0.3, 1.4)), float(rng.uniform(1.0, 8.0)), float(rng.uniform())
    t = np.arange(0.0, duration + SLIDE_STEP, SLIDE_STEP)
    tri = 2.0 * np.abs(2.0 * ((t / period + phase) % 1.0) - 1.0) - 1.0  # in [−1, 1], period T
    phi = alpha * tri
    others = [np.eye(axes)[k] for k in range(axes) if n[k] == 0.0]
    if axes == 2:
        u = np.tile(others[0], (t.shape[0], 1))
    else:
        omega, start = float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.0, 2.0 * math.pi))
        psi = start + omega * t
        u = np.cos(psi)[:, None] * others[0] + np.sin(psi)[:, None] * others[1]
    f = f_max * (np.cos(phi)[:, None] * n + np.sin(phi)[:, None] * u)
    f[-1] = 0.0  # the closing row (t ≈ duration): a table ends with a zero row
    return forces.ForceTable(t, f, f"wall slide seed {seed}")


def rotation(seed: int, duration: float, f_max: float, axes: int) -> forces.ForceTable:
    """|F| = F_max turning at ω ∈ [0.2, 1.5] rad/s (either sense) from a random angle, in 3-D in a random plane
    through the origin. Seeded."""
    rng = np.random.default_rng(seed)
    omega = float(rng.uniform(0.2, 1.5)) * float(rng.choice([-1.0, 1.0]))
    t = np.arange(0.0, duration + SLIDE_STEP, SLIDE_STEP)
    angle = float(rng.uniform(0.0, 2.0 * math.pi)) + omega * t
    e1, e2 = np.eye(axes)[0], np.eye(axes)[1]
    if axes == 3:  # an orthonormal pair spanning a random plane
        e1, e2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
    f = f_max * (np.cos(angle)[:, None] * e1 + np.sin(angle)[:, None] * e2)
    f[-1] = 0.0  # the closing row (t ≈ duration): a table ends with a zero row
    return forces.ForceTable(t, f, f"rotation seed {seed}")


# --- one configuration, its runs -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """What one run did against what the certificate claims.

    Attributes:
        arm, config, index: which run (the configuration's number in its arm's stream, the run's in it).
        force: the force's description ("bang-bang seed …", "wall slide seed …" or "rotation seed …").
        ending: "ok", "monitor" (a safety stop), "singular" or "other" (any other stop).
        status: the run's status as text.
        ee_mm: [mm] the end-effector beyond the box.
        torque_ratio: the largest commanded |τ_j| / τ_max,j.
        tracking_mm: [mm] the largest |x_k − x_r,k+1| on any axis.
        margin_mm: [mm] the certificate's ē.
        seconds: [s] simulated (less than the horizon when the run stopped).
        breaks: what the run did that the certificate says it cannot, one phrase each (empty: none).
        reproduction: one line that builds this run again.
    """

    arm: str
    config: int
    index: int
    force: str
    ending: str
    status: str
    ee_mm: float
    torque_ratio: float
    tracking_mm: float
    margin_mm: float
    seconds: float
    breaks: tuple[str, ...]
    reproduction: str

    @property
    def share(self) -> float:
        """The share of ē the run used."""
        return self.tracking_mm / self.margin_mm if self.margin_mm > 0.0 else math.inf


@dataclasses.dataclass(frozen=True)
class ConfigOutcome:
    """One drawn configuration: ``verdict`` "certified", "refused" (the certificate said no), or "not set up"
    (the draw is no valid configuration: x_d out of reach, a box the IK cannot cover, a PD loop unstable at
    dt, no common P); its reason when not certified; its runs."""

    arm: str
    config: int
    verdict: str
    reason: str
    build_seconds: float
    runs: tuple[RunRecord, ...] = ()


def config_rng(seed: int, arm: str, config: int, run_index: int | None = None) -> np.random.Generator:
    """The generator of a configuration's draw (``run_index`` None) or of one of its runs (−1: which force comes
    first): each its own, so that one run replays without the others."""
    key = [seed, ARMS.index(arm), config] + ([] if run_index is None else [1 + run_index])
    return np.random.default_rng(key)


def force_kind(seed: int, arm: str, config: int, index: int) -> str:
    """Which force run ``index`` of configuration ``config`` pushes with, of :data:`FORCES` (they take turns,
    and which comes first is drawn)."""
    first = int(config_rng(seed, arm, config, -1).integers(len(FORCES)))
    return FORCES[(index + first) % len(FORCES)]


def run_config(base: SimConfig, arm: str, seed: int, config: int, index: int, duration: float | None,
               plant: str) -> SimConfig:
    """Run ``index`` of configuration ``config``: at a corner of the declared plant set (corner ``index`` mod 4
    of mass scale × payload), a sensor bias of exactly sensor_error, and its force (:func:`force_kind`)."""
    rng = config_rng(seed, arm, config, index)
    seconds = float(rng.uniform(30.0, 60.0)) if duration is None else duration
    corner = index % 4
    tol = base.mass_tolerance
    mass_scale = (1.0 - tol, 1.0 + tol)[corner % 2]
    payload = (0.0, base.payload_max)[corner // 2]
    u = rng.normal(size=len(base.x_d))
    bias = tuple(float(v) for v in base.sensor_error * (1.0 - 1e-12) * u / np.linalg.norm(u))
    force_seed = int(rng.integers(1 << 31))
    kind = force_kind(seed, arm, config, index)
    table = (wall_slide(force_seed, seconds, base.f_max, base.x_d) if kind == "wall slide"
             else rotation(force_seed, seconds, base.f_max, len(base.x_d)) if kind == "rotation"
             else bang_bang(force_seed, seconds, base.f_max, len(base.x_d)))
    return dataclasses.replace(base, plant_mass_scale=mass_scale, payload=payload, sensor_bias=bias,
                               force="table", force_table=table, duration=seconds,
                               plant=plant)  # type: ignore[arg-type]


def tracking_error(result: RunResult) -> float:
    """[m] the largest |x_k − x_r,k+1| on any axis (eq. T4: row k holds x_k and x_r,k; x_r,k+1 is row k+1's)."""
    axes = result.system.layout.AXES
    xr = np.column_stack([result.column(f"xr_{ax}") for ax in axes])
    ee = np.column_stack([result.column(f"ee_{ax}") for ax in axes])
    if xr.shape[0] < 2:
        return 0.0
    gap = np.abs(xr[1:] - ee[:-1])
    if not np.all(np.isfinite(gap)):
        return math.inf
    return float(gap.max())


def _ending(result: RunResult) -> str:
    if result.status.ok:
        return "ok"
    if result.status.detail.startswith(SAFETY_STOP):
        return "monitor"
    if result.status.detail == STATUS[SINGULAR]:
        return "singular"
    return "other"


def reproduction(cfg: SimConfig, arm: str, seed: int, config: int, index: int, duration: float | None) -> str:
    """One line: the command that replays the run (``duration``: the sweep's ``--duration``), and the SimConfig
    fields that differ from the defaults."""
    default = SimConfig()
    fields = []
    for f in dataclasses.fields(SimConfig):
        value = getattr(cfg, f.name)
        if f.name in ("force", "force_table") or value == getattr(default, f.name):
            continue
        fields.append(f"{f.name}={value!r}")
    table = cfg.force_table
    force = "" if table is None else f"; force: {table.source}, {cfg.duration!r} s, F_max {cfg.f_max!r} N"
    tools = " --tools" if cfg.tool_mass > 0.0 or cfg.rotor_inertia > 0.0 else ""
    return (f"python benchmarks/brute_force.py --replay {arm}:{config}:{index} --seed {seed}{tools}"
            f"{'' if duration is None else f' --duration {duration!r}'}"
            f"{'' if cfg.plant == 'smrac' else f' --plant {cfg.plant}'}  # SimConfig({', '.join(fields)})"
            f"{force}")


def check_run(system: System, result: RunResult, arm: str, seed: int, config: int, index: int,
              duration: float | None = None) -> RunRecord:
    """The run's record: its figures against the certificate's claims."""
    cfg = system.config
    tracking = system.plan.tracking if system.plan is not None else None
    margin = tracking.margin if tracking is not None else math.nan
    s = result.summary
    ending = _ending(result)
    err = tracking_error(result)
    breaks = []
    if not s.ee_violation <= EE_TOLERANCE:
        breaks.append(f"the end-effector {s.ee_violation * 1e3:.3f} mm beyond the box")
    if not s.max_torque_ratio <= 1.0 + RATIO_TOLERANCE:
        breaks.append(f"|τ| {s.max_torque_ratio:.3f} τ_max")
    if not err <= margin * (1.0 + RATIO_TOLERANCE):
        breaks.append(f"tracking {err * 1e3:.3f} mm > ē = {margin * 1e3:.3f} mm ({err / margin:.2f} ē)")
    if ending in ("singular", "other"):
        breaks.append(f"stopped: {result.status}")
    uncovered = controllers.uncovered(cfg)
    if uncovered:  # the benchmark's own error: a run off the declared set proves nothing
        breaks.append(f"NOT COVERED (benchmark error): {uncovered[0]}")
    table = cfg.force_table
    return RunRecord(arm=arm, config=config, index=index, force="" if table is None else table.source,
                     ending=ending, status=str(result.status), ee_mm=s.ee_violation * 1e3,
                     torque_ratio=s.max_torque_ratio, tracking_mm=err * 1e3, margin_mm=margin * 1e3,
                     seconds=s.sim_time, breaks=tuple(breaks),
                     reproduction=reproduction(cfg, arm, seed, config, index, duration))


def run_one(base: SimConfig, arm: str, seed: int, config: int, index: int, duration: float | None = None,
            plant: str = "smrac") -> RunRecord:
    """Run ``index`` of a certified configuration ``base``, checked (:func:`check_run`)."""
    cfg = run_config(base, arm, seed, config, index, duration, plant)
    system = build(cfg)
    return check_run(system, run(system, raise_on_failure=False), arm, seed, config, index, duration)


def _verdict(base: SimConfig, exc: ConfigError) -> str:
    """"refused" when the certified controller said no, "not set up" when the arm cannot even take the draw (the
    paper's controller, which certifies nothing, is refused too: x_d out of reach, a box the IK cannot cover)."""
    if exc.field == "controller":
        return "refused"
    try:
        build(dataclasses.replace(base, controller="paper", duration=0.0))
    except ConfigError:
        return "not set up"
    return "refused"


def certify(arm: str, seed: int, config: int, tools: bool = False) -> tuple[SimConfig | None, str, str, float]:
    """(the drawn configuration, its verdict, the reason, the build's seconds) of configuration ``config``."""
    start = time.perf_counter()
    extras = np.random.default_rng([seed, ARMS.index(arm), config, 0, 7]) if tools else None
    try:
        base = draw(arm, config_rng(seed, arm, config), extras)
    except ConfigError as exc:
        return None, "not set up", str(exc), time.perf_counter() - start
    try:
        build(base)
    except ConfigError as exc:
        return base, _verdict(base, exc), str(exc), time.perf_counter() - start
    return base, "certified", "", time.perf_counter() - start


def evaluate(arm: str, seed: int, config: int, per_config: int, duration: float | None,
             plant: str = "smrac", tools: bool = False) -> ConfigOutcome:
    """Draw configuration ``config`` of ``arm``, certify it, and run it ``per_config`` times if it is certified."""
    base, verdict, reason, seconds = certify(arm, seed, config, tools)
    if base is None or verdict != "certified":
        return ConfigOutcome(arm, config, verdict, reason, seconds)
    runs = tuple(run_one(base, arm, seed, config, k, duration, plant) for k in range(per_config))
    return ConfigOutcome(arm, config, verdict, reason, seconds, runs)


# --- the sweep ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Tally:
    """One arm's counts and worst figures."""

    drawn: int = 0
    certified: int = 0
    refused: int = 0
    not_set_up: int = 0
    runs: int = 0
    breaks: int = 0
    monitor: int = 0
    worst_share: float = 0.0
    worst_ee: float = 0.0
    worst_tau: float = 0.0
    shares: list[float] = dataclasses.field(default_factory=list)
    endings: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)

    def add(self, outcome: ConfigOutcome) -> None:
        self.drawn += 1
        self.certified += outcome.verdict == "certified"
        self.refused += outcome.verdict == "refused"
        self.not_set_up += outcome.verdict == "not set up"
        for r in outcome.runs:
            self.runs += 1
            self.breaks += bool(r.breaks)
            self.monitor += r.ending == "monitor"
            self.endings[r.status.split(" at t = ")[0][:60]] += 1
            self.shares.append(r.share)
            self.worst_share = max(self.worst_share, r.share)
            self.worst_ee = max(self.worst_ee, r.ee_mm)
            self.worst_tau = max(self.worst_tau, r.torque_ratio)


def table(tallies: dict[str, Tally]) -> str:
    """The per-arm table, with a total row."""
    head = ("arm", "drawn", "certified", "refused", "not set up", "runs", "breaks", "monitor stops",
            "worst share of ē", "worst ee [mm]", "worst |τ|/τ_max")
    rows = []
    total = Tally()
    for arm, t in tallies.items():
        rows.append((arm, t.drawn, t.certified, t.refused, t.not_set_up, t.runs, t.breaks, t.monitor,
                     f"{t.worst_share:.3f}", f"{t.worst_ee:.3f}", f"{t.worst_tau:.3f}"))
        for name in ("drawn", "certified", "refused", "not_set_up", "runs", "breaks", "monitor"):
            setattr(total, name, getattr(total, name) + getattr(t, name))
        total.worst_share = max(total.worst_share, t.worst_share)
        total.worst_ee, total.worst_tau = max(total.worst_ee, t.worst_ee), max(total.worst_tau, t.worst_tau)
    rows.append(("all", total.drawn, total.certified, total.refused, total.not_set_up, total.runs, total.breaks,
                 total.monitor, f"{total.worst_share:.3f}", f"{total.worst_ee:.3f}", f"{total.worst_tau:.3f}"))
    widths = [max(len(str(r[k])) for r in (head, *rows)) for k in range(len(head))]
    lines = [" | ".join(str(v).rjust(w) for v, w in zip(r, widths, strict=True)) for r in (head, *rows)]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def _margin_lines(tallies: dict[str, Tally]) -> Iterator[str]:
    for arm, t in tallies.items():
        if t.shares:
            q = np.quantile(np.array(t.shares), [0.5, 0.9, 1.0])
            yield (f"{arm}: share of the margin ē used: median {q[0]:.3f}, 90 % {q[1]:.3f}, max {q[2]:.3f} "
                   f"over {len(t.shares)} runs")
        for ending, count in sorted(t.endings.items()):
            yield f"    {count:4d} × {ending}"


class _Inline:
    """The executor of ``--workers 1``: each job runs when it is submitted, in this process."""

    def submit(self, fn: Callable[..., ConfigOutcome], *args: object) -> concurrent.futures.Future[ConfigOutcome]:
        future: concurrent.futures.Future[ConfigOutcome] = concurrent.futures.Future()
        future.set_result(fn(*args))
        return future

    def shutdown(self, cancel_futures: bool = False) -> None:
        pass


def sweep(arms: Sequence[str], total_runs: int, seed: int, per_config: int, duration: float | None, plant: str,
          workers: int, time_limit: float, max_draws: int, emit: Callable[[str], None],
          tools: bool = False) -> dict[str, Tally]:
    """Configurations of each arm in turn (the arm with the fewest runs so far, of its share of
    ``total_runs``, next) until every arm has its share, ``max_draws`` draws, or ``time_limit`` seconds."""
    tallies = {arm: Tally() for arm in arms}
    target = math.ceil(total_runs / len(arms))
    next_config = dict.fromkeys(arms, 0)
    in_flight: collections.Counter[str] = collections.Counter()
    start = time.perf_counter()
    executor: concurrent.futures.Executor | _Inline = (
        _Inline() if workers == 1 else
        concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")))
    pending: set[concurrent.futures.Future[ConfigOutcome]] = set()

    def wanted() -> str | None:
        open_arms = [a for a in arms if tallies[a].runs + in_flight[a] * per_config + per_config // 2 < target
                     and next_config[a] < max_draws]
        return min(open_arms, key=lambda a: (tallies[a].runs + in_flight[a] * per_config) / target, default=None)

    try:
        while True:
            while len(pending) < max(1, 2 * workers) and time.perf_counter() - start < time_limit:
                arm = wanted()
                if arm is None:
                    break
                future = executor.submit(evaluate, arm, seed, next_config[arm], per_config, duration, plant, tools)
                next_config[arm] += 1
                in_flight[arm] += 1
                pending.add(future)
                if workers == 1:
                    break  # report it before the next one
            if not pending:
                break
            done, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                pending.discard(future)
                outcome = future.result()
                in_flight[outcome.arm] -= 1
                tallies[outcome.arm].add(outcome)
                _report(outcome, tallies, target * len(arms), time.perf_counter() - start, emit)
    finally:
        executor.shutdown(cancel_futures=True)
    return tallies


def _report(outcome: ConfigOutcome, tallies: dict[str, Tally], total: int, elapsed: float,
            emit: Callable[[str], None]) -> None:
    runs = sum(t.runs for t in tallies.values())
    drawn = sum(t.drawn for t in tallies.values())
    head = f"[{elapsed:6.0f} s, {drawn} drawn, {runs}/{total} runs] {outcome.arm} #{outcome.config}"
    if outcome.verdict != "certified":
        emit(f"{head}: {outcome.verdict} ({outcome.build_seconds:.1f} s): {outcome.reason[:150]}")
        return
    endings = collections.Counter(r.ending for r in outcome.runs)
    worst_share = max((r.share for r in outcome.runs), default=0.0)
    emit(f"{head}: certified ({outcome.build_seconds:.1f} s), ē = {outcome.runs[0].margin_mm:.3f} mm; "
         f"{len(outcome.runs)} runs: " + ", ".join(f"{k} {v}" for k, v in sorted(endings.items()))
         + f"; share of ē ≤ {worst_share:.3f}, ee ≤ {max(r.ee_mm for r in outcome.runs):.3f} mm, "
         f"|τ|/τ_max ≤ {max(r.torque_ratio for r in outcome.runs):.3f}")
    for r in outcome.runs:
        if r.breaks:
            emit(f"  BREAK {r.arm} #{r.config} run {r.index} ({r.force}, {r.status}): {'; '.join(r.breaks)}")
            emit(f"    {r.reproduction}")
        elif r.ending == "monitor":
            emit(f"  monitor {r.arm} #{r.config} run {r.index} ({r.force}): {r.status}")


def replay(spec: str, seed: int, duration: float | None, plant: str, tools: bool = False) -> RunRecord:
    """The run ``ARM:CONFIG:RUN`` again, with its record."""
    try:
        arm, config, index = spec.split(":")
        base, verdict, reason, _ = certify(arm, seed, int(config), tools)
    except ValueError:
        raise SystemExit(f"--replay {spec!r}: expected ARM:CONFIG:RUN") from None
    if base is None or verdict != "certified":
        raise SystemExit(f"{arm} #{config} is {verdict} now: {reason}")
    return run_one(base, arm, seed, int(config), int(index), duration, plant)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1000, help="runs in all, shared out among the arms")
    parser.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated, of {', '.join(ARMS)}")
    parser.add_argument("--duration", type=float, default=None, help="[s] each run's length (default: 30–60 drawn)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="processes (1: this one)")
    parser.add_argument("--per-config", type=int, default=4, help="runs per certified configuration")
    parser.add_argument("--plant", choices=("smrac", "mujoco"), default="smrac",
                        help="the plant the runs drive (mujoco: MuJoCo's integrator; slower, for a subset)")
    parser.add_argument("--time-limit", type=float, default=math.inf, help="[s] draw no more after this")
    parser.add_argument("--max-draws", type=int, default=2000, help="per arm: stop drawing after this many")
    parser.add_argument("--replay", metavar="ARM:CONFIG:RUN", help="run one run again and print its record")
    parser.add_argument("--tools", action="store_true", help="on the chains, draw a known tool and rotor inertia too")
    args = parser.parse_args(argv)
    if args.plant == "mujoco":
        from smrac.mujoco_plant import load_mujoco

        load_mujoco()  # ConfigError naming the extra when it is not installed
    if args.replay:
        record = replay(args.replay, args.seed, args.duration, args.plant, args.tools)
        for name, value in dataclasses.asdict(record).items():
            print(f"{name}: {value}")
        return 1 if record.breaks else 0
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    for arm in arms:
        if arm not in ARMS:
            parser.error(f"--arms: {arm!r} is not one of {', '.join(ARMS)}")
    start = time.perf_counter()
    tallies = sweep(arms, args.runs, args.seed, args.per_config, args.duration, args.plant, args.workers,
                    args.time_limit, args.max_draws, lambda line: print(line, flush=True), args.tools)
    print(f"\n{sum(t.runs for t in tallies.values())} runs in {time.perf_counter() - start:.0f} s (seed {args.seed}, "
          f"plant {args.plant}, {args.workers} worker{'s' if args.workers > 1 else ''})")
    print(table(tallies))
    for line in _margin_lines(tallies):
        print(line)
    return 1 if any(t.breaks for t in tallies.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
