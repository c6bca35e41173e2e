"""Hostile input to the command line: one line naming the field and value, status 2, no traceback, nothing lost.

Each test here failed before its fix: infinite step counts (``round(inf)``),
outputs that cannot be written, numpy's warnings on odd replay files, gaps
the partition check's grid missed, and infinite or far-away replayed hands.
"""

from __future__ import annotations

import itertools
import json
import math
import pathlib
import resource
import signal
import socket
import subprocess
import sys
import warnings
from collections.abc import Iterator

import numpy as np
import pytest

from smrac import cli
from smrac.config import SimConfig
from smrac.csv_log import read_hand_csv, write_csv
from smrac.errors import ConfigError, SmracError
from smrac.hand import HandWorkspace, clamp_hands
from smrac.layout import COL, CSV_COLUMNS
from smrac.realtime import MAX_LIVE_DURATION, RealtimeLoop, check_live_run
from smrac.recorder import CsvRecorder
from smrac.reference import Cell, Partition
from smrac.sim import run
from smrac.status import RunStatus
from smrac.system import build, offline_steps

REPO = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    """A warning would be a second line on stderr: here it fails the test instead."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str], prog: str = "smrac") -> str:
    """Run ``argv`` in-process; assert status 2 and exactly one ``PROG: error:`` line on stderr; return it."""
    assert _main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{prog}: error: "), err
    assert "Traceback" not in err
    return err.strip()


def _csv(path: pathlib.Path, rows: list[str], header: str = "t,hand_x,hand_y") -> str:
    path.write_text("\n".join([header, *rows]) + "\n", encoding="ascii")
    return str(path)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _limited(max_bytes: int) -> None:
    """preexec_fn: files may grow to ``max_bytes`` (then writes fail with EFBIG, as on a full disk)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, resource.RLIM_INFINITY))


# --- 6. step counts that overflow --------------------------------------------------------------


@pytest.mark.parametrize("argv", [
    ["run", "--duration", "1e308"],
    ["run", "--duration", "1", "--dt", "1e-320"],
    ["run", "--duration", "1.7976931348623157e308", "--dt", "5e-324"],
])
def test_infinite_offline_step_counts_are_one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_line(capsys, argv)
    assert "Traceback" not in line and capsys.readouterr().out == ""


def test_duration_1e308_names_the_duration(capsys: pytest.CaptureFixture[str]) -> None:
    assert _one_line(capsys, ["run", "--duration", "1e308"]) == (
        "smrac: error: duration = 1e+308: needs inf steps at dt = 0.001 s; an offline run holds at most "
        "5e+06 (shorten it or raise dt)")


