"""Sweeps: the batch against `smrac run`, the fold against numpy, the table on disk, and the CLI's errors.

Oracles: each scenario run alone through :func:`smrac.sim.run` (what ``smrac run``
does) for the batch; the comparison's figures written here with numpy, straight
from their definitions, for the fold; an uninterrupted sweep for a resumed one;
a brute-force maximum for the maps' cells.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import pathlib
import random
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from smrac import cli
from smrac.batch import run_batch
from smrac.cli import parse_grid, parse_random
from smrac.compare import BATTERY
from smrac.config import SimConfig
from smrac.forces import ForceTable
from smrac.layout import COL, N_AXES, column
from smrac.maps import cells, write_map
from smrac.metrics import EFFORT_REGION, FIGURES, NUMERICAL, figures, fold_log, new_accumulator
from smrac.results import TableWriter, local_runner, read_table, run_sweep
from smrac.sim import RunResult, run
from smrac.sweep import Columns, Sweep, run_chunk
from smrac.system import build

#: The fold adds the filter's and the effort's squares in row order, numpy pairwise: the sums
#: differ in their last bits, and nothing else may differ. Every other figure is a max or a count.
_TOL_SUM = 1e-12


def _main(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def _numpy_figures(result: RunResult) -> dict[str, float]:
    """The comparison's figures from their definitions, with numpy on the whole log."""
    cfg, log = result.system.config, result.log
    x_d = np.asarray(cfg.x_d)
    xr = log[:, [column("xr", a) for a in range(N_AXES)]] - x_d
    ee = log[:, [column("ee", a) for a in range(N_AXES)]] - x_d
    outside = np.abs(ee).max(axis=1) > cfg.limit + NUMERICAL
    filt = log[:, [column("filter", a) for a in range(N_AXES)]]
    acc = np.diff(xr, n=2, axis=0) / cfg.dt**2 if log.shape[0] > 2 else np.zeros((1, N_AXES))
    hand = log[:, [column("hand", a) for a in range(N_AXES)]] - x_d
    inside = np.abs(hand).max(axis=1) <= EFFORT_REGION * cfg.limit
    force = np.hypot(log[:, COL["f_x"]], log[:, COL["f_y"]])
    regions = log[:, [column("region", a) for a in range(N_AXES)]]
    ee_abs = log[:, [column("ee", a) for a in range(N_AXES)]]
    f = log[:, [column("f", a) for a in range(N_AXES)]]
    energy = np.concatenate([[0.0], np.cumsum(np.sum(f[:-1] * np.diff(ee_abs, axis=0), axis=1))])
    return {
        "xr_beyond_mm": 1e3 * max(0.0, float(np.abs(xr).max()) - cfg.limit),
        "ee_beyond_mm": 1e3 * max(0.0, float(np.abs(ee).max()) - cfg.limit),
        "ee_max_mm": 1e3 * float(np.abs(ee).max()),
        "time_outside_s": float(outside.sum() * cfg.dt),
        "max_tau": float(np.abs(log[:, [COL["tau1"], COL["tau2"]]]).max()),
        "max_torque_ratio": float((np.abs(log[:, [COL["tau1"], COL["tau2"]]])
                                   / np.asarray(result.system.model.joint_limits)).max()),
        "saturated_fraction": float(np.any(log[:, [COL["tau1"], COL["tau2"]]]
                                           != log[:, [COL["tau_applied1"], COL["tau_applied2"]]], axis=1).mean()),
        "max_xr_acc": float(np.abs(acc).max()),
        "filter_rms": float(np.sqrt(np.mean(filt**2))), "filter_max": float(np.abs(filt).max()),
        "effort_rms": float(np.sqrt(np.mean(force[inside] ** 2))) if inside.any() else math.nan,
        "switches": float(np.count_nonzero(np.diff(regions, axis=0))),
        "energy_in": float(energy[-1]),
        "passivity_deficit": max(0.0, -float(energy.min())),
    }


