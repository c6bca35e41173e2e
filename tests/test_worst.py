"""``smrac worst``: the search space, the search, its replay and its command line.

Oracles: |F| <= F_max checked in floating point exactly as the step checks it, over
seeded random decision vectors (and the naive ``a (cos θ, sin θ)`` shown to break it);
a table worked out by hand; the constant pushes at F_max run one by one through
:func:`smrac.sim.run` with the step's own constant source (not the search's tables);
``smrac run --force-from`` of the CSV that ``--out`` wrote, in a separate parse of a
separate file; and, for ``certified``, the same search with the inner-loop margin
removed, which does push the end-effector out, by less than the margin.
"""

from __future__ import annotations

import json
import math
import pathlib
import shlex

import numpy as np
import pytest

from smrac import cli
from smrac.config import SimConfig
from smrac.csv_log import read_force_csv
from smrac.forces import ForceTable
from smrac.sim import run
from smrac.system import build
from smrac.worst import (
    COMPASS,
    Budget,
    PiecewiseConstant,
    base_system,
    excursion,
    replay,
    search,
    within,
)

F_MAX = 20.0
#: [mm] the replay runs the same compiled step on the same table (the CSV holds 17 digits): it agrees
#: bit for bit, and this is the brief's bound on it.
REPLAY_MM = 1e-9
#: [mm] the seeded push along 45° is F_max (cos, sin) of an angle rounded to float, the constant one
#: F_max (1/√2, 1/√2) rounded: forces apart by ~1e-15 N, which move a 10 s run by far less than this.
ANGLE_MM = 1e-6
#: [mm] the figure at which smrac.metrics stops calling an excursion numerical.
NUMERICAL_MM = 0.1


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


# --- the search space ---------------------------------------------------------------


def test_every_force_of_the_space_is_within_f_max_as_the_step_measures_it() -> None:
    rng = np.random.default_rng(11)
    space = PiecewiseConstant(segments=6, horizon=7.5, f_max=F_MAX)
    low, high = np.array(space.bounds).T
    naive_over = 0
    for trial in range(2000):
        z = rng.uniform(low, high)
        if trial % 4 == 0:
            z[2 * space.segments:] = F_MAX  # every segment at the bound, where the ulps matter
        if trial % 7 == 0:
            z[rng.integers(space.segments)] = 0.0  # a zero-length segment
        t, f = space.table(z)
        assert not np.any(np.isnan(f)) and not np.any(np.isnan(t))
        assert np.all(np.hypot(f[:, 0], f[:, 1]) <= F_MAX)  # libm's hypot: the compiled step's saturation
        assert all(math.hypot(fx, fy) <= F_MAX for fx, fy in f)  # Python's: SimConfig's check
        assert t[0] == 0.0 and t[-1] == space.horizon and np.all(np.diff(t) > 0.0)
        assert np.array_equal(f[-1], [0.0, 0.0])
        ForceTable(t, f)  # a valid --force-from table
        theta, a = z[space.segments:2 * space.segments], z[2 * space.segments:]
        naive_over += int(np.sum(np.hypot(a * np.cos(theta), a * np.sin(theta)) > F_MAX))
    assert naive_over > 0  # without within() the bound would fail: the property is not vacuous


def test_within_brings_forces_inside_and_leaves_the_rest() -> None:
    f = np.array([[20.0 * math.cos(0.3), 20.0 * math.sin(0.3)], [3.0, 4.0], [0.0, 0.0]])
    out = within(f, 5.0)
    assert np.array_equal(out[1:], f[1:])  # |(3, 4)| = 5 exactly, and zero, are kept
    assert math.hypot(*out[0]) <= 5.0 and np.hypot(*out[0]) <= 5.0
    np.testing.assert_allclose(out[0], [5.0 * math.cos(0.3), 5.0 * math.sin(0.3)], rtol=1e-15)  # same direction
    f_at_bound = np.array([[20.0 * math.cos(th), 20.0 * math.sin(th)] for th in np.linspace(-3, 3, 601)])
    fixed = within(f_at_bound, 20.0)
    assert all(math.hypot(*row) <= 20.0 for row in fixed) and np.all(np.hypot(fixed[:, 0], fixed[:, 1]) <= 20.0)
    np.testing.assert_allclose(fixed, f_at_bound, rtol=0.0, atol=1e-13)  # moved by ulps only