def test_a_tiny_dt_in_a_config_file_is_one_line(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("dt = 1e-320\n", encoding="utf-8")
    _one_line(capsys, ["run", "--config", str(cfg)])


def test_a_replay_lasting_1e308_s_names_the_file(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    far = _csv(tmp_path / "far.csv", ["0,0.1,0.3", "1e308,0.1,0.3"])
    line = _one_line(capsys, ["run", "--scenario", "replay", "--hand-from", far])
    assert line.startswith(f"smrac: error: hand-from = '{far}': needs inf steps")


def test_offline_steps_checks_before_rounding() -> None:
    assert offline_steps(60.0, 1e-3) == 60_000
    for duration, dt in ((1e308, 1e-3), (60.0, 1e-320), (math.nan, 1e-3)):
        with pytest.raises(ConfigError, match=r"^duration = .*: needs .* steps at dt = "):
            offline_steps(duration, dt)


@pytest.mark.parametrize("argv", [
    ["dashboard", "--headless", "--fast", "--duration", "1e308"],
    ["dashboard", "--headless", "--fast", "--duration", "1", "--dt", "1e-320"],
    ["dashboard", "--headless", "--fast", "--duration", "0.01", "--dt", "5e-324"],
])
def test_infinite_live_step_counts_are_one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    _one_line(capsys, argv, prog="smrac dashboard")


def test_the_served_dashboard_checks_its_duration_before_serving(capsys: pytest.CaptureFixture[str]) -> None:
    """It used to start the server and then crash in threading.Event.wait (timeout too large)."""
    line = _one_line(capsys, ["dashboard", "--duration", "1e308", "--port", str(_free_port())],
                     prog="smrac dashboard")
    assert line == "smrac dashboard: error: duration = 1e+308: is longer than a live run may be (1e+09 s)"
    assert capsys.readouterr().out == ""  # no server was started


def test_check_live_run_bounds() -> None:
    check_live_run(1e-3, None)
    check_live_run(1e-3, MAX_LIVE_DURATION)
    for dt, duration in ((1e-3, math.inf), (1e-3, MAX_LIVE_DURATION * 2), (1e-3, -1.0), (1e-320, 1.0)):
        with pytest.raises(ConfigError):
            check_live_run(dt, duration)
    with pytest.raises(ConfigError, match=r"^dt = 5e-05: is below the live loop's smallest step, 0.0001 s"):
        RealtimeLoop(SimConfig(dt=5e-5))  # an offline run may use it; its 30 s history would be 600 000 rows


# --- 7. outputs that cannot be written -----------------------------------------------------------


@pytest.mark.parametrize(("argv", "message"), [
    (["--out", "/dev/full"], "out = '/dev/full': cannot be written (No space left on device)"),
    (["--out", "/proc/x.csv"], "out = '/proc/x.csv': cannot be written ("),
    (["--figures", "/proc/x"], "figures = '/proc/x': cannot be created ("),
])
def test_unwritable_outputs_fail_before_the_run(argv: list[str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_line(capsys, ["run", "--duration", "1", *argv])
    assert line.startswith(f"smrac: error: {message}")
    assert capsys.readouterr().out == ""  # refused before the run, not after it


_SWEEP = ["sweep", "--grid", "kp=300,400", "--duration", "0.2"]
_WORST = ["worst", "--segments", "2", "--duration", "0.2", "--popsize", "16", "--maxiter", "0"]


@pytest.mark.parametrize(("argv", "message"), [
    ([*_SWEEP, "--out", "/proc/x.parquet"], "out = '/proc/x.parquet': cannot be written ("),
    ([*_SWEEP, "--out", "/proc/x.csv"], "out = '/proc/x.csv': cannot be written ("),
    ([*_WORST, "--out", "/proc/x.csv"], "out = '/proc/x.csv': cannot be written ("),
    ([*_WORST, "--out", "/dev/full"], "out = '/dev/full': cannot be written (No space left on device)"),
], ids=["sweep-parquet", "sweep-csv", "worst-proc", "worst-dev-full"])
def test_unwritable_sweep_and_worst_outputs_fail_before_the_run(argv: list[str], message: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    line = _one_line(capsys, argv)
    assert line.startswith(f"smrac: error: {message}") and line.endswith(")")
    assert capsys.readouterr().out == ""  # refused before the sweep or the search, not after it


@pytest.mark.parametrize("command", ["sweep", "worst"])
def test_a_full_disk_fails_sweep_and_worst_before_they_run(command: str, tmp_path: pathlib.Path) -> None:
    out = tmp_path / ("s.parquet" if command == "sweep" else "w.csv")
    argv = [*(_SWEEP if command == "sweep" else _WORST), "--out", str(out)]
    proc = subprocess.run([sys.executable, "-m", "smrac", *argv], capture_output=True, text=True, cwd=REPO,
                          timeout=300, preexec_fn=lambda: _limited(64))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == f"smrac: error: out = '{out}': cannot be written (File too large)\n"
    assert proc.stdout == "" and list(tmp_path.iterdir()) == []  # no probe, no parts left behind


def test_a_sweep_probe_keeps_the_table_already_there(tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    out.write_text("precious\n", encoding="ascii")
    assert _main([*_SWEEP, "--grid", "kd=30,40", "--out", str(out), "--figures", "/proc/x"]) == 2
    assert out.read_text(encoding="ascii") == "precious\n" and list(tmp_path.iterdir()) == [out]
    assert capsys.readouterr().err.startswith("smrac: error: figures = '/proc/x': cannot be created (")


@pytest.mark.parametrize("record", ["/dev/full", "/proc/x.csv"])
@pytest.mark.parametrize("headless", [True, False], ids=["headless", "served"])
def test_an_unwritable_recording_fails_before_the_loop(record: str, headless: bool,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    mode = ["--headless", "--fast", "--duration", "0.1"] if headless else ["--port", str(_free_port())]
    line = _one_line(capsys, ["dashboard", *mode, "--record", record], prog="smrac dashboard")
    assert line.startswith(f"smrac dashboard: error: --record = '{record}': cannot be written (")


def test_an_existing_out_file_survives_a_bad_config(tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "keep.csv"
    out.write_text("precious\n", encoding="ascii")
    _one_line(capsys, ["run", "--duration", "1", "--phi", "0.9", "--out", str(out)])
    assert out.read_text(encoding="ascii") == "precious\n"  # probed only once the input is good


def _whole_rows(path: pathlib.Path) -> np.ndarray:
    """The file is a header and complete rows (it replays): its rows."""
    text = path.read_text(encoding="ascii")
    assert text.endswith("\n") and text.splitlines()[0] == ",".join(CSV_COLUMNS)
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.slow
def test_a_disk_that_fills_while_writing_out_keeps_whole_rows(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "run.csv"
    proc = subprocess.run([sys.executable, "-m", "smrac", "run", "--duration", "5", "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO, timeout=120,
                          preexec_fn=lambda: _limited(400_000))
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr == (f"smrac: error: out = '{out}': writing failed (File too large); "
                           "the rows written before it are kept\n")
    assert "status: ok" in proc.stdout  # the run's summary is not lost
    rows = _whole_rows(out)
    assert 100 < rows.shape[0] < 5000
    np.testing.assert_allclose(rows[:, COL["t"]], np.arange(rows.shape[0]) * 1e-3, atol=1e-12)


def test_a_disk_that_fills_while_recording_stops_the_loop_with_one_line(tmp_path: pathlib.Path) -> None:
    record = tmp_path / "live.csv"
    proc = subprocess.run([sys.executable, "-m", "smrac", "dashboard", "--headless", "--fast", "--duration", "20",
                           "--record", str(record)], capture_output=True, text=True, cwd=REPO, timeout=120,
                          preexec_fn=lambda: _limited(400_000))
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"smrac dashboard: headless run stopped early: record = '{record}': "
                                  "writing failed (File too large); the rows written before it are kept at t = ")
    assert _whole_rows(record).shape[0] > 100


_LOOP_SCRIPT = """
import resource, sys, time
from smrac.config import SimConfig
from smrac.realtime import RealtimeLoop
path = sys.argv[1]
lp = RealtimeLoop(SimConfig(), scenario="paper", realtime=False, record=path)
lp.start()
deadline = time.time() + 60
while lp.snapshot().error is None and time.time() < deadline:
    time.sleep(0.01)
print(lp.snapshot().error)
print(lp._thread is not None and lp._thread.is_alive())
resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
lp.reset()  # room again: the recording goes on in the next file
deadline = time.time() + 60
while len(lp.recordings) < 2 and time.time() < deadline:
    time.sleep(0.01)
time.sleep(0.3)
lp.stop()
print(lp.snapshot().error)
print(*lp.recordings)
"""


def test_the_live_loop_pauses_on_a_full_disk_and_a_reset_records_again(tmp_path: pathlib.Path) -> None:
    record = tmp_path / "rec.csv"
    proc = subprocess.run([sys.executable, "-c", _LOOP_SCRIPT, str(record)], capture_output=True, text=True,
                          cwd=REPO, timeout=180, preexec_fn=lambda: _limited(300_000))
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    error, alive, after, files = proc.stdout.splitlines()
    assert error.startswith(f"record = '{record}': writing failed (File too large)")
    status = RunStatus.parse(error)  # the live status's text reads back: what stopped the run, and when
    assert status.kind == "stopped" and status.detail.endswith("the rows written before it are kept")
    assert status.time is not None and status.time > 0.0
    assert alive == "True"  # the thread lived on, paused
    assert after == "None"
    assert files.split() == [str(record), str(tmp_path / "rec-2.csv")]
    assert _whole_rows(record).shape[0] > 100 and _whole_rows(tmp_path / "rec-2.csv").shape[0] > 0


def test_the_recorder_refuses_an_unwritable_file_at_open() -> None:
    rec = CsvRecorder("/dev/full")
    with pytest.raises(ConfigError, match=r"^record = '/dev/full': cannot be written \(No space left on device\)$"):
        rec.open()
    assert not rec.is_open
    rec.close()  # nothing to do, and no error


def test_a_recorder_whose_flush_fails_raises_one_smrac_error(tmp_path: pathlib.Path) -> None:
    class Full:  # the file object of a disk that just filled up, after 1½ rows reached it
        name = str(tmp_path / "full.csv")

        def write(self, text: str) -> int:
            raise OSError(28, "No space left on device")

        def flush(self) -> None:
            raise OSError(28, "No space left on device")

        def close(self) -> None:
            pass

    rec = CsvRecorder(tmp_path / "full.csv")
    rec.open()
    pathlib.Path(Full.name).write_text(",".join(CSV_COLUMNS) + "\n1,2\n3,", encoding="ascii")
    rec._file.close()  # type: ignore[union-attr]
    rec._file = Full()  # type: ignore[assignment]
    with pytest.raises(SmracError, match=r"writing failed \(No space left on device\); the rows written"):
        rec.write(np.zeros((3, len(CSV_COLUMNS))))
    assert not rec.is_open
    assert pathlib.Path(Full.name).read_text(encoding="ascii").endswith("\n1,2\n")  # the partial row is cut
    rec.write(np.zeros((3, len(CSV_COLUMNS))))  # after the failure: nothing, quietly
    rec.close()


# --- 8. nothing but the one line on stderr --------------------------------------------------------


@pytest.mark.parametrize(("body", "reason"), [
    ([], "has no rows"),
    (["", "# a comment", "   "], "has no rows"),
])
def test_a_replay_file_without_rows_gives_only_the_one_line(body: list[str], reason: str, tmp_path: pathlib.Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / "empty.csv", body)
    assert _one_line(capsys, ["run", "--scenario", "replay", "--hand-from", path]) == (
        f"smrac: error: hand-from = '{path}': {reason}")


def test_a_20_mb_header_gives_only_the_one_line(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "big.csv"
    path.write_text("t,hand_x,hand_y," + "x" * 20_000_000 + "\n", encoding="ascii")
    line = _one_line(capsys, ["run", "--scenario", "replay", "--hand-from", str(path)])
    assert line.startswith(f"smrac: error: hand-from = '{path}': is not a smrac CSV")


def test_a_header_only_replay_in_a_real_process_prints_one_line(tmp_path: pathlib.Path) -> None:
    path = _csv(tmp_path / "header.csv", [])
    proc = subprocess.run([sys.executable, "-m", "smrac", "run", "--scenario", "replay", "--hand-from", path],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == f"smrac: error: hand-from = '{path}': has no rows\n"


# --- 9. the partition is checked exactly -----------------------------------------------------------


def _cell(rows: tuple[tuple[float, float, float], ...], strict: tuple[bool, ...], model: int) -> Cell:
    return Cell(rows=rows, strict=strict, model=model)


def _check(*cells: Cell, n_models: int = 2) -> None:
    Partition(cells=cells).check(n_models, scale=1.0)


GAPS = {
    # Δ_m1 ≤ 0.01 and Δ_m1 > 0.02: the strip between lies between the grid's lines (0.1 apart)
    "strip": (_cell(((1.0, 0.0, -0.01),), (False,), 0), _cell(((-1.0, 0.0, 0.02),), (True,), 1)),
    # nothing beyond |Δ_m1| > 5, outside the grid's ±4
    "far": (_cell(((1.0, 0.0, -5.0), (-1.0, 0.0, -5.0)), (False, False), 0),),
    # four quadrants around (0.013, 0.017), all strict: the two lines through it belong to no cell
    "cross": tuple(_cell(((sx, 0.0, -sx * 0.013), (0.0, sy, -sy * 0.017)), (True, True), 0)
                   for sx in (1.0, -1.0) for sy in (1.0, -1.0)),
}


@pytest.mark.parametrize("name", list(GAPS))
def test_a_gap_the_grid_missed_is_found(name: str) -> None:
    with pytest.raises(ConfigError, match=r"^partition = 'Δ_m = \(.*\)': lies in no cell: the cells must cover"):
        _check(*GAPS[name])


def test_a_gap_of_one_point_is_found() -> None:
    """Closed half-planes x ≤ a, x ≥ a' (a' > a by one ulp): only an exact check sees the strip."""
    a = 0.013
    b = float(np.nextafter(a, 1.0))
    with pytest.raises(ConfigError, match="lies in no cell"):
        _check(_cell(((1.0, 0.0, -a),), (False,), 0), _cell(((-1.0, 0.0, b),), (False,), 1))


def test_a_thin_overlap_is_found() -> None:
    """Δ_m1 ≤ 1e-12 and Δ_m1 > 0 share a strip 1e-12 wide (the LP's slack of 1e-9 called it touching)."""
    with pytest.raises(ConfigError, match=r"^partition = 'cells 0 and 1': overlap, e\.g\. at Δ_m = "):
        _check(_cell(((1.0, 0.0, -1e-12),), (False,), 0), _cell(((-1.0, 0.0, 0.0),), (True,), 1))


def test_a_gap_in_a_run_is_refused_before_it_starts() -> None:
    """This partition used to be accepted, and the run stopped at t = 0.057 s in no region."""
    with pytest.raises(ConfigError, match="lies in no cell"):
        build(SimConfig(partition=Partition(cells=GAPS["strip"])))


def _arrangement_partition(rng: np.random.Generator, k: int) -> tuple[list[tuple[float, float, float]], list[Cell]]:
    """A true partition: one cell per sign pattern of k random lines, each line owned by one side."""
    lines = [tuple(float(v) for v in rng.uniform(-1, 1, 3)) for _ in range(k)]
    owner = rng.integers(0, 2, k)  # 0: the negative side holds the line, 1: the positive side
    cells = []
    for signs in itertools.product((-1.0, 1.0), repeat=k):
        rows = tuple((s * h1, s * h2, s * h0) for s, (h1, h2, h0) in zip(signs, lines, strict=True))
        strict = tuple(bool((s < 0) == bool(o)) for s, o in zip(signs, owner, strict=True))
        cells.append(_cell(rows, strict, int(rng.integers(0, 2))))
    return lines, cells  # type: ignore[return-value]


@pytest.mark.parametrize("seed", range(40))
def test_random_true_partitions_pass_and_one_flipped_flag_fails(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lines, cells = _arrangement_partition(rng, int(rng.integers(1, 4)))
    _check(*cells)
    # Flip one row's strictness in the cell on one side of a point of that line: the line's piece
    # there now belongs to both sides, or to neither.
    i = int(rng.integers(0, len(lines)))
    h1, h2, h0 = lines[i]
    t = float(rng.uniform(-3, 3))
    on_line = np.array([-h0 * h1, -h0 * h2]) / (h1 * h1 + h2 * h2) + t * np.array([-h2, h1])
    others = [-np.sign(a * on_line[0] + b * on_line[1] + c) for a, b, c in lines]  # cell s: s·h·p ≤ 0
    others[i] = -1.0 if rng.integers(0, 2) else 1.0
    k = list(itertools.product((-1.0, 1.0), repeat=len(lines))).index(tuple(others))
    flipped = list(cells[k].strict)
    flipped[i] = not flipped[i]
    cells[k] = _cell(cells[k].rows, tuple(flipped), cells[k].model)
    with pytest.raises(ConfigError, match=r"overlap|lies in no cell"):
        _check(*cells)


@pytest.mark.parametrize("c", [0.0, 0.3, -2.0, 1e308, 5e-324])
def test_the_symmetric_partition_is_exactly_a_partition(c: float) -> None:
    Partition.symmetric(0.998, c).check(2, scale=1.0)


def _toml(tmp_path: pathlib.Path, text: str) -> str:
    path = tmp_path / "cfg.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


_HALVES = """
[[partition]]
rows = [[1.0, 0.0, 0.0]]
strict = [false]
model = {first}
[[partition]]
rows = [[-1.0, 0.0, 0.0]]
strict = [{strict}]
model = 1
"""


@pytest.mark.parametrize(("first", "strict", "message"), [
    ("0.7", "true", "partition cell 0 model = 0.7: must be an integer (a model index)"),
    ("true", "true", "partition cell 0 model = True: must be an integer (a model index)"),
    ("0", '"false"', "partition cell 1 strict = ('false',): must be true or false per row"),
])
def test_a_partition_cell_in_toml_is_named(first: str, strict: str, message: str, tmp_path: pathlib.Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, _HALVES.format(first=first, strict=strict))
    assert _one_line(capsys, ["run", "--duration", "0", "--config", cfg]) == f"smrac: error: {message}"


def test_certify_reports_the_partition(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["certify", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["partition"]["valid"] is True
    gap = _HALVES.format(first="0", strict="true").replace("[[-1.0, 0.0, 0.0]]", "[[-1.0, 0.0, 0.02]]")
    cfg = _toml(tmp_path, gap)
    assert _main(["certify", "--json", "--config", cfg]) == 1
    report = json.loads(capsys.readouterr().out)["partition"]
    assert report["valid"] is False and "lies in no cell" in report["message"]
    assert _main(["certify", "--config", cfg]) == 1
    assert "partition (invalid; a run would refuse): partition = " in capsys.readouterr().out


# --- 10. replayed hands: NaN is "no hand", ±inf is refused, the rest is clamped --------------------


@pytest.mark.parametrize(("row", "shown"), [("inf,0.3", "inf, 0.3"), ("0.1,-inf", "0.1, -inf")])
def test_an_infinite_hand_is_refused_naming_the_row(row: str, shown: str, tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / "inf.csv", ["0,nan,nan", f"0.001,{row}"])
    assert _one_line(capsys, ["run", "--scenario", "replay", "--hand-from", path]) == (
        f"smrac: error: hand-from = '{path}': row 2 (t = 0.001 s) has hand ({shown}): "
        "a hand point must be finite, or NaN for no hand")


def test_a_far_hand_is_clamped_as_the_dashboard_clamps_it(tmp_path: pathlib.Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / "far.csv", ["0,1e308,1e308", "0.1,nan,nan", "0.2,0,0.01"])
    out = tmp_path / "out.csv"
    assert _main(["run", "--scenario", "replay", "--hand-from", path, "--duration", "0.3",
                  "--out", str(out)]) == 0, capsys.readouterr().err
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    hands = data[:, [CSV_COLUMNS.index("hand_x"), CSV_COLUMNS.index("hand_y")]]
    assert np.all(np.isfinite(data[:, :CSV_COLUMNS.index("hand_x")]))  # the state stayed finite
    np.testing.assert_allclose(hands[0], [1.65 / math.sqrt(2)] * 2, rtol=1e-15)
    assert np.isnan(hands[100:200]).all()
    np.testing.assert_array_equal(hands[200], [0.0, 0.05])


def test_the_dashboard_and_the_replay_share_one_clamp(tmp_path: pathlib.Path) -> None:
    from app._drag import Workspace

    assert Workspace is HandWorkspace
    rng = np.random.default_rng(3)
    points = rng.normal(size=(300, 2)) * rng.choice([1e-3, 0.1, 1.0, 10.0, 1e300], size=(300, 1))
    path = tmp_path / "drag.csv"
    write_csv(path, _log_with_hands(points))
    replayed = read_hand_csv(path, 1e-3)
    for point, seen in zip(points, replayed, strict=True):
        assert tuple(seen) == Workspace().clamp((float(point[0]), float(point[1])))


def _log_with_hands(hands: np.ndarray) -> np.ndarray:
    log = np.zeros((hands.shape[0], len(CSV_COLUMNS)))
    log[:, COL["t"]] = np.arange(hands.shape[0]) * 1e-3
    log[:, CSV_COLUMNS.index("hand_x")] = hands[:, 0]
    log[:, CSV_COLUMNS.index("hand_y")] = hands[:, 1]
    return log


def test_a_recorded_drag_replays_unchanged() -> None:
    """A clamped point, written with 17 digits and clamped again, is the same float: replays stay exact."""
    rng = np.random.default_rng(4)
    points = rng.normal(size=(20_000, 2)) * rng.choice([0.01, 1.0, 5.0, 1e200], size=(20_000, 1))
    once = clamp_hands(points, 0.05, 1.65)
    reread = np.array([[float(f"{v:.17g}") for v in row] for row in once])
    np.testing.assert_array_equal(clamp_hands(reread, 0.05, 1.65), once)
    radius = np.hypot(once[:, 0], once[:, 1])
    assert radius.min() >= 0.05 * (1 - 1e-12) and radius.max() <= 1.65 * (1 + 1e-12)


def test_a_replay_of_a_hand_inside_the_annulus_is_untouched(tmp_path: pathlib.Path) -> None:
    config = SimConfig(force="off", duration=0.5)
    system = build(config)
    t = np.arange(system.n_steps) * config.dt
    hands = np.column_stack([0.3 * np.sin(2.0 * t), 0.3 + 0.2 * t])
    hands[::7] = np.nan
    path = tmp_path / "rec.csv"
    write_csv(path, run(system, hands=hands).log)
    np.testing.assert_array_equal(read_hand_csv(path, config.dt), hands)


# --- 11. found by the fuzz test (tests/test_cli_fuzz.py): numpy's overflow warnings were a second line ---------


@pytest.mark.parametrize("text", ["a = " + "[" * 5000 + "]" * 5000, "a = " + "{b = " * 5000 + "1" + "}" * 5000],
                         ids=["arrays", "tables"])
def test_a_toml_nested_5000_deep_is_one_line(text: str, tmp_path: pathlib.Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, text)
    assert _one_line(capsys, ["run", "--duration", "0", "--config", cfg]) == (
        f"smrac: error: config = '{cfg}': nests arrays or tables too deeply to be read (no SimConfig field is more "
        "than a list of matrices)")


@pytest.mark.parametrize(("toml", "message"), [
    ("gamma1 = 1" + "0" * 400, "gamma1 = 1" + "0" * 116 + "...: holds an integer beyond the float range (±1.8e+308), "
                                                            "too large for any parameter"),
    ("P = [[1, 0], [0, -1" + "0" * 309 + "]]",
     "P = [[1, 0], [0, -1" + "0" * 102 + "...: holds an integer beyond the float range (±1.8e+308), too large for "
                                         "any parameter"),
    ("gamma1 = 1" + "0" * 5000, "config = '{cfg}': holds an integer of thousands of digits: no parameter can be that "
                                "large (a float ends at 1.8e+308)"),
], ids=["400 digits", "in a matrix", "5000 digits"])
def test_a_toml_integer_beyond_any_float_is_one_line(toml: str, message: str, tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, toml)
    assert _one_line(capsys, ["run", "--duration", "0", "--config", cfg]) == f"smrac: error: {message.format(cfg=cfg)}"


@pytest.mark.parametrize(("flag", "header", "row"), [
    ("--force-from", "t,f_x,f_y", "0,12,-9\n0.2,0,0"),
    ("--hand-from", "t,hand_x,hand_y", "0,0.1,0.3\n0.2,0.1,0.31"),
])
def test_a_csv_with_a_utf8_bom_is_read(flag: str, header: str, row: str, tmp_path: pathlib.Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Spreadsheets write a byte-order mark first; it is not data, and the file is as good as without it."""
    plain, bom = tmp_path / "plain.csv", tmp_path / "bom.csv"
    plain.write_text(f"{header}\n{row}\n", encoding="ascii")
    bom.write_text(f"{header}\n{row}\n", encoding="utf-8-sig")
    assert bom.read_bytes()[:3] == b"\xef\xbb\xbf"
    scenario = ["--scenario", "replay"] if flag == "--hand-from" else []
    runs = []
    for path in (plain, bom):
        assert _main(["run", *scenario, flag, str(path), "--json"]) == 0, capsys.readouterr().err
        runs.append(json.loads(capsys.readouterr().out))
    for run_ in runs:
        run_.pop("wall_time", None), run_.pop("realtime_factor", None)
    assert runs[0] == runs[1] and runs[0]["steps"] in (200, 201)  # the replay holds its last row one step


@pytest.mark.parametrize(("toml", "start"), [
    ("P = [[1e308, 0], [0, 1e308]]", "P = ((1e+308, 0), (0, 1e+308)): has an entry beyond ±1e+150"),
    ("models = [[[0, 1], [-1e200, -9]], [[0, 1], [-20, -25]]]", "models[0] = "),
    ("P = [['1', '0'], ['0', '1']]", "P = (('1', '0'), ('0', '1')): must be a 2x2 matrix of numbers"),
    ("constant_force = [1.7976931348623157e308, 1.7976931348623157e308]", "constant_force = "),
    ("x_d = [1.7976931348623157e308, 1e308]", "x_d = (1.7976931348623157e+308, 1e+308): is out of reach"),
])
def test_huge_matrices_and_vectors_are_one_line(toml: str, start: str, tmp_path: pathlib.Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, toml)
    for command in ("run", "certify"):
        argv = [command, "--config", cfg, *(["--duration", "0"] if command == "run" else [])]
        assert _one_line(capsys, argv).startswith(f"smrac: error: {start}")