def _close(a: float, b: float, tol: float = 0.0) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol * max(1.0, abs(b))


_SUMMED = {"filter_rms", "effort_rms", "energy_in", "passivity_deficit"}


@pytest.mark.parametrize("case", [c for c in BATTERY if c.name in ("paper force", "square 0.25 Hz", "push to 1.3 L")],
                         ids=lambda c: c.name)
@pytest.mark.parametrize("controller", ["paper", "certified"])
def test_the_fold_equals_the_figures_computed_with_numpy(case: Any, controller: str) -> None:
    config = case.configure(SimConfig(controller=controller, duration=8.0))
    config = dataclasses.replace(config, duration=8.0)
    hands = case.hands(config)
    result = run(build(config), hands=None if hands is None else hands[:8000], raise_on_failure=False)
    acc = new_accumulator()
    fold_log(acc, result.log, 2, 2, (config.x_d[0], config.x_d[1], 0.0), config.limit,
             result.system.model.tau_max)
    got, want = figures(acc, config.limit, config.dt), _numpy_figures(result)
    assert got.keys() == set(FIGURES)
    for name in FIGURES:
        assert _close(got[name], want[name], _TOL_SUM if name in _SUMMED else 0.0), (name, got[name], want[name])
    if case.kind == "path":
        assert math.isfinite(got["effort_rms"]) and got["effort_rms"] > 0.0
    else:
        assert math.isnan(got["effort_rms"])


def _mixed_sweep(tmp_path: pathlib.Path) -> Sweep:
    """Every kind of swept field, table forces and a file source, two controller families; with dt and F_max
    random, each scenario's table is its own, of its own length."""
    recorded = tmp_path / "push.csv"
    recorded.write_text("t,f_x,f_y\n0,12,-9\n0.7,-20,3\n1.4,0,0\n", encoding="ascii")
    return Sweep(
        base=SimConfig(),
        controllers=("paper", "velocity", "certified", "compliant", "clamp", "cbf"),
        forces=("paper", "step-diagonal", "bang-bang-1", f"file:{recorded}"),
        grid=(parse_grid("force_amplitude=8,20"),),
        random=(parse_random("gamma2=200:3000"), parse_random("phi=0.001:0.2"), parse_random("kp=150:900"),
                parse_random("x_d_x=-0.05:0.05"), parse_random("spring_d=0:5"), parse_random("force_omega=0.1:3"),
                parse_random("f_max=10:20"), parse_random("dt=0.0008:0.0012")),  # a table of its own each
        samples=3, seed=7, duration=2.0, chunk=5)


def test_a_batch_is_the_scenarios_run_alone_bit_for_bit(tmp_path: pathlib.Path) -> None:
    """A random sample of scenarios of a mixed sweep: the batch's figures equal `smrac run`'s log folded and
    measured with numpy, and its final state equals the run's, exactly."""
    sweep = _mixed_sweep(tmp_path)
    picks = random.Random(3).sample(range(sweep.size), 24)
    by_family: dict[bool, list[int]] = {}
    for i in picks:
        by_family.setdefault(sweep.params(i)["controller"] in ("paper", "velocity", "certified"), []).append(i)
    checked = 0
    for indices in by_family.values():
        systems = [build(sweep.config(i)) for i in indices]
        batch = run_batch(systems, threads=2)
        for b, (i, system) in enumerate(zip(indices, systems, strict=True)):
            alone = run(system, raise_on_failure=False)
            assert batch.status[b] == alone.status and str(batch.status[b]) == alone.summary.status, i
            assert batch.steps[b] == alone.log.shape[0], i
            np.testing.assert_array_equal(batch.states[b], alone.state, err_msg=f"scenario {i}")
            want = _numpy_figures(alone)
            for name in FIGURES:
                assert _close(batch.figures[b][name], want[name], _TOL_SUM if name in _SUMMED else 0.0), \
                    (i, name, batch.figures[b][name], want[name])
            assert batch.figures[b]["switches"] == sum(alone.summary.switches)
            checked += 1
    assert checked == len(picks)


