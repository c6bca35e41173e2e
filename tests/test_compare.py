"""``smrac compare`` (JSON schema, verdicts, figures) and the dashboard's headless loop against ``smrac run``.

Oracles: the Metrics dataclass's own fields for the schema; the end-effector's excess
recomputed here from library runs of the same inputs; the verdicts recomputed from the
rows; PNG signatures; and, for the headless dashboard, the offline run's summary.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import pathlib
from typing import Any

import numpy as np
import pytest

from smrac import cli, forces
from smrac.cli import build_parser, config_from_args
from smrac.compare import BATTERY, FORCE_S, NUMERICAL, Metrics
from smrac.config import SimConfig
from smrac.layout import COL
from smrac.realtime import run_headless
from smrac.sim import RunResult, Summary, run
from smrac.system import build

#: Summaries of the same loop run offline and by the live loop's thread: the same compiled step
#: over the same 2000 steps, so equal up to the order of the running maxima's folds (chunks);
#: 1e-12 on O(1) figures leaves room for that and nothing else.
_TOL_SUMMARY = 1e-12
#: Summary fields that measure the machine, not the run.
_WALL_CLOCK = {"wall_time", "realtime_factor"}
_VERDICT_KEYS = {"safe_on_every_force", "worst_ee_beyond_mm", "effort_vs_compliant", "max_torque_ratio",
                 "saturated_percent", "passivity_deficit_J", "why_unsafe"}
_Compared = tuple[dict[str, Any], pathlib.Path, str]  # the parsed JSON, the figures' folder, stderr


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


def _ee_beyond_mm(result: RunResult) -> float:
    """The end-effector's largest |x − x_d| beyond L per axis [mm], 0 inside: computed from the log here."""
    cfg = result.system.config
    ee = result.log[:, [COL["ee_x"], COL["ee_y"]]] - np.asarray(cfg.x_d)
    assert np.all(np.isfinite(ee))
    return 1e3 * max(0.0, float((np.abs(ee) - cfg.limit).max()))


@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> _Compared:
    """One `smrac compare --json --controllers paper,certified --figures DIR` (about 5 s), its stdout
    and stderr captured here (a module fixture cannot use capsys)."""
    figures = tmp_path_factory.mktemp("compare") / "figs"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = _main(["compare", "--json", "--controllers", "paper,certified", "--figures", str(figures)])
    assert status == 0, err.getvalue()
    return json.loads(out.getvalue()), figures, err.getvalue()


def test_compare_json_has_the_metrics_schema(compared: _Compared) -> None:
    data, _, err = compared
    assert err == ""
    assert set(data) == {"rows", "verdicts"}
    rows = data["rows"]
    assert isinstance(rows, list)
    fields = [f.name for f in dataclasses.fields(Metrics)]
    assert len(rows) == 2 * len(BATTERY)
    for row in rows:
        assert isinstance(row, dict) and list(row) == fields
        for name in fields:  # every number finite, or null where there is none (effort on a force)
            value = row[name]
            assert value is None or isinstance(value, (str, int, float)), (name, value)
            if isinstance(value, float):
                assert math.isfinite(value)
        assert (row["effort_rms"] is None) == (row["kind"] == "force")
    # every (controller, input) once, in the battery's order, paper first
    expected = [(c, case.name, case.kind) for c in ("paper", "certified") for case in BATTERY]
    assert [(r["controller"], r["case"], r["kind"]) for r in rows] == expected


def test_compare_verdicts(compared: _Compared) -> None:
    data, _, _ = compared
    rows, verdicts = data["rows"], data["verdicts"]
    assert isinstance(rows, list) and isinstance(verdicts, dict)
    assert list(verdicts) == ["paper", "certified"]
    for name, verdict in verdicts.items():
        assert set(verdict) == _VERDICT_KEYS
        mine = [r for r in rows if r["controller"] == name and r["kind"] == "force"]
        worst = max(r["ee_beyond_mm"] for r in mine)
        assert verdict["worst_ee_beyond_mm"] == worst  # recomputed from the rows
        safe = all(r["ee_beyond_mm"] <= 1e3 * NUMERICAL and r["status"] == "ok" for r in mine)
        assert verdict["safe_on_every_force"] is safe
        assert verdict["effort_vs_compliant"] is None  # compliant was not run: no ratio
        everything = [r for r in rows if r["controller"] == name]
        assert verdict["max_torque_ratio"] == max(r["max_torque_ratio"] for r in everything)
        assert verdict["saturated_percent"] == 100.0 * max(r["saturated_fraction"] for r in everything)
        assert (verdict["why_unsafe"] == "") is safe
    assert verdicts["paper"]["safe_on_every_force"] is False
    assert verdicts["paper"]["worst_ee_beyond_mm"] > 50.0  # README: 79.79 mm
    assert verdicts["certified"]["safe_on_every_force"] is True
    assert verdicts["certified"]["max_torque_ratio"] <= 1.0  # within the URDF's effort: never saturated
    assert verdicts["certified"]["saturated_percent"] == 0.0
    assert all(r["status"] == "ok" for r in rows if r["controller"] == "certified")


