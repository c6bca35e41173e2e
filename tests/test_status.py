"""A run's status as a value (smrac.status): it renders to exactly the text that tables, summaries and
command lines have always held, and a saved table's text reads back to it.

Oracles: :func:`tests.support.oracles.status_text`, the text every run's status was made of before the value; the
texts themselves, written out; and what the faces printed when they split that text.
"""

from __future__ import annotations

import math

import pyarrow as pa
import pytest

from smrac.compare import Metrics, verdicts
from smrac.errors import ConfigError
from smrac.maps import cells
from smrac.status import RunStatus, from_step
from smrac.step import LEFT_RANGE, NOT_FINITE, NULL_SPEED, OK, OVER_LIMIT, STATUS
from tests.support.oracles import status_text

_STEPS_AND_DT = [(0, 1e-3), (1, 1e-3), (4321, 1e-3), (123_456, 2.5e-4), (7, 0.0125)]


@pytest.mark.parametrize("code", sorted(STATUS))
@pytest.mark.parametrize(("steps", "dt"), _STEPS_AND_DT)
def test_a_steps_status_renders_as_the_step_wrote_it(code: int, steps: int, dt: float) -> None:
    status = from_step(code, steps, dt)
    assert str(status) == status_text(code, steps, dt)
    assert status.ok == (code == OK)
    assert RunStatus.parse(str(status)) == RunStatus.parse(status_text(code, steps, dt))


@pytest.mark.parametrize("text", [
    "ok",
    f"{STATUS[3]} at t = 0.0000 s",
    "the state became non-finite at t = 12.3450 s",
    "config error: limit = 1.0: puts the safety box corner (1.08, 1.0) m beyond the arm's reach",
    "config error: phi = 0.5: note: at t = 3 s the model ...",  # " at t = " inside an error is not a time
    "refused: controller = 'certified': no certificate holds at dt = 0.01 s",
])
def test_a_tables_text_reads_back_to_the_status_that_renders_it(text: str) -> None:
    assert str(RunStatus.parse(text)) == text


def test_the_kinds_read_back_with_their_parts() -> None:
    assert RunStatus.parse("ok") == RunStatus()
    assert RunStatus.parse("the state became non-finite at t = 1.5000 s") == \
        RunStatus.stopped("the state became non-finite", 1.5)
    error = ConfigError("limit", 1.0, "is too large")
    assert RunStatus.parse(f"config error: {error}") == RunStatus.not_run(error)
    assert RunStatus.parse("refused: no certificate") == RunStatus.refused("no certificate")


@pytest.mark.parametrize("text", ["", "OK", "stopped", "the state became non-finite at t = soon s",
                                  "the state became non-finite at t = 1.0"])
def test_text_that_is_no_status_is_refused_by_name(text: str) -> None:
    with pytest.raises(ValueError, match=f"^not a run's status: {text!r}$"):
        RunStatus.parse(text)


def test_the_cause_is_the_text_without_its_time() -> None:
    """What the worst-force search and the comparison count runs by: the text up to " at t = "."""
    for status in (from_step(code, 4321, 1e-3) for code in STATUS):
        assert status.cause == str(status).split(" at t = ")[0]
    assert RunStatus.refused("no certificate").cause == "refused: no certificate"


@pytest.mark.parametrize(("kind", "detail", "time", "words"), [
    ("ok", "all fine", None, "'ok' has no detail"),
    ("stopped", "", 1.0, "'stopped' needs a detail"),
    ("stopped", "the state became non-finite", None, "'stopped' needs a time"),
    ("refused", "no certificate", 1.0, "'refused' has no time"),
    ("done", "x", None, "kind 'done' is not one of ok, stopped, config error, refused"),
])
def test_a_status_that_cannot_be_is_refused(kind: str, detail: str, time: float | None, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        RunStatus(kind, detail, time)  # type: ignore[arg-type]


def _row(controller: str, case: str, status: RunStatus) -> Metrics:
    nan = math.nan
    return Metrics(controller=controller, case=case, kind="force", xr_beyond_mm=0.0, ee_beyond_mm=0.0,
                   time_outside_s=0.0, max_tau=nan, max_torque_ratio=nan, saturated_fraction=nan, max_xr_acc=nan,
                   filter_rms=nan, filter_max=nan, effort_rms=nan, passivity_deficit=nan, status=status)


def test_the_verdicts_say_why_in_the_words_they_always_did() -> None:
    """A refusal first (the first in text order); else every distinct stop, times dropped, sorted."""
    singular, nonfinite = (from_step(code, 900, 1e-3) for code in (3, 2))
    rows = [_row("paper", "a", singular), _row("paper", "b", nonfinite), _row("paper", "c", from_step(2, 17, 1e-3)),
            _row("velocity", "a", RunStatus.refused("z reason")), _row("velocity", "b", RunStatus.refused("a reason")),
            _row("velocity", "c", singular), _row("certified", "a", RunStatus())]
    why = {name: v["why_unsafe"] for name, v in verdicts(rows).items()}
    assert why == {
        "paper": f"some runs stopped: {STATUS[3]}; the state became non-finite (0.00 mm is not safe when the run "
                 "ends early)",
        "velocity": "refused: a reason",
        "certified": "",
    }
    assert _row("paper", "a", singular).as_dict()["status"] == f"{STATUS[3]} at t = 0.9000 s"


def _table(statuses: list[str]) -> pa.Table:
    """A sweep's table of one controller over two cells (phi = 0.1, 0.2) at one force amplitude."""
    n = len(statuses)
    return pa.table({"controller": ["certified"] * n, "force_amplitude": [10.0] * n,
                     "phi": [0.1 + 0.1 * (k % 2) for k in range(n)], "ee_beyond_mm": [0.0] * n,
                     "certified": [True] * n, "status": statuses})


@pytest.mark.parametrize("code", [LEFT_RANGE, OVER_LIMIT, NULL_SPEED, NOT_FINITE])
def test_a_map_marks_a_cell_whose_run_stopped_on_any_stop(code: int) -> None:
    """A safety stop is a stop: the cell with the run that made one is marked, the other is not."""
    statuses = ["ok", "ok", str(from_step(code, 1234, 1e-3)), "ok"]
    _, cy, _, stopped, _ = cells(_table(statuses), "force_amplitude", "phi", "ee_beyond_mm", "certified")
    assert cy.tolist() == [0.1, 0.2] and stopped[:, 0].tolist() == [1.0, 0.0]


@pytest.mark.parametrize("text", ["stopped", "OK", "the safety stop: a joint left the range"])
def test_a_map_refuses_a_status_cell_that_is_no_status(text: str) -> None:
    """The table's text may come from disk: a cell that is no run's status is refused by name, not drawn as a
    stop (or as a run that reached its horizon)."""
    with pytest.raises(ValueError, match=f"^not a run's status: {text!r}$"):
        cells(_table(["ok", text]), "force_amplitude", "phi", "ee_beyond_mm", "certified")