def test_a_combination_that_fails_to_build_is_a_row_that_says_why() -> None:
    """x_d = (0.1, 0.3) and L = 1 m are each valid on the base, but together the box's corner leaves the
    arm's reach."""
    sweep = Sweep(base=SimConfig(limit=0.5), grid=(parse_grid("x_d_x=0,0.1"), parse_grid("limit=0.5,1")),
                  duration=0.5)
    rows = run_chunk(sweep, 0, 4)
    assert rows["status"][:3] == ["ok"] * 3 and rows["steps"][:3] == [500] * 3
    assert rows["status"][3].startswith("config error: limit = 1.0: puts the safety box corner")
    assert rows["steps"][3] == 0 and all(math.isnan(rows[name][3]) for name in FIGURES)


def test_one_thread_and_two_give_the_same_rows(tmp_path: pathlib.Path) -> None:
    sweep = _mixed_sweep(tmp_path)
    first, end = sweep.chunks()[1]
    one = run_chunk(sweep, first, end, threads=1)
    two = run_chunk(sweep, first, end, threads=2)
    assert _same(one, two)


def _same(a: Columns, b: Columns) -> bool:
    if a.keys() != b.keys():
        return False
    for name in a:
        for x, y in zip(a[name], b[name], strict=True):
            if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                continue
            if x != y:
                return False
    return True


def test_scenarios_are_ordered_and_sampled_reproducibly() -> None:
    sweep = Sweep(base=SimConfig(), controllers=("paper", "stiff"), forces=("paper", "off"),
                  grid=(parse_grid("kp=100:400:4"),), random=(parse_random("gamma1=10:20"),), samples=5, seed=1)
    assert sweep.size == 2 * 2 * 4 * 5
    params = [sweep.params(i) for i in range(sweep.size)]
    assert [p["controller"] for p in params] == ["paper"] * 40 + ["stiff"] * 40
    assert [p["kp"] for p in params[:20]] == [100.0] * 5 + [200.0] * 5 + [300.0] * 5 + [400.0] * 5
    gammas = [p["gamma1"] for p in params[:5]]
    assert all(10.0 <= g <= 20.0 for g in gammas) and len(set(gammas)) == 5
    assert [p["gamma1"] for p in params[5:10]] == gammas  # the same sample on every grid point
    again = Sweep(base=SimConfig(), controllers=("paper", "stiff"), forces=("paper", "off"),
                  grid=(parse_grid("kp=100:400:4"),), random=(parse_random("gamma1=10:20"),), samples=5, seed=1)
    assert [again.params(i) for i in range(sweep.size)] == params
    lhs = dataclasses.replace(sweep, sampler="lhs")
    strata = sorted(int((lhs.params(i)["gamma1"] - 10.0) / 2.0) for i in range(5))
    assert strata == [0, 1, 2, 3, 4]  # a Latin hypercube puts one point in each fifth
    assert all(end - first <= sweep.chunk for first, end in sweep.chunks())
    assert {sweep.params(first)["controller"] for first, end in sweep.chunks()} == {"paper", "stiff"}


def _small(chunk: int = 4) -> Sweep:
    return Sweep(base=SimConfig(), controllers=("paper", "certified"),
                 grid=(parse_grid("force_amplitude=6:20:3"), parse_grid("force_omega=0.5,2")), duration=1.5,
                 chunk=chunk)


class _InterruptedError(Exception):
    pass


