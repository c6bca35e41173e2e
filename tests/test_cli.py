"""The command line: bad input is one line naming the field and value, exit 2, no traceback."""

from __future__ import annotations

import json
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from smrac import cli
from smrac.config import SimConfig
from smrac.csv_log import read_hand_csv, write_csv
from smrac.layout import C_T, CSV_COLUMNS
from smrac.sim import run
from smrac.system import build

REPO = pathlib.Path(__file__).resolve().parent.parent


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


def _toml(tmp_path: pathlib.Path, text: str) -> str:
    path = tmp_path / "cfg.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


BAD_FLAGS = [
    (["--phi", "0.7"], "phi = 0.7: must lie in [0, 0.5)"),
    (["--phi", "-0.1"], "phi = -0.1: must lie in [0, 0.5)"),
    (["--limit", "0"], "limit = 0.0: must be > 0 m"),
    (["--limit", "1.2"], "limit = 1.2: puts the safety box corner (-1.2, 1.5) m beyond the arm's reach 1.7 m"),
    (["--dt", "0.02"], "dt = 0.02: must lie in (0, 0.01] s"),
    (["--dt", "0"], "dt = 0.0: must lie in (0, 0.01] s"),
    (["--gamma1", "-5"], "gamma1 = -5.0: must be > 0 (Γ positive definite)"),
    (["--gamma2", "0"], "gamma2 = 0.0: must be > 0 (Γ positive definite)"),
    (["--urdf", "/nonexistent/arm.urdf"], "urdf = '/nonexistent/arm.urdf': no such file"),
    (["--velocity-gain", "-0.5"],
     "velocity_gain = -0.5: must be >= 0 s (c of the switching surface |Δ_m1 + c Δ_m2| = (1−φ)L)"),
    (["--duration", "0.0004"],
     "duration = 0.0004: rounds to no step at dt = 0.001 s (it is at most half a step; 0 asks for none)"),
]


