"""The Model's fields of the admittance, the controller and the force, which every arm shares
(:func:`admittance_fields`); the arm's own fields come from its setup (smrac.arm_setup)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from smrac import controllers, cqlf
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.lyapunov import check_partition, checked_lyapunov_matrix
from smrac.model import (
    FORCE_CONSTANT,
    FORCE_OFF,
    FORCE_PAPER,
    FORCE_TABLE,
    NO_TABLE,
    PAD_AXES,
    Table,
    matrix,
    pad_family,
    padded,
    table,
)
from smrac.reference import as_matrix

__all__ = ["admittance_fields"]


def admittance_fields(config: SimConfig, plan: controllers.ControllerPlan
                ) -> tuple[dict[str, Any], cqlf.CqlfReport, str, Table]:
    """The Model's fields of the admittance, the controller and the force, which every arm shares; the
    report on P, its source, and the force table."""
    # The models, partition and Γ the controller runs (the fixed baselines run one model alone).
    runs = config if plan.name == "paper" else dataclasses.replace(
        config, models=plan.models, partition=plan.partition, velocity_gain=0.0,
        gammas=None if config.gammas is None else config.gammas[: len(plan.models)],
        Q=None if config.Q is None else config.Q[: len(plan.models)])
    partition = runs.resolved_partition()
    check_partition(runs)
    if plan.filter_walls is not None and not np.allclose(runs.plant_A, ((0.0, 1.0), (0.0, 0.0))):
        raise ConfigError("plant_A", runs.plant_A, f"controller {plan.name} filters the acceleration of "
                                                   "the bare unit-mass plant [[0, 1], [0, 0]] only")
    models = [as_matrix(A_m, f"models[{i}]") for i, A_m in enumerate(runs.models)]
    report, source = checked_lyapunov_matrix(runs)
    A = as_matrix(runs.plant_A, "plant_A")
    gammas = np.array(runs.gamma_matrices())
    H, strict, cell_start, cell_model = partition.arrays()
    force_table = NO_TABLE
    if config.force == "paper":
        kind, fa, fb = FORCE_PAPER, config.force_amplitude, config.force_omega
    elif config.force == "constant" and len(config.constant_force) == 3 and config.constant_force[2] != 0.0:
        # F = (f_x, f_y, f_z) from t0 on, as a table the step holds: (0, t0, ∞) → (0, F, 0) [N] (the Model's
        # constant holds f_x and f_y only; config refuses an f_z on a planar arm)
        kind, fa, fb, t0 = FORCE_TABLE, 0.0, 0.0, float(config.step_time)
        rows = [(0.0, 0.0, 0.0), tuple(float(v) for v in config.constant_force), (0.0, 0.0, 0.0)]
        times = [0.0, t0, math.inf] if t0 > 0.0 else [0.0, math.inf]
        force_table = table(np.array(times), np.array(rows[-len(times):]))
    elif config.force == "constant":
        kind, fa, fb = FORCE_CONSTANT, config.constant_force[0], config.constant_force[1]
    elif config.force == "table" and config.force_table is not None:
        kind, fa, fb = FORCE_TABLE, 0.0, 0.0
        force_table = table(config.force_table.t, config.force_table.f)
    else:
        kind, fa, fb = FORCE_OFF, 0.0, 0.0
    walls = plan.filter_walls
    fields: dict[str, Any] = dict(
        kp=float(config.kp), kd=float(config.kd), dt=float(config.dt),
        A=matrix(A), B=(0.0, 1.0), P=matrix(report.P),
        A_m=tuple(matrix(A_m) for A_m in models), Gamma=tuple(matrix(g) for g in gammas),
        Gamma_inv=tuple(matrix(g) for g in np.linalg.inv(gammas)),
        # matching (eq. `matching`): B K*_i = A_mi − A, so K*_i is the second row's difference
        K_star=tuple((float(A_m[1, 0] - A[1, 0]), float(A_m[1, 1] - A[1, 1])) for A_m in models),
        H=tuple((float(h[0]), float(h[1]), float(h[2])) for h in H), strict=tuple(bool(v) for v in strict),
        cell_start=tuple(int(v) for v in cell_start), cell_model=tuple(int(v) for v in cell_model),
        force_kind=kind, force_a=float(fa), force_b=float(fb), force_t0=float(config.step_time),
        spring_k=float(config.spring_k), spring_d=float(config.spring_d), f_max=float(config.f_max),
        adaptive=plan.adaptive, filter_on=walls is not None,
        filter_lo=padded([w[0] for w in walls] if walls else [], PAD_AXES, -math.inf),
        filter_hi=padded([w[1] for w in walls] if walls else [], PAD_AXES, math.inf),
        brake=plan.brake,
        hedge=plan.hedge, clamp_on=plan.clamp_bound is not None,
        clamp_bound=math.inf if plan.clamp_bound is None else plan.clamp_bound,
        accel_cap=math.inf if plan.accel_cap is None else plan.accel_cap,
        speed_cap=math.inf if plan.speed_cap is None else plan.speed_cap,
    )
    return pad_family(fields), report, source, force_table
