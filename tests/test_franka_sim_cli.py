"""``smrac franka-sim``'s checks, before any server starts (no franka-sim needed): one line naming the field and
the value, exit 2, and nothing started. The server itself is driven in tests/test_franka.py."""

from __future__ import annotations

import pathlib

import pytest

from smrac.cli import main


@pytest.mark.parametrize(("argv", "line"), [
    (["--mass-scale", "-1"], "mass_scale = -1.0: must be a finite number > 0"),
    (["--mass-scale", "0"], "mass_scale = 0.0: must be a finite number > 0"),
    (["--payload", "-0.5"], "payload = -0.5: must be finite, >= 0"),
    (["--friction", "nan"], "friction = nan: must be finite, >= 0"),
    (["--payload-com", "0", "inf", "0"], "payload_com = (0.0, inf, 0.0): must be finite [m]"),
    (["--arm", "three_link"], "has 3 joints up to ee_link: a Franka arm has 7"),
    (["--urdf", "urdf/two_link.urdf"], "ee_frame = None: a --urdf arm needs --ee-frame, its end-effector link"),
    (["--urdf", "urdf/two_link.urdf", "--ee-frame", "ee_link"], "start_at = 'home': a --urdf arm has no catalogued"),
    (["--python", "/nonexistent/python"], "python = '/nonexistent/python': cannot run it (No such file or directory)"),
    (["--python", "/bin/false"], "python = '/bin/false': cannot import franka_sim and mujoco"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], line: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["franka-sim", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("smrac: error: ") and line in err, err


def test_a_bad_force_file_is_refused_as_every_command_refuses_it(tmp_path: pathlib.Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "push.csv"
    path.write_text("t,f_x,f_y\n0,5,0\n1,nan,0\n2,0,0\n", encoding="ascii")
    assert main(["franka-sim", "--force-from", str(path), "--python", "/nonexistent/python"]) == 2
    assert capsys.readouterr().err == (f"smrac: error: force-from = {str(path)!r}: row 2 (t = 1 s) has force "
                                       "(nan, 0): must be finite\n")