def test_a_decision_vector_worked_out_by_hand() -> None:
    space = PiecewiseConstant(segments=3, horizon=8.0, f_max=F_MAX)
    t, f = space.table(np.array([1.0, 1.0, 2.0, 0.0, math.pi / 2, math.pi, 20.0, 10.0, 0.0]))
    np.testing.assert_array_equal(t, [0.0, 2.0, 4.0, 8.0])
    np.testing.assert_allclose(f, [[20.0, 0.0], [0.0, 10.0], [0.0, 0.0], [0.0, 0.0]], rtol=0.0, atol=1e-14)
    t, f = space.table(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 6.0, 7.0]))  # no weights: equal thirds
    np.testing.assert_allclose(t, [0.0, 8.0 / 3.0, 16.0 / 3.0, 8.0], rtol=0.0, atol=1e-15)
    t, f = space.table(np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 5.0, 6.0, 7.0]))  # the empty segment is dropped
    np.testing.assert_array_equal(t, [0.0, 4.0, 8.0])
    np.testing.assert_array_equal(f, [[5.0, 0.0], [7.0, 0.0], [0.0, 0.0]])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"segments": 0, "horizon": 1.0, "f_max": 20.0}, "segments = 0: must be a whole number >= 1"),
    ({"segments": 2.5, "horizon": 1.0, "f_max": 20.0}, "segments = 2.5: must be a whole number >= 1"),
    ({"segments": 100_000_000, "horizon": 1.0, "f_max": 20.0},
     "segments = 100000000: must be at most 1000 (3 decision variables each, for differential evolution to search)"),
    ({"segments": 4, "horizon": 0.0, "f_max": 20.0}, "duration = 0.0: must be > 0 s"),
    ({"segments": 4, "horizon": 1.0, "f_max": -1.0}, "f_max = -1.0: must be > 0 N"),
])
def test_a_bad_space_names_the_field(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=r"^" + message.replace("(", r"\(").replace(")", r"\)") + "$"):
        PiecewiseConstant(**kwargs)  # type: ignore[arg-type]


def test_the_population_is_capped_as_the_segments_are() -> None:
    assert Budget(popsize=10_000).popsize == 10_000
    with pytest.raises(ValueError, match=r"^popsize = 100000000: must be at most 10000 \(candidates per generation"):
        Budget(popsize=100_000_000)
    with pytest.raises(ValueError, match=r"^popsize = 10001: must be at most 10000 "):
        Budget(popsize=10_001)


# --- the search -------------------------------------------------------------------------


def _constant_push(angle: float, duration: float, controller: str = "paper") -> tuple[float, str]:
    """ee_beyond_mm and status of a constant push at F_max along ``angle``, through the step's own constant
    source and smrac.sim.run (not the batch, not a table)."""
    force = (F_MAX * math.cos(angle), F_MAX * math.sin(angle))
    config = SimConfig(controller=controller, force="constant", constant_force=force, duration=duration)
    result = run(build(config), raise_on_failure=False)
    return result.summary.ee_violation * 1e3, result.summary.status


def test_the_seeded_pushes_are_the_constant_pushes() -> None:
    """With no generation after the first, the search reports the eight pushes' figures: each must be what
    a constant push through smrac.sim.run gives (a run that stops scores 0)."""
    duration = 4.0
    result = search(base_system(SimConfig(), duration), PiecewiseConstant(3, duration, F_MAX),
                    Budget(popsize=16, maxiter=0))
    assert result.seeded == 8 and len(result.compass_mm) == 8
    assert result.evaluations == 16 and result.generations == 1
    for angle, seeded in zip(COMPASS, result.compass_mm, strict=True):
        expected, status = _constant_push(angle, duration)
        assert seeded == pytest.approx(expected if status == "ok" else 0.0, abs=ANGLE_MM)
    assert max(result.compass_mm) > 70.0  # the README's 76 mm: the pushes really left the box


def test_paper_search_finds_at_least_the_best_constant_push() -> None:
    """Unseeded (no compass pushes in the population), a small search must still find a force at least as
    bad as the worst constant push at F_max, measured independently with smrac.sim.run."""
    duration = 5.0
    constant = [_constant_push(angle, duration) for angle in COMPASS]
    best_constant = max(mm for mm, status in constant if status == "ok")
    assert best_constant > 70.0  # the README's 76 mm under a constant 20 N
    system = base_system(SimConfig(controller="paper"), duration)
    result = search(system, PiecewiseConstant(4, duration, F_MAX), Budget(popsize=24, maxiter=12), seed=3,
                    compass=False)
    assert result.seeded == 0 and result.compass_mm == ()
    assert result.status.ok
    assert result.violation_mm >= best_constant
    assert list(result.best_per_generation) == sorted(result.best_per_generation)  # best so far never drops
    assert result.best_per_generation[-1] == result.violation_mm
    assert result.evaluations == 24 * 13
    replayed = replay(system, result.force)
    assert replayed.summary.ee_violation * 1e3 == pytest.approx(result.violation_mm, abs=REPLAY_MM)
    where = excursion(replayed)
    assert where.beyond_mm == pytest.approx(result.violation_mm, abs=REPLAY_MM)
    assert replayed.log.shape[0] == system.n_steps  # the replay ran to the horizon
    row = int(np.flatnonzero(replayed.column("t") == where.time)[0])
    offset = replayed.column(f"ee_{where.axis}")[row] - SimConfig().x_d["xy".index(where.axis)]
    assert math.copysign(1.0, offset) == where.sign
    assert 1e3 * (abs(offset) - SimConfig().limit) == pytest.approx(where.beyond_mm, abs=REPLAY_MM)


