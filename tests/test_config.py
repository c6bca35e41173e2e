"""Validation of SimConfig and smrac.system.build: one ConfigError per bad input, with its exact message.

Each message is "field = value: reason" on one line (smrac.errors). The numbers
in the expected reasons are worked out by hand in the comments, not read back
from the library.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

from smrac.config import PAPER_MODELS, PAPER_P, SimConfig
from smrac.errors import ConfigError, CqlfError, SmracError
from smrac.system import build

_A1, _A2 = PAPER_MODELS


def _exact(message: str) -> str:
    return f"^{re.escape(message)}$"


# (id, SimConfig kwargs, expected message); raised by the SimConfig constructor itself.
_CONSTRUCTOR_CASES: list[tuple[str, dict[str, Any], str]] = [
    # s² − s + 5 = 0 has roots ½ ± j√19/2: real part +0.5.
    ("non_hurwitz_model", {"models": (((0.0, 1.0), (-5.0, 1.0)), _A2)},
     "models[0] = [[0.0, 1.0], [-5.0, 1.0]]: is not Hurwitz (an eigenvalue has real part 0.5)"),
    # A marginally stable model (s² + 4 = 0, roots ±2j) is not Hurwitz either.
    ("marginal_model", {"models": (_A1, ((0.0, 1.0), (-4.0, 0.0)))},
     "models[1] = [[0.0, 1.0], [-4.0, 0.0]]: is not Hurwitz (an eigenvalue has real part 0)"),
    ("P_indefinite", {"P": ((1.0, 0.0), (0.0, -1.0))},
     "P = [[1.0, 0.0], [0.0, -1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("P_asymmetric", {"P": ((8.16, 2.22), (2.0, 3.90))},
     "P = [[8.16, 2.22], [2.0, 3.9]]: must be symmetric"),
    ("Q_semidefinite", {"Q": (((1.0, 0.0), (0.0, 0.0)), ((1.0, 0.0), (0.0, 1.0)))},
     "Q[0] = [[1.0, 0.0], [0.0, 0.0]]: must be positive definite (smallest eigenvalue 0)"),
    # [[1, 2], [2, 1]] has eigenvalues 3 and −1.
    ("Q_indefinite", {"Q": (((1.0, 0.0), (0.0, 1.0)), ((1.0, 2.0), (2.0, 1.0)))},
     "Q[1] = [[1.0, 2.0], [2.0, 1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("gamma1_zero", {"gamma1": 0.0}, "gamma1 = 0.0: must be > 0 (Γ positive definite)"),
    ("gamma2_negative", {"gamma2": -5.0}, "gamma2 = -5.0: must be > 0 (Γ positive definite)"),
    ("gammas_indefinite",
     {"gammas": (((200.0, 0.0), (0.0, 200.0)), ((1.0, 2.0), (2.0, 1.0)))},
     "gammas[1] = [[1.0, 2.0], [2.0, 1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("phi_half", {"phi": 0.5}, "phi = 0.5: must lie in [0, 0.5)"),
    ("phi_negative", {"phi": -0.01}, "phi = -0.01: must lie in [0, 0.5)"),
    ("limit_zero", {"limit": 0.0}, "limit = 0.0: must be > 0 m"),
    ("limit_negative", {"limit": -1.0}, "limit = -1.0: must be > 0 m"),
    ("dt_zero", {"dt": 0.0}, "dt = 0.0: must lie in (0, 0.01] s"),
    ("dt_negative", {"dt": -0.001}, "dt = -0.001: must lie in (0, 0.01] s"),
    ("dt_too_large", {"dt": 0.0101}, "dt = 0.0101: must lie in (0, 0.01] s"),
    ("dt_nan", {"dt": float("nan")}, "dt = nan: must be finite"),
    ("velocity_gain_negative", {"velocity_gain": -0.05},
     "velocity_gain = -0.05: must be >= 0 s (c of the switching surface |Δ_m1 + c Δ_m2| = (1−φ)L)"),
    # 0.0005 / 0.001 = 0.5 steps: round() gives 0 (half to even), so no step would run.
    ("duration_half_a_step", {"duration": 0.0005},
     "duration = 0.0005: rounds to no step at dt = 0.001 s (it is at most half a step; 0 asks for none)"),
    ("duration_below_dt", {"duration": 0.004, "dt": 0.01},
     "duration = 0.004: rounds to no step at dt = 0.01 s (it is at most half a step; 0 asks for none)"),
]


def test_a_duration_of_one_step_or_none_is_accepted() -> None:
    assert SimConfig(duration=0.0).duration == 0.0  # `smrac run --duration 0`: no step, asked for
    assert SimConfig(duration=0.00051).duration == 0.00051  # 0.51 steps: one
    assert SimConfig(velocity_gain=0.0).velocity_gain == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [pytest.param(kwargs, message, id=case) for case, kwargs, message in _CONSTRUCTOR_CASES],
)
def test_bad_parameters_are_rejected_at_construction(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=_exact(message)) as info:
        SimConfig(**kwargs)
    assert "\n" not in str(info.value)
    assert info.value.field == message.split(" = ")[0]


# (id, SimConfig kwargs, expected message); raised by build, which knows the arm (reach 1.7 m).
_BUILD_CASES: list[tuple[str, dict[str, Any], str]] = [
    # P = I: I + A1 + A1ᵀ = [[1, −4], [−4, −17]], λ_max = (−16 + √388)/2 = +1.849;
    #        I + A2 + A2ᵀ = [[1, −19], [−19, −49]], λ_max = (−48 + √3944)/2 = +7.401.
    ("P_fails_the_lmi", {"P": ((1.0, 0.0), (0.0, 1.0))},
     "P = [[1.0, 0.0], [0.0, 1.0]]: P fails the LMI for model 1 (λ_max = +1.849 > 0), "
     "model 2 (λ_max = +7.401 > 0)"),
    ("x_d_beyond_reach", {"x_d": (2.0, 0.0)},
     "x_d = (2.0, 0.0): is out of reach (|x_d| = 2 m, reach 0..1.7 m)"),
    # |x_d| = 1.65 m: 0.05 m inside the outer singular circle l1 + l2 = 1.7 m.
    ("x_d_near_outer_singularity", {"x_d": (1.65, 0.0), "limit": 0.02},
     "x_d = (1.65, 0.0): is 0.05 m from a singular configuration (needs >= 0.1 m)"),
    # |x_d| = 0.05 m: 0.05 m from the base, the inner singular point |l1 − l2| = 0.
    ("x_d_near_the_base", {"x_d": (0.0, 0.05)},
     "x_d = (0.0, 0.05): is 0.05 m from a singular configuration (needs >= 0.1 m)"),
    # Corners (±1.3, 0.3 ± 1.3): the first farthest, (−1.3, 1.6), is 2.06 m from the base.
    ("safety_box_beyond_reach", {"limit": 1.3},
     "limit = 1.3: puts the safety box corner (-1.3, 1.6) m beyond the arm's reach 1.7 m"),
]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [pytest.param(kwargs, message, id=case) for case, kwargs, message in _BUILD_CASES],
)
def test_bad_combinations_are_rejected_by_build(kwargs: dict[str, Any], message: str) -> None:
    config = SimConfig(**kwargs)  # each field alone is valid
    with pytest.raises(ConfigError, match=_exact(message)) as info:
        build(config)
    assert "\n" not in str(info.value)


def test_the_lmi_numbers_in_the_message_are_the_eigenvalues() -> None:
    """The hand-derived λ_max of the P = I case above, checked in numpy."""
    for A, expected in ((_A1, 1.849), (_A2, 7.401)):
        A = np.array(A)
        assert np.linalg.eigvalsh(np.eye(2) + A + A.T).max() == pytest.approx(expected, abs=5e-4)


def test_the_defaults_are_valid_and_use_the_papers_p() -> None:
    config = SimConfig()
    assert config.threshold == pytest.approx(0.998, abs=1e-15)
    system = build(config)
    assert system.P_source == "paper"
    np.testing.assert_array_equal(system.model.P, np.array(PAPER_P))
    assert system.cqlf.feasible


def test_the_safety_box_may_touch_the_reach_but_not_pass_it() -> None:
    """The default box around (0, 0.3) with L = 1 has its far corner at √(1 + 1.69) = 1.640 m."""
    build(SimConfig(limit=1.0))
    # L = 1.045: corner (1.045, 1.345), 1.7032 m > 1.7 m.
    with pytest.raises(ConfigError, match=r"^limit = 1\.045: puts the safety box corner"):
        build(SimConfig(limit=1.045))


def test_config_errors_belong_to_one_hierarchy() -> None:
    assert issubclass(ConfigError, SmracError)
    assert issubclass(CqlfError, ConfigError)
    assert issubclass(ConfigError, ValueError)