@pytest.mark.parametrize(("flags", "message"), BAD_FLAGS)
def test_bad_flag_is_one_line_and_exit_2(flags: list[str], message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--duration", "0", *flags]) == 2
    err = capsys.readouterr().err
    assert err == f"smrac: error: {message}\n"


BAD_TOML = [
    ("models = [[[0, 1], [5, -9]], [[0, 1], [-20, -25]]]",
     "models[0] = [[0.0, 1.0], [5.0, -9.0]]: is not Hurwitz (an eigenvalue has real part 0.5249)"),
    ("P = [[1, 2], [2, 1]]",
     "P = [[1.0, 2.0], [2.0, 1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("P = [[1, 0], [0, 1]]", "P = [[1.0, 0.0], [0.0, 1.0]]: P fails the LMI for model 1"),
    ("Q = [[[1, 0], [0, -1]], [[1, 0], [0, 1]]]",
     "Q[0] = [[1.0, 0.0], [0.0, -1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("gammas = [[[1, 0], [0, -1]], [[1, 0], [0, 1]]]",
     "gammas[0] = [[1.0, 0.0], [0.0, -1.0]]: must be positive definite (smallest eigenvalue -1)"),
    ("x_d = [3.0, 0.0]", "x_d = (3.0, 0.0): is out of reach (|x_d| = 3 m, reach 0..1.7 m)"),
    ("x_d = [0.0, 0.05]\nlimit = 0.5",
     "x_d = (0.0, 0.05): is 0.05 m from a singular configuration (needs >= 0.1 m)"),
    ("not_a_field = 3", "config key 'not_a_field' = 3: is not a parameter"),
    ("phi = [", "config = "),
]


@pytest.mark.parametrize(("toml", "start"), BAD_TOML)
def test_bad_config_file_is_one_line_and_exit_2(toml: str, start: str, tmp_path: pathlib.Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--duration", "0", "--config", _toml(tmp_path, toml)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"smrac: error: {start}")
    assert err.count("\n") == 1


@pytest.mark.parametrize("text", [
    "<robot name='x'><link name='a'/>",  # malformed XML
    "<robot name='x'><link name='a'/><link name='b'/>"
    "<joint name='j' type='prismatic'><parent link='a'/><child link='b'/></joint></robot>",
])
def test_bad_urdf_is_reported(text: str, tmp_path: pathlib.Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(text, encoding="utf-8")
    assert _main(["run", "--duration", "0", "--urdf", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"smrac: error: urdf = '{path}': ")
    assert err.count("\n") == 1


@pytest.mark.parametrize("flag", ["--config", "--urdf"])
def test_a_directory_for_a_file_is_called_a_directory(flag: str, tmp_path: pathlib.Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    what = {"--config": "config", "--urdf": "urdf"}[flag]
    kind = {"--config": "TOML", "--urdf": "URDF"}[flag]
    assert _main(["run", "--duration", "0", flag, str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"smrac: error: {what} = '{tmp_path}': is a directory, not a {kind} file\n"
    assert _main(["run", "--duration", "0", flag, str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err == f"smrac: error: {what} = '{tmp_path / 'nowhere'}': no such file\n"


def test_argparse_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--phi", "abc"]) == 2
    assert capsys.readouterr().err == "smrac run: error: argument --phi: invalid number value: 'abc'\n"


def test_no_traceback_in_a_real_process() -> None:
    proc = subprocess.run([sys.executable, "-m", "smrac", "run", "--phi", "0.9"],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == "smrac: error: phi = 0.9: must lie in [0, 0.5)\n"
    assert "Traceback" not in proc.stdout + proc.stderr


def test_run_json_summary_and_csv(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.csv"
    assert _main(["run", "--scenario", "paper", "--duration", "2", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("max_abs_d1", "max_abs_dm1", "violation", "max_tracking_error", "max_abs_tau",
                "switches", "wall_time", "realtime_factor", "limit"):
        assert key in summary
    with open(out, encoding="ascii") as fh:
        header = fh.readline().strip()
        first = fh.readline().split(",")
    assert header == ",".join(CSV_COLUMNS)
    assert float(first[C_T]) == 0.0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (2000, len(CSV_COLUMNS))
    np.testing.assert_allclose(data[:, C_T], np.arange(2000) * 1e-3, rtol=0, atol=1e-12)
    assert np.isnan(data[:, CSV_COLUMNS.index("hand_x")]).all()  # no hand in the paper run
    assert set(np.unique(data[:, CSV_COLUMNS.index("region_x")])) <= {1.0, 2.0}
    assert summary["max_abs_d1"][1] == pytest.approx(np.abs(data[:, CSV_COLUMNS.index("d1_y")]).max())


def test_figures_are_pngs(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--duration", "1", "--figures", f"{tmp_path / 'figs'}/"]) == 0
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["admittance.png", "gains.png", "path.png", "torques.png"]
    # the files it names, in the folder as given (it said "wrote 4 figures to figs//")
    assert f"  wrote {', '.join(names)} to {tmp_path / 'figs'}/\n" in capsys.readouterr().out
    for name in names:
        blob = (tmp_path / "figs" / name).read_bytes()
        assert blob[:8] == b"\x89PNG\r\n\x1a\n" and len(blob) > 10_000


def test_progress_bar_hidden_when_piped() -> None:
    proc = subprocess.run([sys.executable, "-m", "smrac", "run", "--duration", "30"],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert "largest boundary violation" in proc.stdout


def test_certify_json_for_the_paper_models(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["certify", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"] is True
    np.testing.assert_allclose(data["P"], [[8.16, 2.22], [2.22, 3.90]])
    assert len(data["max_eig"]) == 2 and max(data["max_eig"]) < 0
    assert data["solved"]["feasible"] is True


def test_certify_reports_no_cqlf(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Lightly damped models of very different stiffness: A1·A2 has negative real eigenvalues,
    # so by the Shorten–Narendra criterion no common P exists.
    cfg = _toml(tmp_path, "models = [[[0, 1], [-1, -0.1]], [[0, 1], [-100, -0.1]]]")
    assert _main(["certify", "--json", "--config", cfg]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"] is False
    assert data["solved"]["margin"] > 0
    assert "no CQLF exists for models 1, 2" in data["solved"]["message"]


def test_certify_says_its_verdict_first_and_its_assumptions_on_request(tmp_path: pathlib.Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """The first line is the verdict in words and the exit status; the assumptions (14 lines of the docs'
    equation names) are counted, and listed with --details; a figure that was not computed is not printed
    as nan."""
    assert _main(["certify"]) == 0
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    assert first.startswith("smrac certify: holds (exit 0): for every human force |F| ≤ 20 N, --controller "
                            "certified keeps the end-effector inside the box ±1 m around x_d")
    assert first.endswith("the configured controller, paper, has no such guarantee")
    said = re.search(r"it rests on (\d+) assumptions: smrac certify --details lists them", out)
    assert said is not None and "assuming:" not in out
    assert _main(["certify", "--details", "--controller", "certified"]) == 0
    detailed = capsys.readouterr().out
    assert "has no such guarantee" not in detailed.splitlines()[0]
    listed = detailed.split("  assuming:\n", 1)[1].splitlines()
    assert sum(line.startswith("    - ") for line in listed) == int(said.group(1))
    assert _main(["certify", "--dt", "0.01", "--kp", "25", "--kd", "10"]) == 4
    assert capsys.readouterr().out.startswith("smrac certify: the certified controller's guarantee does NOT hold "
                                              "here (exit 4): ")
    assert _main(["certify", "--arm", "panda"]) == 4  # the partition fails first: no overshoot to tell
    out = capsys.readouterr().out
    assert "F_max/K2 = 1 m > L = 0.15 m" in out.splitlines()[0] and "nan" not in out
    cfg = _toml(tmp_path, "models = [[[0, 1], [-1, -0.1]], [[0, 1], [-100, -0.1]]]")
    assert _main(["certify", "--config", cfg]) == 1
    assert capsys.readouterr().out.startswith("smrac certify: does NOT hold: no common Lyapunov function P for "
                                              "the models; every run would refuse (exit 1)")


def test_run_refuses_models_without_cqlf(tmp_path: pathlib.Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, "models = [[[0, 1], [-1, -0.1]], [[0, 1], [-100, -0.1]]]")
    assert _main(["run", "--duration", "0", "--config", cfg]) == 2
    err = capsys.readouterr().err
    assert "no CQLF exists for models 1, 2" in err and err.count("\n") == 1


def test_bench_prints_both_figures(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["bench", "--json", "--repeats", "1"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["compiled_us"] > 0 and data["numpy_us"] > 0
    assert data["ratio"] == pytest.approx(data["numpy_us"] / data["compiled_us"])


def test_replay_reproduces_a_spring_hand_run(tmp_path: pathlib.Path) -> None:
    """A hand recorded in a CSV, replayed through the CLI, gives the same log byte for byte."""
    config = SimConfig(force="off", duration=1.5)
    system = build(config)
    t = np.arange(system.n_steps) * config.dt
    hands = np.column_stack([0.3 * np.sin(2.0 * t), 0.3 + 0.2 * t])
    hands[t > 1.0] = np.nan  # the hand lets go
    original = run(system, hands=hands)
    recorded = tmp_path / "recorded.csv"
    write_csv(recorded, original.log)
    np.testing.assert_array_equal(read_hand_csv(recorded, config.dt), hands)
    replayed = tmp_path / "replayed.csv"
    assert _main(["run", "--scenario", "replay", "--hand-from", str(recorded),
                  "--out", str(replayed)]) == 0
    assert replayed.read_bytes() == recorded.read_bytes()


def test_replay_needs_a_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--scenario", "replay"]) == 2
    assert capsys.readouterr().err == ("smrac: error: hand-from = None: scenario replay needs "
                                       "--hand-from FILE.csv\n")


def test_startup_run_duration_zero() -> None:
    """`smrac run --duration 0` works from a plain process (its speed is the bench's business)."""
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "smrac", "run", "--duration", "0", "--json"],
                          capture_output=True, text=True, cwd=REPO, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["steps"] == 0


@pytest.mark.parametrize(("flags", "message"), [
    (["--dt", "1e-300", "--duration", "1"],
     "duration = 1.0: needs 1e+300 steps at dt = 1e-300 s; an offline run holds at most 5e+06 "
     "(shorten it or raise dt)"),
    (["--out", "/nonexistent-dir/x.csv"],
     "out = '/nonexistent-dir/x.csv': its folder '/nonexistent-dir' does not exist"),
    (["--phi", "nan"], None),
])
def test_huge_runs_and_bad_outputs_fail_before_running(flags: list[str], message: str | None,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    if message is not None:
        assert err == f"smrac: error: {message}\n"


def test_out_that_is_a_directory(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--duration", "0", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"smrac: error: out = '{tmp_path}': is a directory; give a file name\n"


def test_replay_of_garbage_is_one_line(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,hand_x,hand_y\n-5,0,0\n1,0,0\n", encoding="ascii")
    assert _main(["run", "--scenario", "replay", "--hand-from", str(bad)]) == 2
    assert capsys.readouterr().err == (f"smrac: error: hand-from = '{bad}': has times that are "
                                       "negative or not finite\n")
    assert _main(["run", "--scenario", "replay", "--hand-from", str(tmp_path)]) == 2
    assert "is a directory, not a CSV file" in capsys.readouterr().err


def test_certify_and_run_agree_on_a_given_p(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _toml(tmp_path, "P = [[1, 0], [0, 1]]")
    assert _main(["certify", "--json", "--config", cfg]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"] is False and data["P_source"] == "given"
    assert data["P"] == [[1.0, 0.0], [0.0, 1.0]]
    assert data["solved"]["feasible"] is True  # a CQLF exists, just not this P
    assert _main(["certify", "--config", cfg]) == 1  # and the verdict's first line says which
    assert capsys.readouterr().out.startswith("smrac certify: does NOT hold: the given P is not a common Lyapunov "
                                              "function for the models; every run would refuse (exit 1)")
    assert _main(["run", "--duration", "0", "--config", cfg]) == 2
    assert "P fails the LMI for model 1" in capsys.readouterr().err


def test_cvxpy_p_is_strictly_feasible(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["certify", "--json"]) == 0
    assert max(json.loads(capsys.readouterr().out)["solved"]["max_eig"]) < 0.0


def test_a_run_of_no_step_has_no_real_time_factor(capsys: pytest.CaptureFixture[str]) -> None:
    """`smrac run --duration 0` printed "real-time factor 0" (the issue's small confusion)."""
    from smrac.cli import main

    assert main(["run", "--duration", "0"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "no step simulated, no real-time factor" in first and "real-time factor 0" not in first
