"""A few hundred generated hostile command lines: each is one line and status 2, or a run with no traceback.

The inputs come from a seeded generator (the same ones every time, so a failure
reproduces): numbers at the edges of float64, paths that cannot be read or
written, broken TOML and CSV files, against ``smrac run``, ``smrac certify`` and
``smrac dashboard --headless --fast`` with short durations. Most run in-process
(``smrac.cli.main``); a small sample runs as real processes, where a warning or
a traceback would really reach stderr.
"""

from __future__ import annotations

import dataclasses
import pathlib
import random
import subprocess
import sys
import warnings
from collections.abc import Callable

import pytest

from smrac import cli

REPO = pathlib.Path(__file__).resolve().parent.parent
SEED = 20261213
N_INPROCESS = 600
N_SUBPROCESS = 6

#: Finite float64 edges: they pass the parser and reach the checks and the loop.
EDGE_FINITE = ["0", "-0", "5e-324", "-5e-324", "1e-320", "1e308", "-1e308", "1.7976931348623157e308",
               "-" + "9" * 30, "1e-9", "0.0100000001"]
#: Edges the parser itself must refuse in one line.
EDGE_TEXT = ["inf", "-inf", "nan", "1" + "0" * 400, "1e999", "abc", "", "0x10", " 2 ", "1_000", "--"]
PLAIN_NUMBERS = ["0.001", "0.5", "1", "2", "40", "400", "0.3", "-1"]
TINY_DURATIONS = ["0", "0.001", "0.004", "0.01", "5e-324", "1e-320"]
HOSTILE_DURATIONS = ["1e308", "1.7976931348623157e308", "-1", "-0", "1.0000001e9", "1e10", "inf", "nan", "abc"]
NUMBER_FLAGS = ["--kp", "--kd", "--dt", "--gamma1", "--gamma2", "--limit", "--phi", "--velocity-gain",
                "--force-amplitude", "--force-omega", "--spring-k", "--spring-d", "--f-max", "--elbow"]

BAD_TOML = [
    "phi = [",  # syntax
    "kp = 'fast'", "kp = true", "kp = [1, 2]", "dt = 1e-320", "duration = 1e308", "duration = inf",
    "kp = nan", "kp = 99999999999999999999999999", "x_d = 3", "x_d = [1e308, 1e308]", "x_d = ['a', 'b']",
    "models = 'm'", "models = []", "models = [[[0, 1], [nan, -9]], [[0, 1], [-20, -25]]]",
    "Q = [[[1, 0], [0, 1]]]", "P = [[1e308, 0], [0, 1e308]]", "gammas = [1, 2]", "urdf = 5",
    "plane = 'diagonal'", "elbow = 0", "limit = 5e-324", "constant_force = [1e308, 1e308]",
    "no_such_key = 1", "'odd\\nkey' = 1", "partition = 3", "partition = []", "partition = [1]",
    "[[partition]]\nrows = [[1.0, 0.0, 0.0]]\nstrict = [false]\nmodel = 0.7",
    "[[partition]]\nrows = [[1.0, 0.0, 0.0]]\nstrict = ['no']\nmodel = 0",
    "[[partition]]\nrows = [[1.0, 0.0]]\nstrict = [false]\nmodel = 0",
    "[[partition]]\nrows = []\nstrict = []\nmodel = 0",
    "[[partition]]\nrows = [[1.0, 0.0, 0.0]]\nstrict = [false]\nmodel = 0\nextra = 1",
    "[[partition]]\nrows = [[1.0, 0.0, -0.01]]\nstrict = [false]\nmodel = 0\n"
    "[[partition]]\nrows = [[-1.0, 0.0, 0.02]]\nstrict = [true]\nmodel = 1",  # a gap
    "[[partition]]\nrows = [[1.0, 0.0, 0.0]]\nstrict = [false]\nmodel = 0\n"
    "[[partition]]\nrows = [[-1.0, 0.0, 0.0]]\nstrict = [false]\nmodel = 1",  # an overlap
    "[[partition]]\nrows = [[0.0, 0.0, 1e308]]\nstrict = [true]\nmodel = 0",  # an empty cell
    "[[partition]]\nrows = [[1e308, 5e-324, -1e308]]\nstrict = [false]\nmodel = 0\n"
    "[[partition]]\nrows = [[-1e308, -5e-324, 1e308]]\nstrict = [true]\nmodel = 1",  # a valid one
    "",  # nothing: every default
]