def test_compare_rows_match_runs_made_here(compared: _Compared,
                                           paper_run: RunResult) -> None:
    """Two rows against the end-effector measured here on library runs of the same input."""
    data, _, _ = compared
    rows = {(r["controller"], r["case"]): r for r in data["rows"]}
    # the paper force (60 s, the conftest's session run): README's 20.87 mm
    assert rows["paper", "paper force"]["ee_beyond_mm"] == _ee_beyond_mm(paper_run)
    assert rows["paper", "paper force"]["ee_beyond_mm"] == pytest.approx(20.87, abs=0.01)
    # 20 N held on x for FORCE_S seconds, both controllers
    for controller in ("paper", "certified"):
        table = forces.step_force(FORCE_S, 0.001, 20.0, (1.0, 0.0))
        result = run(build(SimConfig(controller=controller, force="table", force_table=table, duration=FORCE_S)),
                     raise_on_failure=False)
        row = rows[controller, "step x"]
        assert row["ee_beyond_mm"] == _ee_beyond_mm(result)
        assert row["status"] == result.summary.status == "ok"
    assert rows["paper", "step x"]["ee_beyond_mm"] > 50.0  # README: 76 mm under a constant 20 N
    assert rows["certified", "step x"]["ee_beyond_mm"] == 0.0


def test_compare_figures_are_two_pngs(compared: _Compared) -> None:
    _, figures, _ = compared
    assert sorted(p.name for p in figures.iterdir()) == ["compare-effort.png", "compare-violation.png"]
    for path in figures.iterdir():
        blob = path.read_bytes()
        assert blob[:8] == b"\x89PNG\r\n\x1a\n" and len(blob) > 10_000


# --- the dashboard's headless loop is the offline run ---------------------------------------------

_DASHBOARD = ["dashboard", "--headless", "--fast", "--controller", "certified", "--duration", "2",
              "--scenario", "paper"]


def _headless_summary() -> Summary:
    """What `smrac dashboard --headless --fast ...` runs, through its own parser and config."""
    args = build_parser().parse_args(_DASHBOARD)
    config = config_from_args(args)
    assert config.controller == "certified"
    return run_headless(config, args.duration, scenario=args.scenario, realtime=not args.fast)


def test_headless_dashboard_summary_is_the_run_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--controller", "certified", "--duration", "2", "--json"]) == 0
    offline = json.loads(capsys.readouterr().out)
    assert offline["controller"] == "certified" and offline["scenario"] == "paper"
    live = _headless_summary()
    checked = 0
    for field in dataclasses.fields(Summary):
        if field.name in _WALL_CLOCK:
            continue
        ours, theirs = getattr(live, field.name), offline[field.name]
        if isinstance(ours, tuple):
            assert len(ours) == len(theirs), field.name
            pairs = list(zip(ours, theirs, strict=True))
        else:
            pairs = [(ours, theirs)]
        for a, b in pairs:
            if isinstance(a, str) or b is None:
                assert a == b, field.name
            else:
                assert math.isfinite(a) and math.isfinite(b), field.name
                assert a == pytest.approx(b, rel=_TOL_SUMMARY, abs=_TOL_SUMMARY), field.name
            checked += 1
    assert checked >= 20
    assert live.steps == 2000 and live.status == "ok"
    assert live.max_abs_d1[1] > 0.5  # the paper force moved it: not two summaries of rest


def test_headless_dashboard_command_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(_DASHBOARD) == 0
    out = capsys.readouterr().out
    assert "2000 steps" in out and "status: ok" in out


def _row(controller: str, case: str, status: Any) -> Metrics:
    values = {f.name: 0.0 for f in dataclasses.fields(Metrics)}
    return Metrics(**{**values, "controller": controller, "case": case, "kind": "force",  # type: ignore[arg-type]
                      "status": status})


def test_the_table_tells_each_cause_once_and_explains_its_columns() -> None:
    """A cause of a stop is a long sentence: the rows and the verdicts name it by a number, and it is told once
    under the table; every column of the rows is explained there too."""
    from smrac.cli._compare import COLUMNS, format_table
    from smrac.status import RunStatus
    from smrac.step import SINGULAR, STATUS

    singular = STATUS[SINGULAR]
    rows = [_row("paper", "step x", RunStatus.stopped(singular, 0.303)),
            _row("paper", "chirp", RunStatus.stopped(singular, 12.5)),
            _row("stiff", "step x", RunStatus.refused("no partition here")),
            _row("stiff", "chirp", RunStatus())]
    text = format_table(rows)
    assert text.count(singular) == 1 and text.count("no partition here") == 1
    lines = text.splitlines()
    assert [line.split("  ")[-1].strip() for line in lines[2:6]] == [
        "stopped (1) at t = 0.303 s", "stopped (1) at t = 12.500 s", "refused (2)", "ok"]
    assert f"  (1) {singular}" in lines and "  (2) no partition here" in lines
    head = lines[0]
    for name, meaning in COLUMNS:
        assert name in head and any(line.startswith(f"  {name} ") and meaning in line for line in lines)
    verdict = next(line for line in lines if line.startswith("paper ") and "NO" in line)
    assert verdict.endswith("some runs stopped: (1) (0.00 mm is not safe when the run ends early)")
    assert max(len(line) for line in lines[:6]) <= 140  # was about 200 with the cause on every row
