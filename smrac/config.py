"""All user-facing parameters of a simulation, in one frozen dataclass.

Defaults are the paper's (Sec. 5) with the deviations of docs/decisions.md:
x_d = (0, 0.3) m rather than the singular origin, a bare unit-mass plant
``A = [[0, 1], [0, 0]]`` with ``K_x,i(0) = 0``, and the horizontal plane.
Each field is checked at construction; a bad one raises ConfigError naming it.
Checks that need the arm's geometry or an LMI live in :mod:`smrac.system`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np

from smrac.controller_names import CONTROLLERS, ControllerName
from smrac.errors import ConfigError
from smrac.forces import ForceTable
from smrac.reference import Partition, as_matrix
from smrac.robot.catalog import ARMS, arm_box
from smrac.stability import check_pd_step

__all__ = ["DEFAULT_LIMIT", "DEFAULT_X_D", "PAPER_MODELS", "PAPER_P", "ForceKind", "Plane", "PlantKind", "SimConfig"]

Matrix2 = tuple[tuple[float, float], tuple[float, float]]
Plane = Literal["horizontal", "vertical"]
PlantKind = Literal["smrac", "mujoco"]
ForceKind = Literal["paper", "constant", "table", "off"]
SingularBox = Literal["warn", "refuse"]

#: The paper's compliant (K = 5, D = 9) and stiff (K = 20, D = 25) models, unit virtual mass.
PAPER_MODELS: tuple[Matrix2, ...] = (((0.0, 1.0), (-5.0, -9.0)), ((0.0, 1.0), (-20.0, -25.0)))
#: The paper's common Lyapunov matrix for Q = I.
PAPER_P: Matrix2 = ((8.16, 2.22), (2.22, 3.90))
_IDENTITY: Matrix2 = ((1.0, 0.0), (0.0, 1.0))
#: x_d [m] and L [m] of an arm the catalogue gives none for (the two-link, a URDF of one's own): docs/decisions.md.
DEFAULT_X_D: tuple[float, ...] = (0.0, 0.3)
DEFAULT_LIMIT = 1.0

MAX_DT = 0.01  # [s] the loop's RK4 and zero-order holds are made for dt <= 10 ms
#: The plant's mass scale: a plant 1000 times lighter or heavier than its model is another arm, and 1e-300
#: made the plant's mass matrix underflow to a zero determinant.
_MASS_SCALES = (1e-3, 1e3)
#: [m] the farthest a payload's centre of mass may lie from the end-effector (payload_com, payload_com_max): a
#: tool 2 m long is already longer than the arms of the catalogue.
MAX_PAYLOAD_COM = 2.0


def _param(default: Any, help: str, unit: str = "", *, flag: bool = True,
           default_text: str | None = None, nargs: str | None = None) -> Any:
    """A SimConfig field with its documentation: the command line's flags are made from it.

    ``flag=False`` keeps a field out of the command line (matrices, partitions and
    scenario-specific values are set in TOML or by their own options).
    """
    meta = {"help": help, "unit": unit, "flag": flag, "default_text": default_text, "nargs": nargs}
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Parameters of the closed loop (symbols as in the README's table).

    Attributes:
        urdf: path of the arm's URDF (l1, l2, m1, m2 come from it).
        plane: "horizontal" (G = 0, the paper's case) or "vertical" (g = 9.81 along −y).
        x_d: desired end-effector location [m] in the base frame (None: the named arm's, else
            :data:`DEFAULT_X_D`; set at construction, so that the field always holds numbers).
        kp, kd: PD gains K_p [1/s²], K_d [1/s] of the Cartesian controller.
        dt: step [s] in (0, 0.01].
        duration: simulated time [s] of an offline run.
        plant_A: the admittance plant's A (B = [0, 1]ᵀ); "unknown" to the controller.
        models: reference models A_mi, compliant first.
        Q: Q_mi per model (None: identity).
        P: common Lyapunov matrix (None: the paper's P for the paper's models and Q,
            else solved with cvxpy).
        gamma1, gamma2: adaptation gains, Γ_i = γ_i I (used when ``gammas`` is None).
        gammas: full Γ_i per model (symmetric positive definite), overriding gamma1/2.
        limit: safety limit L [m] per axis around x_d (None: the named arm's, else :data:`DEFAULT_LIMIT`).
            ``dataclasses.replace(config, arm=...)`` keeps ``config``'s x_d and L: name them too (or None).
        phi: switching margin φ; the threshold is (1−φ)L.
        velocity_gain: c of the switching surface |Δ_m1 + c Δ_m2| = (1−φ)L [s].
        partition: a custom partition (None: the symmetric one from phi, limit, velocity_gain).
        force: the external force source: "paper" (7.5 sin 0.5t, 7.5 cos 0.5t),
            "constant" (``constant_force`` from ``step_time`` on), or "off".
            A coupled hand (spring) adds to it.
        force_amplitude [N], force_omega [rad/s]: of the paper force.
        constant_force [N], step_time [s]: of the constant/step force, (f_x, f_y) or (f_x, f_y, f_z);
            f_z only on a spatial arm (3 task axes).
        spring_k [N/m], spring_d [N s/m]: the hand's coupling spring and damper.
        f_max: saturation of the total external force [N] (Assumption 2).
        elbow: +1 starts with q2 in (0, π), −1 with q2 in (−π, 0).
    """

    urdf: str | None = _param(None, "the arm's URDF", default_text="urdf/two_link.urdf")
    arm: str | None = _param(None, f"a named arm: {', '.join(ARMS[:-1])} or {ARMS[-1]} (instead of --urdf)",
                             default_text="two_link")
    ee_frame: str | None = _param(None, "the URDF link taken as the end-effector", default_text="the chain's tip")
    plane: Plane = _param("horizontal", "gravity: horizontal (G = 0) or vertical (g along −y)")
    x_d: tuple[float, ...] = _param(None, "desired end-effector location x_d (x y, or x y z for a spatial "
                                    "arm)", "m", nargs="+", default_text="0 0.3, or the named arm's")
    kp: float = _param(400.0, "K_p of the Cartesian PD", "1/s²")
    kd: float = _param(40.0, "K_d of the Cartesian PD", "1/s")
    dt: float = _param(0.001, "step", "s")
    duration: float = _param(60.0, "simulated time of an offline run", "s", flag=False)
    plant_A: Matrix2 = _param(((0.0, 1.0), (0.0, 0.0)), "admittance plant A", flag=False)
    models: tuple[Matrix2, ...] = _param(PAPER_MODELS, "reference models A_mi", flag=False)
    Q: tuple[Matrix2, ...] | None = _param(None, "Q_mi per model", flag=False)
    P: Matrix2 | None = _param(None, "common Lyapunov matrix", flag=False)
    gamma1: float = _param(200.0, "Γ1 = γ1·I, compliant region")
    gamma2: float = _param(1000.0, "Γ2 = γ2·I, stiff region")
    gammas: tuple[Matrix2, ...] | None = _param(None, "full Γ_i per model", flag=False)
    limit: float = _param(None, "safety limit L per axis around x_d", "m", default_text="1, or the named arm's")
    phi: float = _param(0.002, "switching margin φ; the threshold is (1−φ)L")
    velocity_gain: float = _param(0.0, "c of the surface |Δ_m1 + c Δ_m2| = (1−φ)L", "s")
    partition: Partition | None = _param(None, "custom partition", flag=False)
    force: ForceKind = _param("paper", "external force source", flag=False)
    force_amplitude: float = _param(7.5, "amplitude of the paper force", "N")
    force_omega: float = _param(0.5, "angular frequency of the paper force", "rad/s")
    constant_force: tuple[float, ...] = _param((0.0, 0.0), "constant force (f_x f_y, or f_x f_y f_z)", "N",
                                               flag=False)
    step_time: float = _param(0.0, "when the constant force starts", "s", flag=False)
    spring_k: float = _param(40.0, "hand spring k_s", "N/m")
    spring_d: float = _param(2.0, "hand damper d_s", "N s/m")
    f_max: float = _param(20.0, "saturation of the external force F_max", "N")
    elbow: float = _param(1.0, "initial elbow: +1 (q2 in (0, π)) or −1")
    controller: ControllerName = _param(
        "paper", "the controller: paper, velocity, certified, compliant, stiff, clamp or cbf (smrac.controllers)")
    brake_decel: float = _param(10.0, "braking deceleration a_b of the safety filter (certified, cbf)", "m/s²")
    inner_margin: float = _param(0.0, "an extra margin the certified filter keeps inside L, beyond the derived "
                                      "tracking margin (cbf: its whole margin, at least CBF_MARGIN)", "m")
    force_table: ForceTable | None = _param(None, "a recorded force (force = table)", flag=False)
    singular_box: SingularBox = _param(
        "warn", "a safety box that reaches the arm's singular point: warn (the paper's own box does) "
                "or refuse")
    # --- the plant, the actuators and the sensor: what the controller's model does not know (each
    # default is the exact plant the controller models, so every figure of the paper's run stays as it is)
    plant: PlantKind = _param("smrac", "the plant that the controller drives: smrac (our RK4 of the arm's "
                                       "equations) or mujoco (MuJoCo's own integrator, from the URDF)")
    tool_mass: float = _param(0.0, "a known tool, a point mass at the end-effector, in the controller's model "
                                   "and the plant alike (smrac identify measures it; a chain)", "kg")
    tool_com: tuple[float, ...] = _param((0.0, 0.0, 0.0), "the tool's centre of mass in the end-effector frame "
                                         "(x y z)", "m", nargs="+")
    rotor_inertia: float = _param(0.0, "each joint's rotor inertia, known: in the controller's model and the plant "
                                       "alike (a chain; armature: the part the model lacks)", "kg·m²")
    payload: float = _param(0.0, "an unknown point mass at the end-effector (plant only)", "kg")
    payload_com: tuple[float, ...] = _param((0.0, 0.0, 0.0), "the payload's centre of mass in the end-effector "
                                            "frame (x y, or x y z; plant only)", "m", nargs="+")
    plant_mass_scale: float = _param(1.0, "the plant's link masses × this (plant only)")
    joint_damping: float = _param(0.0, "viscous joint damping (plant only)", "N·m·s/rad")
    joint_friction: float = _param(0.0, "Coulomb joint friction (plant only)", "N·m")
    armature: float = _param(0.0, "rotor inertia at each joint (plant only)", "kg·m²")
    torque_limit: tuple[float, ...] | None = _param(
        None, "the actuators' torque limit, one value or one per joint; the plant applies the saturated "
              "torque", "N·m", default_text="the URDF's effort", nargs="+")
    torque_rate_limit: float = _param(math.inf, "the actuators' torque rate limit", "N·m/s")
    sensor_noise: float = _param(0.0, "σ of the force sensor's white noise, per axis (seeded)", "N")
    sensor_bias: tuple[float, ...] = _param((0.0, 0.0), "the force sensor's bias (x y, or x y z for a spatial arm)",
                                            "N", nargs="+")
    sensor_cutoff: float = _param(0.0, "the force sensor's first-order low-pass cutoff, 0 for none", "Hz")
    sensor_deadband: float = _param(0.0, "the force sensor's deadband on |F|", "N")
    sensor_seed: float = _param(0.0, "seed of the sensor noise (a whole number)")
    # --- what the certificate is asked to cover (docs/safety.md, section 8)
    payload_max: float = _param(0.0, "the certificate covers any payload in [0, this]", "kg")
    payload_com_max: float = _param(0.0, "the certificate covers a payload whose centre of mass lies within this of "
                                         "the end-effector (sampled: docs/safety.md, section 9)", "m")
    mass_tolerance: float = _param(0.0, "the certificate covers link masses within ± this fraction", "")
    sensor_error: float = _param(0.0, "the certificate covers |F_meas − F| ≤ this", "N")
    speed_limit: float = _param(1.0, "the certified controller's cap on |ẋ_r| per axis (collaborative-speed "
                                     "practice: 0.25 to 1.5 m/s)", "m/s")
    posture: tuple[float, ...] | None = _param(None, "a redundant arm's posture q_0 in the null space, one "
                                               "value per joint", "rad", nargs="+",
                                               default_text="the initial configuration")
    posture_kp: float = _param(25.0, "K_p of the posture task (redundant arms)", "1/s²")
    posture_kd: float = _param(10.0, "K_d of the posture task (redundant arms)", "1/s")
    joint_allowance: float = _param(0.5, "the certified controller on a chain: how far past the range of the "
                                         "box's sampled configurations its joints may go; the certificate "
                                         "covers the self-motion over that range and the run stops at its edge",
                                    "rad")
    null_speed_limit: float = _param(1.0, "the certified controller on a redundant arm: the largest speed of its "
                                          "self-motion, |N q̇|, that the certificate covers; the run stops past it",
                                     "rad/s")
    orient_kp: float = _param(400.0, "K_p of a spatial arm's orientation task", "1/s²")
    orient_kd: float = _param(40.0, "K_d of a spatial arm's orientation task", "1/s")
    accel_limit: float = _param(10.0, "the certified controller's cap on |ẍ_r| per axis; the certificate "
                                      "checks that the arm can follow it within its torque limits", "m/s²")

    def __post_init__(self) -> None:
        _arm_defaults(self)
        _finite(self, "kp", "kd", "dt", "duration", "gamma1", "gamma2", "limit", "phi",
                "velocity_gain", "force_amplitude", "force_omega", "step_time", "spring_k",
                "spring_d", "f_max", "elbow", "brake_decel", "inner_margin", "payload", "tool_mass", "rotor_inertia",
                "plant_mass_scale",
                "joint_damping", "joint_friction", "armature", "sensor_noise", "sensor_cutoff", "sensor_deadband",
                "sensor_seed", "payload_max", "payload_com_max", "mass_tolerance", "sensor_error", "accel_limit",
                "speed_limit",
                "posture_kp", "posture_kd", "orient_kp", "orient_kd", "joint_allowance", "null_speed_limit")
        _check_plant(self)
        if self.urdf is not None and not isinstance(self.urdf, str):
            raise ConfigError("urdf", self.urdf, "must be a path (text)")
        for name in ("arm", "ee_frame"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise ConfigError(name, getattr(self, name), "must be a name (text)")
        if self.arm is not None and self.urdf is not None:
            raise ConfigError("arm", self.arm, f"names an arm, and urdf = {self.urdf!r} another: give one of them")
        for name in ("posture_kp", "posture_kd", "orient_kp", "orient_kd", "joint_allowance"):
            if getattr(self, name) < 0.0:
                raise ConfigError(name, getattr(self, name), "must be >= 0")
        if not self.null_speed_limit > 0.0:
            raise ConfigError("null_speed_limit", self.null_speed_limit, "must be > 0")
        if self.posture is not None:
            _numbers(self.posture, "posture")
        if self.plane not in ("horizontal", "vertical"):
            raise ConfigError("plane", self.plane, "must be 'horizontal' or 'vertical'")
        if self.singular_box not in ("warn", "refuse"):
            raise ConfigError("singular_box", self.singular_box, "must be 'warn' or 'refuse'")
        if self.force not in ("paper", "constant", "table", "off"):
            raise ConfigError("force", self.force, "must be 'paper', 'constant', 'table' or 'off'")
        if (self.force == "table") != (self.force_table is not None):
            raise ConfigError("force_table", self.force_table, "goes with force = 'table', and only with it")
        if self.controller not in CONTROLLERS:
            raise ConfigError("controller", self.controller, f"must be one of {', '.join(CONTROLLERS)}")
        if not 0.0 < self.dt <= MAX_DT:
            raise ConfigError("dt", self.dt, f"must lie in (0, {MAX_DT}] s")
        if self.duration < 0.0:
            raise ConfigError("duration", self.duration, "must be >= 0 s")
        if self.duration > 0.0 and self.duration / self.dt <= 0.5:  # round() would make it no step at all
            raise ConfigError("duration", self.duration, f"rounds to no step at dt = {self.dt:g} s (it is at most "
                                                         "half a step; 0 asks for none)")
        if not 0.0 <= self.phi < 0.5:
            raise ConfigError("phi", self.phi, "must lie in [0, 0.5)")
        if not self.limit > 0.0:
            raise ConfigError("limit", self.limit, "must be > 0 m")
        if self.velocity_gain < 0.0:
            raise ConfigError("velocity_gain", self.velocity_gain, "must be >= 0 s (c of the switching surface "
                                                                   "|Δ_m1 + c Δ_m2| = (1−φ)L)")
        for name in ("kp", "kd", "f_max", "brake_decel"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(name, getattr(self, name), "must be > 0")
        for name in ("spring_k", "spring_d", "force_amplitude", "force_omega", "step_time", "inner_margin"):
            if getattr(self, name) < 0.0:
                raise ConfigError(name, getattr(self, name), "must be >= 0")
        check_pd_step(self.kp, self.kd, self.dt)  # the arm's sampled PD loop must be stable at dt
        if self.elbow not in (1.0, -1.0):
            raise ConfigError("elbow", self.elbow, "must be +1 or -1")
        _numbers(self.x_d, "x_d", (2, 3))
        if isinstance(self.force_table, ForceTable):  # a push along an axis the task has not: refused, not dropped
            self.force_table.check_axes(len(self.x_d))
        force = _numbers(self.constant_force, "constant_force", (2, 3))
        if force.shape[0] > len(self.x_d) and force[2] != 0.0:  # refused, not dropped (as a table's f_z)
            raise ConfigError("constant_force", self.constant_force,
                              f"has f_z = {force[2]:g} N, and this arm's task has no z axis ({len(self.x_d)} task "
                              "axes): give (f_x, f_y) or make f_z 0")
        if math.hypot(*(float(v) for v in force)) > self.f_max:  # math: no overflow warning near 1.8e308
            raise ConfigError("constant_force", self.constant_force,
                              f"exceeds f_max = {self.f_max} N (Assumption 2)")
        if len(self.models) < 1:
            raise ConfigError("models", self.models, "needs at least one reference model")
        A = as_matrix(self.plant_A, "plant_A")
        for i, A_m in enumerate(self.models):
            _check_model(as_matrix(A_m, f"models[{i}]"), A, i)
        for i, Q in enumerate(self.Q_matrices()):
            _check_spd(Q, f"Q[{i}]")
        if self.P is not None:
            _check_spd(as_matrix(self.P, "P"), "P")
        gammas = self.gamma_matrices()
        if len(gammas) != len(self.models):
            raise ConfigError("gammas", len(gammas), f"needs one Γ per model ({len(self.models)})")
        for i, gamma in enumerate(gammas):
            name = f"gamma{i + 1}" if self.gammas is None and i < 2 else f"gammas[{i}]"
            value: object = getattr(self, name) if self.gammas is None and i < 2 else gamma.tolist()
            if self.gammas is None and i < 2:
                if not gamma[0, 0] > 0.0:
                    raise ConfigError(name, value, "must be > 0 (Γ positive definite)")
            else:
                _check_spd(gamma, name)
        if self.partition is None and len(self.models) != 2:
            raise ConfigError("partition", None,
                              f"the default partition needs exactly 2 models, not {len(self.models)}")

    # --- derived quantities -------------------------------------------------

    @property
    def threshold(self) -> float:
        """Switching threshold (1 − φ) L [m]."""
        return (1.0 - self.phi) * self.limit

    @property
    def switching_gain(self) -> float | None:
        """c of the switching variable σ = Δ_m1 + c Δ_m2 of the symmetric partition; None for a custom one."""
        return self.velocity_gain if self.partition is None else None

    def resolved_partition(self) -> Partition:
        """The partition in force: the custom one, or the symmetric one from φ, L and c."""
        if self.partition is not None:
            return self.partition
        return Partition.symmetric(self.threshold, self.velocity_gain)

    def Q_matrices(self) -> list[np.ndarray]:
        if self.Q is None:
            return [np.eye(2) for _ in self.models]
        if len(self.Q) != len(self.models):
            raise ConfigError("Q", len(self.Q), f"needs one Q per model ({len(self.models)})")
        return [as_matrix(Q, f"Q[{i}]") for i, Q in enumerate(self.Q)]

    def gamma_matrices(self) -> list[np.ndarray]:
        if self.gammas is not None:
            return [as_matrix(g, f"gammas[{i}]") for i, g in enumerate(self.gammas)]
        scales = [self.gamma1, self.gamma2][: len(self.models)]
        scales += [self.gamma2] * (len(self.models) - len(scales))
        return [s * np.eye(2) for s in scales]

    def uses_paper_models(self) -> bool:
        """True when models and Q are the paper's, so that the paper's P applies."""
        if len(self.models) != len(PAPER_MODELS):
            return False
        same_models = np.allclose(np.asarray(self.models, dtype=float), np.asarray(PAPER_MODELS))
        return same_models and all(np.allclose(Q, np.eye(2)) for Q in self.Q_matrices())


def _arm_defaults(cfg: SimConfig) -> None:
    """x_d and L that the caller left None: the named arm's (smrac.robot.catalog.arm_box), else the defaults.

    Here, once, for every face: the command line and the dashboard build their SimConfig through it too.
    An unknown ``arm`` is refused here (ConfigError naming it), before anything reads its box.
    """
    x_d, limit = arm_box(cfg.arm) if isinstance(cfg.arm, str) else (DEFAULT_X_D, None)
    if cfg.x_d is None:
        object.__setattr__(cfg, "x_d", x_d)
    if cfg.limit is None:
        object.__setattr__(cfg, "limit", DEFAULT_LIMIT if limit is None else limit)


def _check_plant(cfg: SimConfig) -> None:
    """The plant, actuator, sensor and declared-uncertainty fields (each a ConfigError naming it)."""
    if cfg.plant not in ("smrac", "mujoco"):
        raise ConfigError("plant", cfg.plant, "must be 'smrac' or 'mujoco'")
    for name in ("payload", "tool_mass", "rotor_inertia", "joint_damping", "joint_friction", "armature",
                 "sensor_noise", "sensor_cutoff", "sensor_deadband", "payload_max", "sensor_error"):
        if getattr(cfg, name) < 0.0:
            raise ConfigError(name, getattr(cfg, name), "must be >= 0")
    if not cfg.plant_mass_scale > 0.0:
        raise ConfigError("plant_mass_scale", cfg.plant_mass_scale, "must be > 0")
    if not _MASS_SCALES[0] <= cfg.plant_mass_scale <= _MASS_SCALES[1]:
        raise ConfigError("plant_mass_scale", cfg.plant_mass_scale,
                          f"must be a finite number in [{_MASS_SCALES[0]:g}, {_MASS_SCALES[1]:g}]")
    if not 0.0 <= cfg.mass_tolerance < 1.0:
        raise ConfigError("mass_tolerance", cfg.mass_tolerance, "must lie in [0, 1)")
    if not cfg.accel_limit > 0.0:
        raise ConfigError("accel_limit", cfg.accel_limit, "must be > 0 m/s²")
    if not cfg.speed_limit > 0.0:
        raise ConfigError("speed_limit", cfg.speed_limit, "must be > 0 m/s")
    if cfg.sensor_seed != int(cfg.sensor_seed) or not 0 <= cfg.sensor_seed < 2**53:
        raise ConfigError("sensor_seed", cfg.sensor_seed, "must be a whole number in [0, 2^53)")
    if isinstance(cfg.torque_rate_limit, bool) or not isinstance(cfg.torque_rate_limit, (int, float)) \
            or not cfg.torque_rate_limit > 0.0:
        raise ConfigError("torque_rate_limit", cfg.torque_rate_limit, "must be > 0 N·m/s (inf: none)")
    if cfg.torque_limit is not None:
        _no_booleans(cfg.torque_limit, "torque_limit")
        try:
            limits = np.asarray(cfg.torque_limit, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ConfigError("torque_limit", cfg.torque_limit, "must be one number or one per joint") from exc
        if limits.size == 0 or not np.all(limits > 0.0) or not np.all(np.isfinite(limits)):
            raise ConfigError("torque_limit", cfg.torque_limit, "must be finite numbers > 0 N·m")
    _numbers(cfg.sensor_bias, "sensor_bias", (2, 3))
    offset = float(np.linalg.norm(_numbers(cfg.payload_com, "payload_com", (2, 3))))
    if offset > MAX_PAYLOAD_COM:
        raise ConfigError("payload_com", cfg.payload_com, f"lies {offset:.4g} m from the end-effector, beyond "
                                                          f"{MAX_PAYLOAD_COM:g} m: that is another arm, not a tool")
    tool = float(np.linalg.norm(_numbers(cfg.tool_com, "tool_com", (2, 3))))
    if tool > MAX_PAYLOAD_COM:
        raise ConfigError("tool_com", cfg.tool_com, f"lies {tool:.4g} m from the end-effector, beyond "
                                                    f"{MAX_PAYLOAD_COM:g} m: that is another arm, not a tool")
    if not 0.0 <= cfg.payload_com_max <= MAX_PAYLOAD_COM:
        raise ConfigError("payload_com_max", cfg.payload_com_max, f"must lie in [0, {MAX_PAYLOAD_COM:g}] m")


def _finite(cfg: SimConfig, *names: str) -> None:
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(name, value, "must be a number")
        if not math.isfinite(value):
            raise ConfigError(name, value, "must be finite")


def _no_booleans(value: object, field: str) -> None:
    """ConfigError if ``value`` is, or holds, a boolean: numpy (and ``float()``) would take true for 1 and false
    for 0, so that TOML's ``torque_limit = [true, 1.0]`` became 1 N·m."""
    def has(v: object) -> bool:
        if isinstance(v, (bool, np.bool_)):
            return True
        return isinstance(v, (tuple, list)) and any(has(item) for item in v)

    if has(value):
        raise ConfigError(field, value, "must be numbers, not true or false")


def _numbers(value: object, field: str, sizes: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a vector of finite numbers (of one of ``sizes``, when given), or ConfigError."""
    _no_booleans(value, field)
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, value, "must be numbers") from exc
    if v.ndim != 1 or (sizes is not None and v.shape[0] not in sizes) or v.shape[0] == 0:
        wanted = "some" if sizes is None else " or ".join(str(k) for k in sizes)
        raise ConfigError(field, value, f"must be {wanted} numbers")
    if not np.all(np.isfinite(v)):
        raise ConfigError(field, value, "must be finite numbers")
    return v


def _check_spd(M: np.ndarray, field: str) -> None:
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12):
        raise ConfigError(field, M.tolist(), "must be symmetric")
    low = float(np.linalg.eigvalsh(M).min())
    if not low > 0.0:
        raise ConfigError(field, M.tolist(), f"must be positive definite (smallest eigenvalue {low:.4g})")


def _check_model(A_m: np.ndarray, A: np.ndarray, i: int) -> None:
    eig = np.linalg.eigvals(A_m)
    if not np.all(eig.real < 0.0):
        worst = float(eig.real.max())
        raise ConfigError(f"models[{i}]", A_m.tolist(),
                          f"is not Hurwitz (an eigenvalue has real part {worst:.4g})")
    # Matching (eq. `matching`): A_mi − A must lie in the range of B = [0, 1]ᵀ.
    if not np.allclose(A_m[0], A[0]):
        raise ConfigError(f"models[{i}]", A_m.tolist(),
                          "violates the matching condition A_m = A + B K* (its first row must "
                          f"equal plant_A's, {A[0].tolist()})")
