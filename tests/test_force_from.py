"""``smrac run --force-from FILE.csv``: a recorded human force (t, f_x, f_y), and the paper run's CSV.

Oracles: the exact message and status of every malformed file (one line, exit 2); the
library run of the same ForceTable, byte for byte; the zero-order hold written out by hand
(each sample holds until the next row's time, zero after the last, saturated in norm at
F_max); and a stored digest of the paper run's CSV from before the controllers existed.
"""

from __future__ import annotations

import hashlib
import math
import pathlib

import numpy as np
import pytest

from smrac import cli
from smrac.config import SimConfig
from smrac.controllers import ControllerName
from smrac.csv_log import read_force_csv, write_csv
from smrac.forces import ForceTable
from smrac.layout import COL, CSV_COLUMNS
from smrac.sim import run
from smrac.system import build

_SEED = 29
_F_MAX = 20.0
#: [N] a saturated force f·(F_max/|f|) against the same product computed here: one rounding
#: of O(20) N numbers (~4e-15 N), with room.
_TOL_SAT = 1e-12
#: sha256 of the bytes of `smrac run --scenario paper --out X` (every default: 60 s at dt = 1 ms,
#: controller paper). Recorded from the core before any controller code existed: commit 9359eb6
#: ("README: what a client can and cannot do ..."), the last before 153916a (the step's held input
#: and reference-model input, for the filter) and fb52d91 (the controllers). Rerunning that
#: commit's tree (git archive 9359eb6, PYTHONPATH to it) gives this digest; the README promises
#: the paper run's CSV stays bit-identical.
_PAPER_CSV_SHA256 = "14084dc92f0e3bd8079c0b46a9a2b9be50cbcb21740dbf05dd0a93d2c8330303"
#: The same run's CSV with the actuators' columns (tau_applied1, tau_applied2) that the torque limits
#: added at its end: its first 27 columns must still give the digest above, byte for byte.
_PAPER_CSV_WITH_ACTUATORS_SHA256 = "3231ea8f0ba70a670744c91d084ebba581cf599f2afa47b305521ac954174ada"


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


def _write(path: pathlib.Path, text: str | bytes) -> str:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="ascii")
    return str(path)


def _table_csv(path: pathlib.Path, t: np.ndarray, f: np.ndarray) -> str:
    """A force file as a recording tool would write it: 17 significant digits, so it round-trips."""
    rows = "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t.tolist(), f[:, 0].tolist(), f[:, 1].tolist(),
                                                             strict=True))
    return _write(path, "t,f_x,f_y\n" + rows)


# --- malformed files: one line, exit 2 -----------------------------------------------------------

_GARBAGE = np.random.default_rng(_SEED).integers(0, 256, size=512, dtype=np.uint8).tobytes()
_NOT_OURS = "is not a smrac CSV with t, f_x and f_y columns"
BAD_FILES = [
    ("missing", None, "no such file"),
    ("directory", None, "is a directory, not a CSV file"),
    ("header only", "t,f_x,f_y\n", "has no rows"),
    ("header and comments", "t,f_x,f_y\n# nothing\n\n", "has no rows"),
    ("empty", "", _NOT_OURS),
    ("times go back", "t,f_x,f_y\n0,1,0\n0.5,2,0\n0.4,0,0\n", "has times that do not increase (row 3, t = 0.4 s)"),
    ("a time repeats", "t,f_x,f_y\n0,1,0\n0,2,0\n1,0,0\n", "has times that do not increase (row 2, t = 0 s)"),
    ("starts after 0", "t,f_x,f_y\n0.1,1,0\n1,0,0\n", "must start at t = 0 with finite times"),
    ("starts before 0", "t,f_x,f_y\n-0.5,1,0\n1,0,0\n", "must start at t = 0 with finite times"),
    ("infinite time", "t,f_x,f_y\n0,1,0\ninf,0,0\n", "must start at t = 0 with finite times"),
    ("NaN time", "t,f_x,f_y\n0,1,0\nnan,0,0\n", "must start at t = 0 with finite times"),
    ("infinite force", "t,f_x,f_y\n0,inf,0\n1,0,0\n", "row 1 (t = 0 s) has force (inf, 0): must be finite"),
    ("NaN force", "t,f_x,f_y\n0,1,0\n0.5,0,nan\n1,0,0\n", "row 2 (t = 0.5 s) has force (0, nan): must be finite"),
    ("-inf force", "t,f_x,f_y\n0,1,-inf\n", "row 1 (t = 0 s) has force (1, -inf): must be finite"),
    ("wrong columns", "t,hand_x,hand_y\n0,1,0\n", _NOT_OURS),
    ("no t column", "time,f_x,f_y\n0,1,0\n", _NOT_OURS),
    ("a short row", "t,f_x,f_y\n0,1,0\n0.5,2\n", _NOT_OURS),
    ("text in a row", "t,f_x,f_y\n0,one,0\n", _NOT_OURS),
    ("binary garbage", _GARBAGE, "is not a text CSV"),  # UnicodeDecodeError, caught before ValueError
    ("NUL bytes", b"t,f_x,f_y\n0,1,0\n\x00\x01\x02\x7f\n", _NOT_OURS),
]