def test_the_search_is_reproducible_and_the_threads_only_share_the_work() -> None:
    duration = 2.0
    system = base_system(SimConfig(controller="velocity"), duration)
    space = PiecewiseConstant(3, duration, F_MAX)
    one = search(system, space, Budget(popsize=16, maxiter=3), seed=5, threads=1)
    two = search(system, space, Budget(popsize=16, maxiter=3), seed=5, threads=2)
    other = search(system, space, Budget(popsize=16, maxiter=3), seed=6, threads=2)
    assert one.violation_mm > 0.0
    assert one.violation_mm == two.violation_mm and np.array_equal(one.z, two.z)
    assert one.best_per_generation == two.best_per_generation
    assert not np.array_equal(one.z, other.z)


@pytest.mark.slow
def test_certified_hard_search_finds_nothing_beyond_the_box() -> None:
    """A budget twice the default (100 × 61 runs of 10 s, 16 segments: 48 free parameters)."""
    duration = 10.0
    system = base_system(SimConfig(controller="certified"), duration)
    result = search(system, PiecewiseConstant(16, duration, F_MAX), Budget(popsize=100, maxiter=60), seed=1)
    assert result.evaluations == 6100 > Budget().evaluations
    assert result.stopped == {}  # the moved wall keeps every run off the singular point
    assert result.violation_mm <= NUMERICAL_MM
    assert result.figures["xr_beyond_mm"] == 0.0


def test_the_search_reaches_the_certified_wall_but_not_beyond_the_box() -> None:
    """The certified figure is 0 and the search is not blind to it: its closest run takes the end-effector to
    within a millimetre of the wall, which sits the derived tracking margin inside L (docs/safety.md, section
    8), and x_r never passes the walls (B6)."""
    duration = 4.0
    system = base_system(SimConfig(controller="certified"), duration)
    assert system.plan is not None and system.plan.tracking is not None
    wall_mm = 1e3 * max(hi for _, hi in system.plan.filter_walls or ())
    result = search(system, PiecewiseConstant(8, duration, F_MAX), Budget(popsize=40, maxiter=15), seed=2)
    assert result.figures["xr_beyond_mm"] == 0.0
    assert result.violation_mm == 0.0
    assert wall_mm - 1.0 < result.figures["ee_max_mm"] <= 1e3 * SimConfig().limit


def test_search_refuses_a_system_without_a_force_table() -> None:
    with pytest.raises(ValueError, match="force table"):
        search(build(SimConfig(duration=1.0)), PiecewiseConstant(2, 1.0, F_MAX))
    system = base_system(SimConfig(), 2.0)
    with pytest.raises(ValueError, match="horizon and F_max"):
        search(system, PiecewiseConstant(2, 1.0, F_MAX))


# --- the command line ---------------------------------------------------------------------

_SMALL = ["--segments", "4", "--duration", "3", "--popsize", "16", "--maxiter", "3"]


