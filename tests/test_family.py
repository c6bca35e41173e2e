"""One compiled step for every controller and every chain (smrac.model.pad_family, smrac.model.padded).

numba compiles the step once per type of the Model, and a tuple's length is part of its type. The fixed
controllers' one model in one cell is padded to the switched ones' family, and the per-joint and per-axis
tuples to seven joints and three axes. Checked here: the types are one, and the padding changes no step,
because the model that holds each point of the plane is the same (smrac.reference.region_of over random
points and every face of the partition's arrangement).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any, cast

import numba
import numpy as np
import pytest

from smrac._arrangement import face_points, line_of
from smrac.config import SimConfig
from smrac.controllers import CONTROLLER_NAMES
from smrac.model import FAMILY, pad_family
from smrac.reference import Cell, Partition, region_of
from smrac.robot.catalog import resolve_arm
from smrac.system import build
from tests.test_warmup import FOUR_CELLS

_region = cast(Any, region_of).py_func


def _fields(partition: Partition, n_models: int) -> dict[str, Any]:
    H, strict, start, model = partition.arrays()
    eye = ((1.0, 0.0), (0.0, 1.0))
    return {"A_m": (eye,) * n_models, "Gamma": (eye,) * n_models, "Gamma_inv": (eye,) * n_models,
            "K_star": ((0.0, 0.0),) * n_models, "H": tuple(tuple(float(v) for v in h) for h in H),
            "strict": tuple(bool(v) for v in strict), "cell_start": tuple(int(v) for v in start),
            "cell_model": tuple(int(v) for v in model)}


def _points(partition: Partition, rng: np.random.Generator) -> list[tuple[float, float]]:
    lines = {line for cell in partition.cells for row in cell.rows for line in [line_of(*row)] if line is not None}
    faces = [(float(p[0]), float(p[1])) for p in face_points(lines)]
    scale = max([1.0, *(abs(v) for p in faces for v in p)])
    return faces + [tuple(v) for v in rng.uniform(-2.0 * scale, 2.0 * scale, (400, 2)).tolist()]


def test_every_controller_on_one_arm_is_one_type_of_model() -> None:
    types = {name: numba.typeof(build(SimConfig(controller=name)).model) for name in CONTROLLER_NAMES}
    assert len(set(types.values())) == 1, types
    assert build(SimConfig(controller="compliant")).model.n_models == FAMILY[0]


def test_every_chain_and_controller_is_one_type_of_model() -> None:
    """A planar three-link and the spatial Panda, a switched and a fixed controller each."""
    types = set()
    fields = {"three_link": dict(f_max=5.0), "panda": dict(f_max=1.5, limit=0.1)}
    for arm, controller in itertools.product(("three_link", "panda"), ("velocity", "stiff")):
        source = resolve_arm(arm)
        system = build(SimConfig(arm=arm, x_d=source.x_d, controller=controller,
                                 **{"limit": source.limit, **fields[arm]}))  # type: ignore[arg-type]
        types.add((numba.typeof(system.model), numba.typeof(system.arm.arrays)))
    assert len(types) == 1


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_the_padded_partition_puts_every_point_in_the_same_model(name: str) -> None:
    system = build(SimConfig(controller=name))
    assert system.plan is not None
    partition = system.plan.partition or system.config.resolved_partition()
    fields = _fields(partition, len(system.plan.models))
    padded = pad_family(fields)
    assert (len(padded["A_m"]), len(padded["H"]), len(padded["cell_model"])) == FAMILY
    H, strict, start, model = partition.arrays()
    for dm1, dm2 in _points(partition, np.random.default_rng(3)):
        assert _region(padded["H"], padded["strict"], padded["cell_start"], padded["cell_model"], dm1, dm2) \
            == _region(H, strict, start, model, dm1, dm2)


def test_random_small_partitions_keep_their_models_when_padded() -> None:
    """Cells of random half-planes that tile the plane: two bands split at a random line, or one cell."""
    rng = np.random.default_rng(17)
    for _ in range(60):
        a, b, c = (float(v) for v in rng.normal(size=3))
        cells = (Cell(rows=((a, b, c),), strict=(False,), model=int(rng.integers(2))),
                 Cell(rows=((-a, -b, -c),), strict=(True,), model=int(rng.integers(2))))
        everywhere = (Cell(rows=((0.0, 0.0, -1.0),), strict=(False,), model=0),)
        partition = Partition(cells=cells if rng.random() < 0.8 else everywhere)
        partition.check(2, scale=1.0)  # a tiling: each point in exactly one cell
        fields = _fields(partition, 2)
        padded = pad_family(fields)
        assert len(padded["H"]) == FAMILY[1] and len(padded["cell_model"]) == FAMILY[2]
        assert padded["A_m"] == fields["A_m"] and padded["K_star"] == fields["K_star"]
        H, strict, start, model = partition.arrays()
        for dm1, dm2 in _points(partition, rng):
            assert _region(padded["H"], padded["strict"], padded["cell_start"], padded["cell_model"], dm1, dm2) \
                == _region(H, strict, start, model, dm1, dm2)


def test_a_partition_beyond_the_family_is_left_as_it_is() -> None:
    fields = _fields(FOUR_CELLS, 2)
    assert pad_family(fields) == fields
    system = build(SimConfig(partition=FOUR_CELLS))
    assert (len(system.model.H), len(system.model.cell_model)) == (7, 4)
    assert build(dataclasses.replace(system.config, controller="compliant")).model.n_models == FAMILY[0]


def test_a_padded_copy_adds_nothing_to_v() -> None:
    """An adaptive controller of one model (the paper's law, one custom cell) is padded with a copy whose
    gains start at 0 and never adapt: V (smrac.mrac.lyapunov, summed over every model) must be the one
    model's V, from numpy, at random states."""
    from smrac.layout import gain_vector
    from smrac.mrac import lyapunov

    one_cell = Partition(cells=(Cell(rows=((0.0, 0.0, -1.0),), strict=(False,), model=0),))
    system = build(SimConfig(models=(SimConfig().models[0],), partition=one_cell))
    m = system.model
    assert m.adaptive and m.n_models == FAMILY[0]
    rng = np.random.default_rng(29)
    P, Gi = np.asarray(m.P), np.linalg.inv(np.asarray(m.Gamma[0]))
    for _ in range(50):
        state = system.initial_state() + rng.normal(size=system.initial_state().shape)
        dm1, dm2, d1, d2 = rng.normal(size=4)
        e = np.array([d1 - dm1, d2 - dm2])
        k = state[gain_vector(0, 0, m.n_models)] - np.asarray(m.K_star[0])
        expected = 0.5 * e @ P @ e + 0.5 * k @ Gi @ k
        np.testing.assert_allclose(lyapunov(m, state, 0, dm1, dm2, d1, d2), expected, rtol=1e-12, atol=1e-15)
