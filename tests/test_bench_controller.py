"""``smrac bench --controller-object``: the controller object's latency per call, the one copy of what
benchmarks/bench_controller.py prints (a few calls here: the figures themselves are the benchmark's)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smrac.bench import latency_figures
from smrac.cli import main


def test_the_figures_are_the_percentiles_of_the_calls() -> None:
    ns = np.arange(1, 1001, dtype=np.int64) * 1000  # 1 … 1000 µs
    f = latency_figures(ns)
    assert f["calls"] == 1000 and f["max_us"] == 1000.0
    assert f["median_us"] == pytest.approx(500.5) and f["p99_us"] == pytest.approx(990.01)
    assert f["p999_us"] == pytest.approx(999.001)


def test_the_command_times_each_arm_it_is_given(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--controller-object", "--calls", "300", "--burners", "0", "--arms", "two_link",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    f = r["two_link"]
    assert f["calls"] == 300 and r["burners"] == 0 and "panda" not in r
    assert 0.0 < f["median_us"] <= f["p99_us"] <= f["p999_us"] <= f["max_us"]


@pytest.mark.parametrize(("argv", "line"), [
    (["--arms", "two_link,nope"], "arms = 'two_link,nope': must be a comma list of two_link, three_link, panda"),
    (["--calls", "0", "--arms", "two_link"], "calls = 0: must be >= 1"),
    (["--burners", "-1", "--arms", "two_link"], "burners = -1: must be >= 0"),
])
def test_bad_input_is_one_line(argv: list[str], line: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--controller-object", *argv]) == 2
    assert capsys.readouterr().err == f"smrac: error: {line}\n"