@pytest.mark.parametrize(("controller", "flags"), [("paper", []), ("velocity", ["--dt", "0.002", "--f-max", "15"])])
def test_the_csv_replays_to_the_same_violation(controller: str, flags: list[str], tmp_path: pathlib.Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "worst.csv"
    assert _main(["worst", "--controller", controller, *_SMALL, "--out", str(csv), "--json", *flags]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["controller"] == controller and found["violation_mm"] > 0.0
    assert found["evaluations"] == 16 * 4
    table = read_force_csv(csv)
    assert table.end == 3.0
    assert np.all(np.hypot(table.f[:, 0], table.f[:, 1]) <= found["space"]["f_max"])
    assert _main(["run", "--force-from", str(csv), "--controller", controller, "--json", *flags]) == 0
    replayed = json.loads(capsys.readouterr().out)
    assert replayed["status"] == "ok"
    assert abs(replayed["ee_violation"] * 1e3 - found["violation_mm"]) <= REPLAY_MM


def test_the_printed_replay_command_replays_it(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "w.csv"
    assert _main(["worst", *_SMALL, "--out", str(csv), "--f-max", "18", "--phi", "0.01"]) == 0
    text = capsys.readouterr().out
    worst_mm = float(text.split("end-effector beyond the safety box: ")[1].split(" mm")[0])
    command = next(line for line in text.splitlines() if line.startswith("  replay: ")).split(": ", 1)[1]
    argv = shlex.split(command)
    assert argv[:2] == ["smrac", "run"] and "--f-max" in argv and "--phi" in argv
    assert _main([*argv[1:], "--json"]) == 0
    replayed = json.loads(capsys.readouterr().out)
    assert round(replayed["ee_violation"] * 1e3, 2) == worst_mm  # the text shows two decimals


def test_figures_are_written(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["worst", *_SMALL, "--controller", "velocity", "--figures", str(tmp_path / "figs")]) == 0
    png = tmp_path / "figs" / "worst-velocity.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in capsys.readouterr().out


BAD_WORST = [
    (["--segments", "0"], "smrac: error: segments = 0: must be a whole number >= 1"),
    (["--duration", "0"], "smrac: error: duration = 0.0: must be > 0 s"),
    (["--duration", "0.0004"], "smrac: error: duration = 0.0004: rounds to no step at dt = 0.001 s (it is at most "
                               "half a step; 0 asks for none)"),
    (["--velocity-gain", "-1"], "smrac: error: velocity_gain = -1.0: must be >= 0 s (c of the switching surface "
                                "|Δ_m1 + c Δ_m2| = (1−φ)L)"),
    (["--popsize", "4", "--no-compass"], "smrac: error: popsize = 4: must be a whole number >= 5"),
    (["--popsize", "100000000", "--out", "/nonexistent/w.csv"],  # the cap comes first: no search, no memory
     "smrac: error: popsize = 100000000: must be at most 10000 (candidates per generation, each one run in every "
     "generation's batch)"),
    (["--popsize", "10"], "smrac: error: popsize = 10: must be >= 16 with the 8 compass pushes seeded "
                          "(they fill at most half the first generation)"),
    (["--maxiter", "-1"], "smrac: error: maxiter = -1: must be a whole number >= 0"),
    (["--seed", "-1"], "smrac: error: seed = -1: must be a whole number >= 0"),
    (["--threads", "0"], "smrac: error: threads = 0: must be a whole number >= 1"),
    (["--out", "/nonexistent/w.csv"], "smrac: error: out = '/nonexistent/w.csv': its folder '/nonexistent' "
                                      "does not exist"),
    (["--controller", "certified", "--velocity-gain", "0.1"],
     "smrac: error: controller = 'certified': derives its partition from F_max; drop --velocity-gain and any "
     "custom partition"),
    (["--segments", "two"], "smrac worst: error: argument --segments: invalid int value: 'two'"),
    (["--controller", "nope"], "smrac worst: error: argument --controller: invalid choice: 'nope' (choose from "),
]


@pytest.mark.parametrize(("flags", "message"), BAD_WORST)
def test_bad_input_is_one_line_and_exit_2(flags: list[str], message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["worst", *flags]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith(message)
    if not message.endswith("(choose from "):
        assert captured.err == message + "\n"


@pytest.mark.parametrize("failure", [KeyboardInterrupt, RuntimeError])
def test_an_existing_out_survives_a_search_that_does_not_finish(
        failure: type[BaseException], tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The start-up probe writes beside ``--out``, not into it (issue 25, item 8): an interrupted or crashed
    search leaves the earlier file whole, and no probe or temporary file beside it."""
    import smrac.worst

    csv = tmp_path / "worst.csv"
    earlier = b"t,f_x,f_y\n0,1,2\n3,4,5\n"
    csv.write_bytes(earlier)

    def stops(*args: object, **kwargs: object) -> None:
        raise failure("stopped mid-search")

    monkeypatch.setattr(smrac.worst, "search", stops)
    try:
        status = cli.main(["worst", *_SMALL, "--out", str(csv)])  # an interrupt is one line and a status
    except RuntimeError as exc:  # a crash propagates
        assert str(exc) == "stopped mid-search"
    else:
        assert failure is KeyboardInterrupt and status == 130
    assert csv.read_bytes() == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == ["worst.csv"]


def test_writing_the_force_csv_replaces_the_file_whole(tmp_path: pathlib.Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that fails half-way leaves the earlier file as it was (written beside it, then renamed)."""
    from smrac import csv_log

    csv = tmp_path / "worst.csv"
    csv.write_text("earlier\n")
    table = ForceTable(np.array([0.0, 1.0]), np.array([[1.0, 2.0], [0.0, 0.0]]))

    def fails(fh: object, *args: object, **kwargs: object) -> None:
        fh.write("t,f_x")  # type: ignore[attr-defined]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv_log.np, "savetxt", fails)
    with pytest.raises(OSError, match="No space left"):
        csv_log.write_force_csv(str(csv), table)
    assert csv.read_text() == "earlier\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["worst.csv"]
    monkeypatch.undo()
    csv_log.write_force_csv(str(csv), table)
    assert read_force_csv(csv).f.tolist() == table.f.tolist()