HEADER = "t,hand_x,hand_y"
BAD_CSV: dict[str, bytes] = {
    "binary.csv": bytes(range(256)) * 8,
    "empty.csv": b"",
    "header.csv": (HEADER + "\n").encode(),
    "blank.csv": (HEADER + "\n\n  \n# note\n").encode(),
    "backwards.csv": (HEADER + "\n0,0.1,0.3\n0.002,0.1,0.3\n0.001,0.1,0.3\n").encode(),
    "negative.csv": (HEADER + "\n-1,0.1,0.3\n").encode(),
    "inf_hand.csv": (HEADER + "\n0,inf,0.3\n").encode(),
    "nan_time.csv": (HEADER + "\nnan,0.1,0.3\n").encode(),
    "long.csv": (HEADER + "\n0,0.1,0.3\n1e308,0.1,0.3\n").encode(),
    "huge_hand.csv": (HEADER + "\n0,1e308,-1e308\n0.002,5e-324,0\n0.004,nan,1\n").encode(),
    "columns.csv": (HEADER + "\n0,0.1\n").encode(),
    "wrong_header.csv": b"a,b,c\n0,1,2\n",
    "good.csv": (HEADER + "\n" + "".join(f"{k / 1000},0.1,0.3\n" for k in range(8))).encode(),
}


@dataclasses.dataclass
class Places:
    """Paths the generator draws from: hostile ones, and a few that work."""

    csv: list[str]
    toml: list[str]
    outputs: list[str]
    figures: list[str]


@pytest.fixture(scope="module")
def places(tmp_path_factory: pytest.TempPathFactory) -> Places:
    root = tmp_path_factory.mktemp("fuzz")
    csv = [str(root / name) for name in BAD_CSV]
    for name, blob in BAD_CSV.items():
        (root / name).write_bytes(blob)
    (root / "big_header.csv").write_text(HEADER + "," + "x" * 3_000_000 + "\n", encoding="ascii")
    csv += [str(root / "big_header.csv"), str(root), str(root / "missing.csv"), "/dev/full", "/proc/x.csv"]
    toml = []
    for k, text in enumerate(BAD_TOML):
        (root / f"c{k}.toml").write_text(text + "\n", encoding="utf-8")
        toml.append(str(root / f"c{k}.toml"))
    (root / "binary.toml").write_bytes(b"\xff\xfe\x00kp = 1")
    toml += [str(root / "binary.toml"), str(root), str(root / "missing.toml"), "/dev/full", "/proc/x.toml"]
    outputs = ["/dev/full", "/proc/x.csv", str(root), str(root / "no" / "dir.csv"), str(root / "out.csv")]
    (root / "a_file").write_text("", encoding="ascii")
    figures = ["/proc/x", str(root / "a_file"), "/dev/full"]
    return Places(csv=csv, toml=toml, outputs=outputs, figures=figures)


def _number(rng: random.Random) -> str:
    roll = rng.random()
    return rng.choice(EDGE_FINITE if roll < 0.45 else EDGE_TEXT if roll < 0.55 else PLAIN_NUMBERS)


def _duration(rng: random.Random) -> str:
    return rng.choice(TINY_DURATIONS if rng.random() < 0.75 else HOSTILE_DURATIONS)


def _parameters(rng: random.Random, places: Places) -> list[str]:
    """0 to 3 SimConfig flags with edge values, sometimes a --config file."""
    argv: list[str] = []
    for flag in rng.sample(NUMBER_FLAGS, rng.choice([0, 0, 1, 1, 2, 3])):
        argv += [flag, _number(rng)]
    if rng.random() < 0.15:
        argv += ["--x-d", _number(rng), _number(rng)]
    if rng.random() < 0.1:
        argv += ["--plane", rng.choice(["vertical", "horizontal", "up"])]
    if rng.random() < 0.05:
        argv += ["--singular-box", rng.choice(["refuse", "warn", "maybe"])]
    if rng.random() < 0.1:
        argv += ["--urdf", rng.choice(["/dev/full", "/proc/x", places.csv[0], places.toml[0]])]
    if rng.random() < 0.35:
        argv += ["--config", rng.choice(places.toml)]
    return argv


