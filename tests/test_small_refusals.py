"""Inputs that were taken silently, or half-taken (issue 25, item 13): each is now refused in one line naming the
field and the value (exit 2), or passed on where it was dropped.

- ``bench --urdf`` had no ``--x-d`` / ``--limit``, so an arm whose box is not the two-link's could not be timed;
- ``sweep --random sensor_seed=0:10`` made every scenario a "config error" and exited 0 (a seed is a whole
  number; a random axis draws real numbers);
- TOML ``torque_limit = [true, 1.0]`` was taken as 1 N·m (a boolean is not a number);
- ``--posture`` on the two-link arm was ignored (its closed form has no null space to hold a posture in).
"""

from __future__ import annotations

import argparse
import pathlib
from typing import Any

import pytest

from smrac import cli
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.urdf import DEFAULT_URDF


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


# --- bench --urdf --x-d --limit ------------------------------------------------------------------------------


def test_bench_passes_x_d_and_limit_to_the_arm_it_times(monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    import smrac.bench

    seen: list[SimConfig] = []

    def bench_arm(config: SimConfig, repeats: int = 5) -> Any:
        seen.append(config)
        raise ConfigError("probe", None, "stopped before timing")

    monkeypatch.setattr(smrac.bench, "bench_arm", bench_arm)
    assert _main(["bench", "--x-d", "0.1", "0.35", "--limit", "0.05", "--urdf",
                  str(DEFAULT_URDF)]) == 2
    assert "stopped before timing" in capsys.readouterr().err
    (config,) = seen
    assert config.x_d == (0.1, 0.35) and config.limit == 0.05


def test_bench_refuses_a_bad_x_d_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["bench", "--arm", "two_link", "--limit", "-1"]) == 2
    assert capsys.readouterr().err == "smrac: error: limit = -1.0: must be > 0 m\n"


# --- sweep --random of a whole-number field -----------------------------------------------------------------


@pytest.mark.parametrize(("axis", "message"), [
    ("sensor_seed=0:10", "smrac: error: random sensor_seed = '0:10': takes whole numbers only, and a random axis "
                         "draws any number between LOW and HIGH: give its values with --grid sensor_seed=V1,V2,...\n"),
    ("elbow=-1:1", "smrac: error: random elbow = '-1:1': takes +1 or -1 only, and a random axis draws any number "
                   "between LOW and HIGH: give its values with --grid elbow=V1,V2,...\n"),
], ids=["sensor_seed", "elbow"])
def test_a_random_axis_of_a_whole_number_field_is_refused(axis: str, message: str, tmp_path: pathlib.Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    assert _main(["sweep", "--random", axis, "--samples", "4", "--duration", "0.01", "--out", str(out)]) == 2
    assert capsys.readouterr().err == message
    assert not out.exists()


# --- booleans where numbers are expected --------------------------------------------------------------------


@pytest.mark.parametrize(("toml", "message"), [
    ("torque_limit = [true, 1.0]", "torque_limit = (True, 1.0): must be numbers, not true or false"),
    ("x_d = [0.0, true]", "x_d = (0.0, True): must be numbers, not true or false"),
    ("sensor_bias = [false, 0.0]", "sensor_bias = (False, 0.0): must be numbers, not true or false"),
    ("constant_force = [true, 0.0]", "constant_force = (True, 0.0): must be numbers, not true or false"),
    ("torque_limit = true", "torque_limit = True: must be numbers, not true or false"),
])
def test_a_boolean_in_toml_is_not_a_number(toml: str, message: str, tmp_path: pathlib.Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.toml"
    path.write_text(toml + "\n", encoding="utf-8")
    assert _main(["run", "--config", str(path), "--duration", "0.01"]) == 2
    assert capsys.readouterr().err == f"smrac: error: {message}\n"


def test_a_boolean_through_the_library_is_refused_too() -> None:
    with pytest.raises(ConfigError, match=r"^torque_limit = \(True, 1\.0\): must be numbers, not true or false$"):
        SimConfig(torque_limit=(True, 1.0))


# --- --posture on the two-link arm ---------------------------------------------------------------------------


def test_a_posture_on_the_two_link_arm_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--posture", "0.1", "0.2", "--duration", "0.01"]) == 2
    assert capsys.readouterr().err == (
        "smrac: error: posture = (0.1, 0.2): is a redundant chain's null-space task, and the two-link arm has "
        "none (its closed form fixes q by x): drop --posture\n")


def test_the_bench_namespace_has_the_flags() -> None:
    args = cli.build_parser().parse_args(["bench", "--x-d", "0.45", "0", "0.45", "--limit", "0.15"])
    assert isinstance(args, argparse.Namespace) and args.x_d == [0.45, 0.0, 0.45] and args.limit == 0.15