@pytest.mark.parametrize(("what", "content", "message"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_a_bad_force_file_is_one_line_and_exit_2(what: str, content: str | bytes | None, message: str,
                                                 tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    if what == "missing":
        path = str(tmp_path / "nowhere.csv")
    elif what == "directory":
        path = str(tmp_path)
    else:
        assert content is not None
        path = _write(tmp_path / "force.csv", content)
    out = tmp_path / "never.csv"
    assert _main(["run", "--force-from", path, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"smrac: error: force-from = {path!r}: {message}\n"
    assert captured.out == ""
    assert not out.exists()  # refused before anything is run or written


def test_a_binary_file_is_called_not_text(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "force.csv", _GARBAGE)
    assert _main(["run", "--force-from", path]) == 2
    assert capsys.readouterr().err == f"smrac: error: force-from = {path!r}: is not a text CSV\n"


def test_force_from_replaces_only_the_paper_scenario(tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "force.csv", "t,f_x,f_y\n0,1,0\n1,0,0\n")
    assert _main(["run", "--force-from", path, "--scenario", "constant"]) == 2
    assert capsys.readouterr().err == (f"smrac: error: force-from = {path!r}: replaces the scenario's force; "
                                       "drop --scenario constant\n")


# --- a good file: the library's run, byte for byte -----------------------------------------------


@pytest.mark.parametrize("controller", ["paper", "certified"])
def test_the_command_line_run_is_the_library_run(controller: ControllerName, tmp_path: pathlib.Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Random switching times and forces up to 1.5 F_max (so the step's saturation is exercised);
    the run lasts until the last row's time, as the file says."""
    rng = np.random.default_rng(_SEED)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, size=12))])
    f = rng.uniform(-1.5 * _F_MAX, 1.5 * _F_MAX, size=(t.shape[0], 2))
    f[-1] = 0.0  # a table ends with a zero row (a pushing last row is refused)
    path = _table_csv(tmp_path / "force.csv", t, f)
    out = tmp_path / "cli.csv"
    assert _main(["run", "--force-from", path, "--controller", controller, "--out", str(out)]) == 0
    assert "force: recorded)" in capsys.readouterr().out
    table = ForceTable(t, f, "here")
    np.testing.assert_array_equal(read_force_csv(path).t, table.t)  # the file round-trips exactly
    np.testing.assert_array_equal(read_force_csv(path).f, table.f)
    result = run(build(SimConfig(controller=controller, force="table", force_table=table, duration=table.end)))
    assert result.summary.status == "ok"
    assert result.log.shape[0] == round(table.end / 0.001) > 1000
    assert np.all(np.isfinite(result.log[:, [COL[c] for c in CSV_COLUMNS if not c.startswith("hand")]]))
    assert result.summary.max_abs_force == pytest.approx(_F_MAX, abs=_TOL_SAT)  # saturation was reached
    library = tmp_path / "library.csv"
    write_csv(library, result.log)
    assert out.read_bytes() == library.read_bytes()


def _forces(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data[:, [COL["t"], COL["f_x"], COL["f_y"]]]))
    return data[:, COL["t"]], data[:, [COL["f_x"], COL["f_y"]]]


@pytest.mark.parametrize(("sample", "expected"), [
    ((3.0, -4.0), (3.0, -4.0)),  # inside F_max: held as it is
    ((30.0, 0.0), (20.0, 0.0)),  # 30 N: saturated to F_max along its direction
    ((18.0, -24.0), (18.0 * (20.0 / 30.0), -24.0 * (20.0 / 30.0))),  # |f| = 30 N off the axes
])
def test_one_sample_then_zero_is_held_then_zero(sample: tuple[float, float], expected: tuple[float, float],
                                                tmp_path: pathlib.Path) -> None:
    """A sample at t = 0 and a closing row at t = 0.2505 s (off the 1 ms grid): F_ext is the sample,
    saturated, on every step that starts before 0.2505 s, and zero from the first step after it."""
    end = 0.2505
    path = _write(tmp_path / "force.csv", f"t,f_x,f_y\n0,{sample[0]!r},{sample[1]!r}\n{end!r},0,0\n")
    out = tmp_path / "run.csv"
    assert _main(["run", "--force-from", path, "--duration", "0.5", "--out", str(out), "--json"]) == 0
    t, f = _forces(out)
    assert t.shape[0] == 500
    held = t < end
    assert held.sum() == 251  # steps 0 .. 250 (t = 0 .. 0.250 s)
    np.testing.assert_allclose(f[held], np.broadcast_to(expected, (251, 2)), rtol=0, atol=_TOL_SAT)
    assert np.all(np.hypot(f[:, 0], f[:, 1]) <= _F_MAX + _TOL_SAT)
    np.testing.assert_array_equal(f[~held], 0.0)


def test_the_default_duration_is_the_last_rows_time(tmp_path: pathlib.Path) -> None:
    """Without --duration the run stops at the closing row: the force is zero after it anyway."""
    path = _write(tmp_path / "force.csv", "t,f_x,f_y\n0,5,0\n0.25,0,5\n0.75,0,0\n")
    out = tmp_path / "run.csv"
    assert _main(["run", "--force-from", path, "--out", str(out), "--json"]) == 0
    t, f = _forces(out)
    assert t.shape[0] == 750
    first = t < 0.25 - 1e-9  # rows 0 .. 249; t = 0.25 s is k dt up to rounding and takes the next row
    assert first.sum() == 250
    np.testing.assert_array_equal(f[first], np.broadcast_to([5.0, 0.0], (250, 2)))
    np.testing.assert_array_equal(f[~first], np.broadcast_to([0.0, 5.0], (500, 2)))


def test_a_runs_own_csv_replays_its_force(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A run's CSV has t, f_x, f_y, but its last row pushes: refused as it is (that row would never be held).
    With a closing zero row at the run's end it replays the same run, bit for bit, every row."""
    first, second = tmp_path / "first.csv", tmp_path / "second.csv"
    assert _main(["run", "--scenario", "paper", "--duration", "2", "--out", str(first), "--json"]) == 0
    capsys.readouterr()
    assert _main(["run", "--force-from", str(first), "--duration", "2", "--json"]) == 2
    assert "row 2000 (t = 1.999 s), the last, has force (" in capsys.readouterr().err
    last = first.read_text(encoding="ascii").splitlines()[-1].split(",")
    last[COL["t"]], last[COL["f_x"]], last[COL["f_y"]] = "2", "0", "0"
    with open(first, "a", encoding="ascii") as fh:
        fh.write(",".join(last) + "\n")
    assert _main(["run", "--force-from", str(first), "--duration", "2", "--out", str(second), "--json"]) == 0
    a, b = (np.loadtxt(p, delimiter=",", skiprows=1) for p in (first, second))
    assert a.shape[0] == 2001 and b.shape == (2000, len(CSV_COLUMNS))
    finite = [COL[c] for c in CSV_COLUMNS if not c.startswith("hand")]
    assert np.all(np.isfinite(a[:, finite])) and np.all(np.isfinite(b[:, finite]))
    np.testing.assert_array_equal(a[:-1], b)


# --- the paper run's CSV is the core's, bit for bit ---------------------------------------------


def test_the_paper_csv_is_bit_identical_to_the_cores(tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "paper.csv"
    assert _main(["run", "--scenario", "paper", "--out", str(out)]) == 0
    assert "status: ok" in capsys.readouterr().out
    blob = out.read_bytes()
    assert blob.count(b"\n") == 60_001  # the header and 60 000 rows
    assert hashlib.sha256(blob).hexdigest() == _PAPER_CSV_WITH_ACTUATORS_SHA256
    legacy = b"".join(b",".join(line.split(b",")[:-2]) + b"\n" for line in blob.splitlines())
    assert hashlib.sha256(legacy).hexdigest() == _PAPER_CSV_SHA256
    assert blob.splitlines()[0].endswith(b",hand_x,hand_y,tau_applied1,tau_applied2")
    # 32 N m at most on this run: the applied torque is the commanded one, to the bit
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[:, [COL["tau1"], COL["tau2"]]],
                                  rows[:, [COL["tau_applied1"], COL["tau_applied2"]]])
    assert math.isfinite(float(blob.splitlines()[-1].split(b",")[COL["ee_x"]]))


# --- column names and f_z (issue 25, item 10) ----------------------------------------------------


@pytest.mark.parametrize("header", ["t,f_x,f_y,f_z", "t,f_x,f_y, f_z", "T,F_X,F_Y,F_Z", " t , f_x ,f_y,f_z ",
                                    "t,f_x,f_y,F_z\r"])
def test_column_names_are_read_without_case_or_surrounding_spaces(header: str, tmp_path: pathlib.Path) -> None:
    """Every spelling reads the same four columns: f_z is never dropped for a space or its case."""
    path = _write(tmp_path / "force.csv", f"{header}\n0,1,2,3\n1,0,0,0\n")
    table = read_force_csv(path)
    assert table.f.tolist() == [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]]


def test_a_column_given_twice_is_refused(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "force.csv", "t,f_x,f_y,F_Z,f_z\n0,1,2,3,4\n")
    assert _main(["run", "--force-from", path]) == 2
    assert capsys.readouterr().err == (f"smrac: error: force-from = {path!r}: has the column 'f_z' twice (names "
                                       "are read without case or surrounding spaces)\n")


@pytest.mark.parametrize("header", ["t,f_x,f_y,f_z", "t,f_x,f_y, F_Z"])
def test_a_non_zero_f_z_on_a_planar_arm_is_refused(header: str, tmp_path: pathlib.Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """The two-link arm's task has no z axis: a 20 N f_z is refused in one line, not dropped."""
    path = _write(tmp_path / "force.csv", f"{header}\n0,1,0,0\n0.5,1,0,20\n1,0,0,0\n")
    out = tmp_path / "never.csv"
    assert _main(["run", "--force-from", path, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == (f"smrac: error: force-from = {path!r}: row 2 (t = 0.5 s) has f_z = 20 N, and this "
                            "arm's task has no z axis (2 task axes): drop the column or make it 0\n")
    assert captured.out == "" and not out.exists()


def test_a_zero_f_z_on_a_planar_arm_runs(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "force.csv", "t,f_x,f_y,f_z\n0,1,0,0\n1,0,0,0\n")
    assert _main(["run", "--force-from", path, "--json"]) == 0