def _failing_after(n: int, seen: list[int]) -> Any:
    def runner(sweep: Sweep, todo: Sequence[int], progress: Any) -> Iterator[tuple[int, Columns]]:
        for count, (k, columns) in enumerate(local_runner()(sweep, todo, progress)):
            if count == n:
                raise _InterruptedError
            seen.append(k)
            yield k, columns
    return runner


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_an_interrupted_sweep_resumes_without_redoing_its_chunks(tmp_path: pathlib.Path, suffix: str) -> None:
    sweep = _small()
    whole, _ = run_sweep(sweep, tmp_path / f"whole{suffix}")
    out = tmp_path / f"cut{suffix}"
    first: list[int] = []
    with pytest.raises(_InterruptedError):
        run_sweep(sweep, out, runner=_failing_after(2, first))
    assert first == [0, 1] and not out.exists()
    with pytest.raises(Exception, match="--resume"):
        run_sweep(sweep, out)
    again: list[int] = []
    table, resumed = run_sweep(sweep, out, resume=True, runner=_failing_after(99, again))
    assert resumed == 2 and again == list(range(2, len(sweep.chunks())))
    assert _same(table.to_pydict(), whole.to_pydict())
    assert _same(read_table(out).to_pydict(), read_table(tmp_path / f"whole{suffix}").to_pydict())
    assert sorted(r["scenario"] for r in table.to_pylist()) == list(range(sweep.size))
    assert not out.with_name(out.name + ".parts").exists()


