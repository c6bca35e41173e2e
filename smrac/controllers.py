"""The controllers one flag apart: the paper's SMRAC, the certified one, and the baselines.

Each is a plan over the same step (:mod:`smrac.step`): which reference models and
partition it runs, whether K_x adapts, and whether the braking filter or the clamp
acts on x_r. :func:`plan` turns a SimConfig into that plan; :func:`smrac.system.build`
compiles it.

=============  ===================================================================
name           what it is
=============  ===================================================================
``paper``      the paper's SMRAC, surface on position only (the default)
``velocity``   SMRAC with the velocity-aware surface c = 1/|λ_f| derived from F_max
``certified``  ``velocity`` plus the braking filter on the plant, hedged, with the
               inner-loop margin: docs/safety.md
``compliant``  a fixed admittance M = 1, D = 9, K = 5: unsafe, transparent
``stiff``      a fixed admittance K = 20, D = 25 everywhere
``clamp``      ``compliant`` with x_r clipped to the box (its jumps in ẋ_r are kept)
``cbf``        ``compliant`` with the braking filter and no switching
=============  ===================================================================
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING

from smrac import brake
from smrac.certify.partition import PartitionCertificate, derive_partition
from smrac.certify.tracking import TrackingArm, TrackingCertificate
from smrac.certify.two_link import FILTER_SINGULAR_CLEARANCE

# re-exported: the faces and smrac.compare read the names here
from smrac.controller_names import CONTROLLER_NAMES, CONTROLLERS, ControllerName
from smrac.errors import ConfigError
from smrac.layout import AXIS_NAMES, N_AXES
from smrac.reference import Cell, Partition

if TYPE_CHECKING:
    from smrac.config import SimConfig

__all__ = ["CONTROLLERS", "CONTROLLER_NAMES", "FILTER_SINGULAR_CLEARANCE", "ControllerName", "ControllerPlan",
           "certified_partition", "filter_walls", "plan"]

#: One cell that holds every Δ_m (0·Δ_m1 + 0·Δ_m2 − 1 ≤ 0): no switching.
#: Relative slack on the certificate's smallest φ, so that the re-derived threshold is strictly inside.
PHI_SLACK = 1e-4
#: [m] the cbf baseline's margin for the arm's tracking: chosen, not derived (certified derives its own).
CBF_MARGIN = 0.005
_EVERYWHERE = Partition(cells=(Cell(rows=((0.0, 0.0, -1.0),), strict=(False,), model=0),))


@dataclasses.dataclass(frozen=True)
class ControllerPlan:
    """What the step runs for a controller.

    Attributes:
        name: the controller.
        models: the reference models A_mi it runs (the compliant one alone for the fixed ones).
        partition: their partition.
        adaptive: K_x,i adapt (eq. `upd`); otherwise they are held at K*_i from t = 0.
        filter_walls: per axis (lo, hi) [m]: the braking filter keeps lo ≤ Δ_1 ≤ hi; None for no
            filter. They are ±(L − inner_margin), and one wall moves in to keep the arm off
            its singular point when the box contains it (:func:`filter_walls`).
        brake: a_b [m/s²] of the filter.
        hedge: the reference model sees the filter's deviation too.
        clamp_bound: x_r is clipped to x_d ± this [m]; None for no clamp.
        accel_cap, speed_cap: the certified controller's caps on |ẍ_r| [m/s²] and |ẋ_r| [m/s] per axis,
            with the acceleration held over each step; None for none.
        certificate: the partition's certificate (velocity, certified), else None.
        tracking: the end-effector's certificate (certified: smrac.certify.tracking), else None.
        notes: what the plan changed from the configuration, one line each (shown by every face).
    """

    name: str
    models: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    partition: Partition | None
    adaptive: bool = True
    filter_walls: tuple[tuple[float, float], ...] | None = None
    brake: float = 1.0
    hedge: bool = False
    clamp_bound: float | None = None
    accel_cap: float | None = None
    speed_cap: float | None = None
    certificate: PartitionCertificate | None = None
    tracking: TrackingCertificate | None = None
    notes: tuple[str, ...] = ()


def _stiffness(model: tuple[tuple[float, float], tuple[float, float]]) -> tuple[float, float]:
    """(K, D) of a unit-mass model A_m = [[0, 1], [−K, −D]]."""
    return -float(model[1][0]), -float(model[1][1])


@functools.lru_cache(maxsize=4096)
def _derive(K2: float, D2: float, L: float, phi: float, f_max: float, dt: float, K1: float,
            D1: float) -> PartitionCertificate:
    """derive_partition once per set of its inputs (~2 ms each, its φ-independent part once per set of
    the others): a sweep over the force, the gains or Γ certifies each (L, φ, F_max, dt) once."""
    return derive_partition(K2, D2, L, phi, f_max, dt, K1=K1, D1=D1)


def certified_partition(config: SimConfig) -> tuple[PartitionCertificate, float | None]:
    """The certificate the velocity-aware controllers run with, and the φ it needed if φ was too small.

    At a coarse dt the sampled loop's one-step overshoot needs a wider margin than φ
    (eq. D5): the certified threshold is then the largest that holds, (1 − φ*) L with φ*
    just above the certificate's smallest.
    """
    models = config.models
    if len(models) != 2:
        raise ConfigError("models", len(models), "the certified partition needs the compliant and the stiff model")
    (K1, D1), (K2, D2) = _stiffness(models[0]), _stiffness(models[1])
    return partition_with_raised_phi(K2, D2, float(config.limit), float(config.phi), float(config.f_max),
                                     float(config.dt), K1, D1)


def partition_with_raised_phi(K2: float, D2: float, L: float, phi: float, f_max: float, dt: float, K1: float,
                              D1: float) -> tuple[PartitionCertificate, float | None]:
    """:func:`certified_partition` of the numbers it reads (no SimConfig to build: a sweep asks it per row)."""
    cert = _derive(K2, D2, L, phi, f_max, dt, K1, D1)
    if not cert.feasible and math.isfinite(cert.recommended_phi) and cert.recommended_phi > phi:
        raised = cert.recommended_phi
        return _derive(K2, D2, L, raised * (1.0 + PHI_SLACK), f_max, dt, K1, D1), raised
    return cert, None


def plan(config: SimConfig, arm: TrackingArm | None) -> ControllerPlan:
    """The plan of ``config.controller`` on ``arm``: the two-link arm, a chain's probe (the certified
    controller's certificate runs on it: smrac.certify.chain), or None for a chain under any other
    controller. ConfigError when it cannot be run as configured."""
    name = config.controller
    models = tuple(config.models)
    limit = float(config.limit)
    if name == "paper":
        return ControllerPlan(name, models, config.partition)
    if name in ("velocity", "certified"):
        if config.partition is not None or config.velocity_gain != 0.0:
            raise ConfigError("controller", name, "derives its partition from F_max; drop --velocity-gain "
                                                  "and any custom partition")
        cert, raised = certified_partition(config)
        notes = [] if raised is None else [
            f"controller {name}: φ = {config.phi:g} is too small for the sampled loop at dt = {config.dt:g} s "
            f"(the one-step overshoot needs φ >= {raised:.4g}); it switches at the certified threshold instead"]
        if not cert.feasible:
            raise ConfigError("controller", name, f"has no certified partition here: {cert.reason}")
        partition = Partition.symmetric(cert.threshold, cert.velocity_gain)
        notes.append(f"controller {name}: switching surface |Δ_m1 + {cert.velocity_gain:.4g} s·Δ_m2| = "
                     f"{cert.threshold:.5g} m, derived from F_max = {config.f_max:g} N")
        if name == "velocity":
            return ControllerPlan(name, models, partition, certificate=cert, notes=tuple(notes))
        if arm is None:
            raise ConfigError("controller", name, "needs the arm's probe for its end-effector certificate "
                                                  "(smrac.chain_setup.chain_probe)")
        sensor = sensor_failure(config)
        if sensor is not None:  # a measurement the certificate does not bound is refused, not run uncovered
            raise ConfigError("sensor_error", config.sensor_error, f"controller {name}: {sensor}")
        walls, tracking = certified_walls(config, arm)
        if not tracking.holds:
            raise ConfigError("controller", name, f"has no end-effector certificate here: {tracking.failures[0]} "
                                                  "(smrac certify lists every assumption)")
        for lo, hi in walls:
            brake.validate(lo, hi, float(config.brake_decel), float(config.dt))
        return ControllerPlan(name, models, partition, filter_walls=walls, brake=float(config.brake_decel),
                              hedge=True, accel_cap=float(config.accel_limit), speed_cap=float(config.speed_limit),
                              certificate=cert, tracking=tracking,
                              notes=(*notes, _tracking_note(walls, tracking, config, arm.sampled),
                                     *uncovered(config)))
    fixed = models[1:2] if name == "stiff" else models[:1]
    if name in ("compliant", "stiff"):
        return ControllerPlan(name, fixed, _EVERYWHERE, adaptive=False)
    if name == "clamp":
        return ControllerPlan(name, fixed, _EVERYWHERE, adaptive=False, clamp_bound=limit)
    if name == "cbf":
        walls = filter_walls(config, arm)
        return ControllerPlan(name, fixed, _EVERYWHERE, adaptive=False, filter_walls=walls,
                              brake=float(config.brake_decel), notes=(_walls_note(walls, config),))
    raise ConfigError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")


def certified_walls(config: SimConfig, arm: TrackingArm) -> tuple[tuple[tuple[float, float], ...],
                                                                 TrackingCertificate]:
    """The certified controller's filter walls and its end-effector certificate (smrac.certify.tracking, or
    smrac.certify.chain on a chain's probe), once per set of the fields they depend on (~1 s each: a sweep
    over Γ or the force certifies each once)."""
    key = tuple(getattr(config, f) for f in _TRACKING_FIELDS)
    found = _TRACKING.get(key)
    if found is None:
        if len(_TRACKING) >= 256:
            _TRACKING.clear()
        found = arm.certify(config)
        _TRACKING[key] = found
    return found


#: The fields the end-effector certificate depends on (the plant's actual payload, mass scale and sensor
#: are not among them: it covers the declared ones, and :func:`uncovered` says when a run's are beyond).
_TRACKING_FIELDS = ("arm", "urdf", "ee_frame", "posture", "posture_kp", "posture_kd", "orient_kp", "orient_kd",
                    "joint_allowance", "null_speed_limit",
                    "plane", "x_d", "kp", "kd", "dt", "limit", "inner_margin", "brake_decel", "accel_limit",
                    "speed_limit", "f_max", "sensor_error", "payload_max", "payload_com_max", "mass_tolerance",
                    "armature",
                    "joint_damping", "joint_friction", "torque_limit", "torque_rate_limit", "elbow")
_TRACKING: dict[tuple[object, ...], tuple[tuple[tuple[float, float], ...], TrackingCertificate]] = {}


#: A declared bound is met within rounding: 1.1 − 1 is 0.10000000000000009 in binary floating point.
_DECLARED_SLACK = 1e-9


def sensor_reach(config: SimConfig) -> tuple[float, str]:
    """(the largest |F_meas − F| [N] the sensor model can give before the controller's saturation, how): the
    bias's norm, plus the deadband (it zeroes |F| below it), plus, with a low-pass, 2 F_max (the filter's
    output is a weighted mean of past forces, all within the F_max ball, so it lags a force that jumps by at
    most the ball's diameter); inf with noise (Gaussian: no bound)."""
    parts, reach = [], math.hypot(*config.sensor_bias)
    if reach > 0.0:
        parts.append(f"bias {reach:.3g} N")
    if config.sensor_deadband > 0.0:
        reach += config.sensor_deadband
        parts.append(f"deadband {config.sensor_deadband:g} N")
    if config.sensor_cutoff > 0.0:
        reach += 2.0 * config.f_max
        parts.append(f"the {config.sensor_cutoff:g} Hz low-pass's lag ≤ 2 F_max = {2.0 * config.f_max:g} N")
    if config.sensor_noise > 0.0:
        return math.inf, f"noise σ = {config.sensor_noise:g} N (Gaussian: no bound)"
    return reach, " + ".join(parts)


def sensor_failure(config: SimConfig) -> str | None:
    """Why the declared sensor_error does not cover the sensor model, or None when it does."""
    reach, how = sensor_reach(config)
    if reach <= config.sensor_error + _DECLARED_SLACK:
        return None
    return (f"the sensor's error can reach {reach:.4g} N ({how}), beyond sensor_error = {config.sensor_error:g} N: "
            "declare it (--sensor-error) or drop the setting")


def uncovered(config: SimConfig) -> tuple[str, ...]:
    """What of this run's plant and sensor lies beyond what the certificate was asked to cover, one line each."""
    out = []
    if config.payload > config.payload_max:
        out.append(f"the plant's payload {config.payload:g} kg is beyond payload_max = {config.payload_max:g} kg: "
                   "the certificate does not cover this run")
    offset = math.sqrt(sum(float(v) ** 2 for v in config.payload_com))
    if config.payload > 0.0 and offset > config.payload_com_max + _DECLARED_SLACK:
        out.append(f"the plant's payload has its centre of mass {offset:.4g} m from the end-effector, beyond "
                   f"payload_com_max = {config.payload_com_max:g} m: the certificate does not cover this run")
    if abs(config.plant_mass_scale - 1.0) > config.mass_tolerance + _DECLARED_SLACK:
        out.append(f"the plant's mass scale {config.plant_mass_scale:g} is beyond 1 ± mass_tolerance = "
                   f"1 ± {config.mass_tolerance:g}: the certificate does not cover this run")
    sensor = sensor_failure(config)
    if sensor is not None:
        out.append(f"{sensor}: the certificate does not cover this run")
    return tuple(out)


def _tracking_note(walls: tuple[tuple[float, float], ...], tracking: TrackingCertificate, config: SimConfig,
                   chain: bool) -> str:
    inner = ", ".join(f"{lo:+.4g} ≤ Δ_1{AXIS_NAMES[a]} ≤ {hi:+.4g} m" for a, (lo, hi) in enumerate(walls))
    return (f"controller {config.controller}: the braking filter (a_b = {config.brake_decel:g} m/s², "
            f"|ẍ_r| ≤ {config.accel_limit:g} m/s², |ẋ_r| ≤ {config.speed_limit:g} m/s) keeps {inner}: L less the "
            f"derived tracking margin {tracking.margin * 1e3:.3g} mm"
            + (", the wall that faces the base where the torque the arm needs stays within its limits, and "
               f"clear of the singular band near the base by {FILTER_SINGULAR_CLEARANCE * 100:g} cm"
               if not chain else " (no wall moved: a chain's torque must fit "
               "over the whole box)")
            + f" (bound {tracking.torque_ratio:.3f} of τ_max)")


def _walls_note(walls: tuple[tuple[float, float], ...], config: SimConfig) -> str:
    inner = ", ".join(f"{lo:+.4g} ≤ Δ_1{AXIS_NAMES[a]} ≤ {hi:+.4g} m" for a, (lo, hi) in enumerate(walls))
    return (f"controller {config.controller}: the braking filter (a_b = {config.brake_decel:g} m/s²) keeps {inner} "
            f"(L − {config.inner_margin * 1e3:g} mm; a wall moves in to keep the arm off its singular point)")


def filter_walls(config: SimConfig, arm: TrackingArm | None) -> tuple[tuple[float, float], ...]:
    """Per axis (lo, hi) [m] of Δ_1 for the braking filter.

    Each is ±b, b = L − inner_margin, so that the end-effector, which follows x_r
    within the margin, stays in ±L. When the box contains the arm's inner singular
    band (the paper's does: the base), one wall moves in past the band by
    FILTER_SINGULAR_CLEARANCE: on the axis along which the base is farthest from x_d, so
    that the least of the box is given up. Without it a push toward the base drives
    the arm through |det J| = 0 whatever keeps it in the box. A chain (``arm`` None) has its box checked
    clear of singular configurations by sampling instead (smrac.workspace.check_box).
    """
    b = float(config.limit) - max(float(config.inner_margin), CBF_MARGIN)
    if not b > 0.0:
        raise ConfigError("inner_margin", config.inner_margin, f"leaves no room inside L = {config.limit} m")
    walls = [[-b, b] for _ in range(len(config.x_d))]
    radius = None if arm is None else arm.singular_radius(config)
    if radius is not None:
        base = [-float(c) for c in config.x_d]  # the base in Δ coordinates
        a = max(range(N_AXES), key=lambda k: abs(base[k]))
        keep_off = radius + max(float(config.inner_margin), CBF_MARGIN)
        if base[a] < 0.0:
            walls[a][0] = max(walls[a][0], base[a] + keep_off)
        else:
            walls[a][1] = min(walls[a][1], base[a] - keep_off)
        if not walls[a][0] < 0.0 < walls[a][1]:
            raise ConfigError("x_d", config.x_d, f"is within {keep_off:.3g} m of the arm's singular point along "
                                                 f"axis {a}: the filter has no room to keep the arm off it")
    for lo, hi in walls:
        brake.validate(lo, hi, float(config.brake_decel), float(config.dt))
    return tuple((lo, hi) for lo, hi in walls)