def _run(rng: random.Random, places: Places) -> list[str]:
    argv = ["run", "--duration", _duration(rng)]
    scenario = rng.choice(["paper", "constant", "off", "replay", "replay"])
    argv += ["--scenario", scenario]
    if scenario == "replay" and rng.random() < 0.5:
        argv = ["run", "--scenario", "replay"]  # its duration from the recording
    if scenario == "replay" or rng.random() < 0.05:
        argv += ["--hand-from", rng.choice(places.csv)]
    if scenario == "constant" and rng.random() < 0.5:
        argv += ["--force", _number(rng), _number(rng), "--step-time", _number(rng)]
    if rng.random() < 0.3:
        argv += ["--out", rng.choice(places.outputs)]
    if rng.random() < 0.1:
        argv += ["--figures", rng.choice(places.figures)]
    if rng.random() < 0.3:
        argv.append("--json")
    return argv + _parameters(rng, places)


def _certify(rng: random.Random, places: Places) -> list[str]:
    return ["certify", *(["--json"] if rng.random() < 0.5 else []), *_parameters(rng, places)]


def _dashboard(rng: random.Random, places: Places) -> list[str]:
    argv = ["dashboard", "--headless", "--fast", "--duration", _duration(rng)]
    if rng.random() < 0.6:
        argv += ["--scenario", rng.choice(["paper", "drag", "off", "nope"])]
    if rng.random() < 0.3:
        argv += ["--record", rng.choice(places.outputs)]
    return argv + _parameters(rng, places)


def generate(n: int, seed: int, places: Places) -> list[list[str]]:
    rng = random.Random(seed)
    makers: list[Callable[[random.Random, Places], list[str]]] = [_run, _run, _certify, _dashboard, _dashboard]
    return [rng.choice(makers)(rng, places) for _ in range(n)]


def _judge(argv: list[str], code: int, out: str, err: str) -> None:
    """Status 2 and one line on stderr, or a run (0/1; certify's 4: its guarantee does not hold) whose stderr
    holds no traceback and at most one line."""
    assert "Traceback" not in err + out, (argv, err)
    lines = err.count("\n")
    if code == 2:
        assert lines == 1 and err.endswith("\n") and ": error: " in err, (argv, err)
    else:
        assert code in ((0, 1, 4) if argv[0] == "certify" else (0, 1)), (argv, code, err)
        assert lines <= 1, (argv, err)


@pytest.mark.slow
def test_generated_inputs_in_process(places: Places, capsys: pytest.CaptureFixture[str]) -> None:
    import smrac.figures  # noqa: F401  (imported once here, so that no import-time warning is blamed on an input)

    inputs = generate(N_INPROCESS, SEED, places)
    codes: dict[int, int] = {}
    for argv in inputs:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                code = cli.main(argv)
            except BaseException as exc:  # anything escaping main is the bug under test
                pytest.fail(f"{argv}: {type(exc).__name__}: {exc}")
        # A real process would print these on stderr (deprecations are hidden there by default).
        shown = [w for w in caught if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning))]
        assert not shown, (argv, [str(w.message) for w in shown])
        captured = capsys.readouterr()
        _judge(argv, code, captured.out, captured.err)
        codes[code] = codes.get(code, 0) + 1
    assert sum(codes.values()) == N_INPROCESS
    assert codes.get(2, 0) > N_INPROCESS // 3 and codes.get(0, 0) > 10, codes  # both kinds were exercised


def test_generated_inputs_as_processes(places: Places) -> None:
    inputs = generate(N_SUBPROCESS, SEED + 1, places)
    for argv in inputs:
        proc = subprocess.run([sys.executable, "-m", "smrac", *argv], capture_output=True, text=True,
                              cwd=REPO, timeout=120)
        _judge(argv, proc.returncode, proc.stdout, proc.stderr)