def test_a_resume_redoes_parts_that_are_broken_or_of_another_chunk(tmp_path: pathlib.Path) -> None:
    """A truncated, an empty, a garbage part, and a valid part copied from another chunk: each is named in
    one line before any chunk runs, and redone; the table is the uninterrupted sweep's."""
    sweep = Sweep(base=SimConfig(), grid=(parse_grid("force_amplitude=4:20:10"),), duration=0.3, chunk=2)
    whole, _ = run_sweep(sweep, tmp_path / "whole.parquet")
    out = tmp_path / "cut.parquet"
    with pytest.raises(_InterruptedError):
        run_sweep(sweep, out, runner=_failing_after(4, []))
    parts = out.with_name(out.name + ".parts")
    part = [parts / f"part-{k:06d}.parquet" for k in range(len(sweep.chunks()))]
    good = part[0].read_bytes()
    part[0].write_bytes(good[: len(good) // 2])  # truncated
    part[1].write_bytes(b"")  # empty
    part[2].write_bytes(b"PAR1 garbage PAR1")
    part[4].write_bytes(part[3].read_bytes())  # chunk 3's rows under chunk 4's name
    events: list[str] = []

    def runner(sweep: Sweep, todo: Sequence[int], progress: Any) -> Iterator[tuple[int, Columns]]:
        events.append(f"run {list(todo)}")
        yield from local_runner()(sweep, todo, progress)

    table, resumed = run_sweep(sweep, out, resume=True, runner=runner, notify=events.append)
    assert resumed == 1  # chunk 3 alone
    assert events[-1] == "run [0, 1, 2, 4]", events
    assert len(events) == 5 and [e.split(" ")[1] for e in events[:4]] == [str(part[k]) for k in (0, 1, 2, 4)]
    assert all("\n" not in e for e in events)
    assert events[3] == (f"part {part[4]} holds other scenarios than the chunk's (its scenario column differs): "
                         "redoing chunk 4 (scenarios 8 to 9)")
    assert events[0].endswith("redoing chunk 0 (scenarios 0 to 1)") and "cannot be read as a part" in events[0]
    assert _same(table.to_pydict(), whole.to_pydict())


def test_a_broken_part_is_one_line_on_the_command_line(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "s.parquet"
    argv = ["sweep", "--grid", "force_amplitude=4:20:4", "--duration", "0.3", "--chunk", "2", "--out", str(out)]
    sweep = Sweep(base=SimConfig(), grid=(parse_grid("force_amplitude=4:20:4"),), duration=0.3, chunk=2)
    with pytest.raises(_InterruptedError):
        run_sweep(sweep, out, runner=_failing_after(1, []))
    part = out.with_name(out.name + ".parts") / "part-000000.parquet"
    part.write_bytes(part.read_bytes()[:100])
    code, stdout, stderr = _main([*argv, "--resume"])
    assert code == 0, stderr
    assert "Traceback" not in stderr
    line = next(line for line in stderr.splitlines() if "part-000000" in line)
    assert line.startswith(f"sweep: part {part} cannot be read as a part (")
    assert line.endswith(": redoing chunk 0 (scenarios 0 to 1)")
    assert "0 chunks resumed" not in stdout and pq.read_table(out).num_rows == 4


def test_a_resume_of_another_sweep_is_refused(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "s.parquet"
    with pytest.raises(_InterruptedError):
        run_sweep(_small(), out, runner=_failing_after(1, []))
    with pytest.raises(Exception, match="another sweep"):
        TableWriter(out, _small(chunk=5), resume=True)


def test_parquet_and_csv_hold_the_same_rows(tmp_path: pathlib.Path) -> None:
    sweep = _small()
    run_sweep(sweep, tmp_path / "a.parquet")
    run_sweep(sweep, tmp_path / "a.csv")
    a, b = read_table(tmp_path / "a.parquet"), read_table(tmp_path / "a.csv")
    assert a.num_rows == b.num_rows == sweep.size
    assert _same(a.to_pydict(), b.to_pydict())


def test_a_map_cell_is_the_worst_scenario_in_it(tmp_path: pathlib.Path) -> None:
    sweep = Sweep(base=SimConfig(), controllers=("paper",), forces=("paper", "step-x"),
                  grid=(parse_grid("force_amplitude=10,20"), parse_grid("gamma2=500,1000"),
                        parse_grid("phi=0.002,0.1")),
                  duration=3.0)
    table, _ = run_sweep(sweep, tmp_path / "m.parquet")
    cx, cy, worst, stopped, certified = cells(table, "force_amplitude", "phi", "ee_beyond_mm", "paper")
    assert not stopped.any() and certified.all()  # no run stops here, and φ = 0.1 is certifiable too
    rows = table.to_pylist()
    for i, x in enumerate(cx):
        for j, y in enumerate(cy):
            mine = [r["ee_beyond_mm"] for r in rows if r["force_amplitude"] == x and r["phi"] == y]
            assert len(mine) == 4 and worst[j, i] == max(mine)
    assert worst.max() > 1e3 * NUMERICAL  # the paper's controller leaves the box at 20 N
    png = write_map(table, "force_amplitude", "phi", tmp_path / "map.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_example_sweep_from_the_command_line(tmp_path: pathlib.Path) -> None:
    out, maps = tmp_path / "sweep.parquet", tmp_path / "maps"
    code, stdout, stderr = _main(["sweep", "--controller", "paper,certified", "--grid", "force_amplitude=0:20:3",
                                  "--grid", "force_omega=0.05:3:2", "--duration", "2", "--out", str(out),
                                  "--figures", str(maps)])
    assert code == 0, stderr
    table = pq.read_table(out)
    assert table.num_rows == 12
    assert (maps / "map-force_amplitude-force_omega.png").is_file()
    assert "paper" in stdout and "certified" in stdout and "12 rows" in stdout
    rows = table.to_pylist()
    assert [r["scenario"] for r in rows] == list(range(12))
    assert all(r["ee_beyond_mm"] <= 1e3 * NUMERICAL for r in rows if r["controller"] == "certified")


@pytest.mark.parametrize(("argv", "words"), [
    (["--grid", "stiffness=0:1:3"], "'stiffness' is not a field"),
    (["--grid", "kp=0:1"], "START:STOP:COUNT"),
    (["--grid", "kp=1:5:0"], "count 0"),
    (["--grid", "kp=1:x:3"], "stop 'x' is not a number"),
    (["--grid", "phi=0:0.9:4"], "phi"),
    (["--grid", "kp=-5,100"], "kp"),
    (["--grid", "x_d_x=0,5"], "grid x_d_x = 5.0: x_d = (5.0, 0.3): is out of reach"),
    (["--grid", "limit=0.5,1.3"], "grid limit = 1.3: puts the safety box corner"),
    (["--random", "kp=5:1", "--samples", "3"], "LOW < HIGH"),
    (["--random", "kp=1:5"], "--samples"),
    (["--controller", "paper,fancy"], "fancy"),
    (["--force", "gale"], "gale"),
    (["--force", "file:/no/such.csv"], "no such file"),
    (["--grid", "kp=1:5:3", "--grid", "kp=2,3"], "swept twice"),
    (["--grid", "kp=100:900:4000", "--grid", "kd=10:90:4000", "--grid", "gamma1=1:9:4000"], "GiB"),
    (["--figures", "m", "--grid", "kp=100,200"], "two swept fields"),
    (["--grid", "kp=100,200", "--grid", "kd=10,20", "--map", "kp,gamma1"], "'gamma1' is not swept"),
    (["--out", "table.xlsx", "--grid", "kp=100,200"], "must end in"),
    (["--workers", "2", "--threads", "2", "--grid", "kp=100,200"], "threads = 2: sets the in-process"),
    (["--seed", "-1", "--random", "kp=100:200", "--samples", "3"], "seed = -1: must be a whole number >= 0"),
    (["--grid", "kp=1:1000:1000000"], "count 1000000 is more than 10000 values"),
    (["--force", "file:"], "force = 'file:': needs the CSV's path"),
    (["--grid", "velocity_gain=-1,0"], "grid velocity_gain = -1.0: must be >= 0 s"),
    (["--duration", "0.0004"], "duration = 0.0004: rounds to no step at dt = 0.001 s"),
    (["--duration", "0.0004", "--grid", "kp=300,400"], "duration = 0.0004: rounds to no step at dt = 0.001 s"),
    (["--duration", "0.004", "--grid", "dt=0.001,0.01"],
     "grid dt = 0.01: duration = 0.004: rounds to no step at dt = 0.01 s"),
    (["--force", ""], "force = '': is empty: give one or more of paper, off, step-x"),
    (["--force", " , "], "force = '': is empty: give one or more of paper"),
    (["--controller", ","], "controller = '': is empty: give one or more of paper, velocity"),
    (["--random", "kp=1:x", "--samples", "2"], "random = 'kp=1:x': high 'x' is not a number"),
    (["--random", "stiffness=0:1", "--samples", "2"], "random = 'stiffness=0:1': 'stiffness' is not a field"),
    (["--random", "phi=0:0.9", "--samples", "2"], "random phi = 0.9: must lie in [0, 0.5)"),
    (["--random", "kp=1:5", "--random", "kp=2:3", "--samples", "2"], "random = 'kp': is swept twice"),
    (["--duration", "0.004", "--random", "dt=0.001:0.01", "--samples", "2"],
     "random dt = 0.01: duration = 0.004: rounds to no step at dt = 0.01 s"),
    (["--duration", "1e12", "--grid", "kp=300,400"],
     "error: duration = 1000000000000.0: needs 1e+15 steps at dt = 0.001 s"),
    (["--duration", "1e9", "--random", "dt=0.005:0.01", "--samples", "2"],
     "error: random dt = 0.005: needs 2e+11 steps"),
    (["--scheduler", ""], "scheduler = '': is empty: give tcp://HOST:PORT, or leave --scheduler out"),
])
def test_bad_sweeps_are_one_line_errors_with_status_2(tmp_path: pathlib.Path, argv: list[str], words: str) -> None:
    code, _, stderr = _main(["sweep", "--duration", "1", *(["--out", str(tmp_path / "s.parquet")]
                                                                if "--out" not in argv else []), *argv])
    assert code == 2, stderr
    assert stderr.count("\n") == 1 and stderr.startswith("smrac: error: ") and words in stderr, stderr
    assert "Traceback" not in stderr and not list(tmp_path.glob("*.parts"))


def test_a_force_file_whose_path_holds_commas(tmp_path: pathlib.Path) -> None:
    """A comma ends a file: path only where a source name or another file: follows."""
    pushes = tmp_path / "pushes, 1,2"
    pushes.mkdir()
    push = pushes / "x,y.csv"
    push.write_text("t,f_x,f_y\n0,12,-9\n0.2,0,0\n", encoding="ascii")
    out = tmp_path / "s.parquet"
    code, _, stderr = _main(["sweep", "--force", f"file:{push},paper,file:{push}x", "--grid", "kp=300,400",
                             "--duration", "0.3", "--out", str(out)])
    assert code == 2 and stderr == f"smrac: error: force-from = '{push}x': no such file\n", stderr
    code, _, stderr = _main(["sweep", "--force", f"file:{push},paper", "--grid", "kp=300,400", "--duration", "0.3",
                             "--out", str(out)])
    assert code == 0, stderr
    assert pq.read_table(out)["force"].to_pylist() == [f"file:{push}"] * 2 + ["paper"] * 2


def test_a_thread_that_fails_fails_the_batch() -> None:
    """An exception in a worker thread (here its progress report) is raised by run_batch: its scenarios
    must never come back as "ok" rows of zeros."""
    systems = [build(SimConfig(duration=0.2, force_amplitude=a)) for a in (5.0, 10.0, 15.0, 20.0)]

    def broken(n: int) -> None:
        raise OSError("stderr went away")

    with pytest.raises(OSError, match="stderr went away"):
        run_batch(systems, threads=2, progress=broken)


def test_tables_that_share_their_times_keep_their_own_forces() -> None:
    """Two scenarios whose tables share the times array but not the forces: each runs its own force."""
    t = np.array([0.0, 1.0])
    base = build(SimConfig(force="table", force_table=ForceTable(t, np.array([[20.0, 0.0], [0.0, 0.0]])),
                           duration=1.0))
    systems = [dataclasses.replace(base, table=(t, np.array([[sign * 20.0, 0.0], [0.0, 0.0]]))) for sign in (1, -1)]
    batch = run_batch(systems, threads=1)
    for b, system in enumerate(systems):
        alone = run(system, raise_on_failure=False)
        np.testing.assert_array_equal(batch.states[b], alone.state)
    assert not np.array_equal(batch.states[0], batch.states[1])


def test_a_resume_after_the_force_file_changed_is_refused(tmp_path: pathlib.Path) -> None:
    recorded = tmp_path / "push.csv"
    recorded.write_text("t,f_x,f_y\n0,12,-9\n0.7,0,0\n", encoding="ascii")
    sweep = Sweep(base=SimConfig(), forces=(f"file:{recorded}",), grid=(parse_grid("kp=200:400:4"),), duration=0.5,
                  chunk=1)
    out = tmp_path / "s.parquet"
    with pytest.raises(_InterruptedError):
        run_sweep(sweep, out, runner=_failing_after(1, []))
    recorded.write_text("t,f_x,f_y\n0,-12,9\n0.7,0,0\n", encoding="ascii")
    changed = Sweep(base=SimConfig(), forces=(f"file:{recorded}",), grid=(parse_grid("kp=200:400:4"),),
                    duration=0.5, chunk=1)
    with pytest.raises(Exception, match="another sweep"):
        TableWriter(out, changed, resume=True)


def test_figures_that_cannot_be_written_are_refused_before_the_sweep(tmp_path: pathlib.Path) -> None:
    taken = tmp_path / "maps.png"
    taken.write_bytes(b"not a folder")
    code, _, stderr = _main(["sweep", "--grid", "kp=100,200", "--grid", "kd=10,20", "--duration", "0.5",
                             "--out", str(tmp_path / "s.parquet"), "--figures", str(taken)])
    assert code == 2 and stderr.startswith("smrac: error: figures = ") and stderr.count("\n") == 1, stderr
    assert not (tmp_path / "s.parquet").exists() and not list(tmp_path.glob("*.parts"))
