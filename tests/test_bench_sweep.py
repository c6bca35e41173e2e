"""``smrac bench --sweep``: every figure is there, positive and finite (the times themselves are not judged here:
the machine is shared, and a threshold would test its neighbours)."""

from __future__ import annotations

import json
import math

import pytest

from smrac import bench, cli
from smrac.bench import SweepBenchResult

TIMES = ("us_1_thread", "us_2_threads", "scaling", "cores_2_threads", "dask_s", "in_process_s", "dask_start_s",
         "dask_first_load_s")
RUNS = ("runs_1_thread_s", "runs_2_threads_s", "dask_runs_s", "in_process_runs_s")


def test_bench_sweep_json_has_every_figure(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "--sweep", "--json", "--scenarios", "8", "--duration", "0.02", "--repeats", "2",
                     "--dask-scenarios", "8", "--dask-duration", "0.02"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert out.count("\n") == 1  # one object
    assert set(data) == {"scenarios", "steps", "duration_s", "repeats", *TIMES, *RUNS, "load_average", "chunks",
                         "dask_scenarios", "dask_duration_s",
                         "dask_overhead_pct", "dask", "target_us", "target_scaling", "target_dask_pct"}
    assert (data["scenarios"], data["repeats"], data["chunks"]) == (8, 2, 4)
    assert data["steps"] == 8 * 20  # 0.02 s at dt = 1 ms, and none stopped
    for name in TIMES:
        assert math.isfinite(data[name]) and data[name] > 0, name
    for name in RUNS:
        assert len(data[name]) == 2 and all(math.isfinite(t) and t > 0 for t in data[name]), name
    assert math.isfinite(data["dask_overhead_pct"]) and data["dask_overhead_pct"] > -100
    assert (data["target_us"], data["target_scaling"], data["target_dask_pct"]) == (0.5, 1.8, 15.0)


def _result(**dask: object) -> SweepBenchResult:
    return SweepBenchResult(scenarios=1000, steps=2_000_000, duration_s=2.0, repeats=5, us_1_thread=0.4,
                            us_2_threads=0.42, scaling=1.9, runs_1_thread_s=(0.8,), runs_2_threads_s=(0.42,),
                            cores_2_threads=1.97, load_average=0.1, dask_scenarios=200, dask_duration_s=20.0,
                            chunks=4, **dask)


@pytest.mark.parametrize("installed", [True, False])
def test_bench_sweep_text(installed: bool, monkeypatch: pytest.MonkeyPatch,
                          capsys: pytest.CaptureFixture[str]) -> None:
    dask = {"dask_overhead_pct": 6.25, "dask_s": 1.7, "in_process_s": 1.6, "dask_start_s": 1.4,
            "dask_first_load_s": 3.7} if installed else {}
    monkeypatch.setattr(bench, "bench_sweep", lambda **_: _result(**dask))
    assert cli.main(["bench", "--sweep"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("sweep: a batch of 1000 paper scenarios x 2 s (2000000 scenario-steps), median of 5; "
                               "load average 0.10 on ")
    assert lines[1:4] == [
        "  1 thread:  0.400 µs per scenario-step per core (target ≤ 0.5)",
        "  2 threads: 0.420 µs per scenario-step per core (target ≤ 0.5)",
        "  scaling 1 → 2 threads: 1.90x (target ≥ 1.8x); the 2 threads had 1.97 cores (CPU time / wall time)",
    ]
    assert lines[4:] == ([
        "  Dask overhead: +6.2 % wall time (target ≤ 15 %): 1.700 s against 1.600 s",
        "    the same sweep of 200 scenarios x 20 s in 4 chunks, LocalCluster of 2 worker processes x 1 thread "
        "against in-process on 2 threads; not counted: the cluster's start-up 1.4 s, the workers' first load 3.7 s",
    ] if installed else ["  Dask: not installed (pip install 'smrac[dask]')"])


@pytest.mark.parametrize(("flags", "message"), [
    (["--scenarios", "0"], "scenarios = 0: must be at least 1"),
    (["--repeats", "0"], "repeats = 0: must be >= 1"),
])
def test_bench_sweep_bad_sizes_are_one_line(flags: list[str], message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "--sweep", *flags]) == 2
    assert capsys.readouterr().err == f"smrac: error: {message}\n"
