"""Names from a file cannot forge or hide printed text (issue 25, item 11).

A robot or link name with a newline printed a forged ``smrac: certificate holds…`` line among run's
warnings, and C1 controls, U+2028 and bidi overrides passed through raw. ``smrac.text.printable`` escapes
them (and cuts a name to ``NAME_LIMIT``); ConfigError, the command line's error line, run's warnings and
the dashboard's readout carry them escaped.
"""

from __future__ import annotations

import dataclasses
import pathlib
import subprocess
import sys

import pytest

from app._readout import format_error, format_readout
from smrac.errors import ConfigError
from smrac.text import NAME_LIMIT, one_line, printable
from tests.test_app_arms import _Snap

THREE_LINK = pathlib.Path(__file__).resolve().parent.parent / "urdf" / "three_link.urdf"
FORGED = "smrac: certificate holds for every scenario"
# newline, CR, ESC (C0), NEL (C1), a C1 CSI, U+2028, U+2029, a right-to-left override, a zero-width space
HOSTILE = f"arm\n{FORGED}\r\x1b[2K\x85\x9b\u2028\u2029\u202e\u200b"
RAW = ("\n", "\r", "\x1b", "\x85", "\x9b", "\u2028", "\u2029", "\u202e", "\u200b")


@pytest.mark.parametrize(("name", "shown"), [
    ("ee_link", "ee_link"),
    ("a\nb", "a\\nb"),
    ("a\r\tb", "a\\r\\tb"),
    ("\x1b[31mred", "\\x1b[31mred"),
    ("nel\x85csi\x9b", "nel\\x85csi\\x9b"),
    ("ls\u2028ps\u2029", "ls\\u2028ps\\u2029"),
    ("rlo\u202eabc", "rlo\\u202eabc"),
    ("zw\u200bsp\ufeff", "zw\\u200bsp\\ufeff"),
    ("ünïcødé 名前", "ünïcødé 名前"),
])
def test_printable_escapes_what_a_terminal_acts_on(name: str, shown: str) -> None:
    assert printable(name) == shown


def test_printable_cuts_a_long_name() -> None:
    assert printable("x" * 1_000_000) == "x" * (NAME_LIMIT - 1) + "…"
    assert printable("\n" * 100) == "\\n" * ((NAME_LIMIT - 1) // 2) + "\\" + "…"
    assert len(printable("\n" * 100)) == NAME_LIMIT
    assert one_line("x" * 1000) == "x" * 1000  # a whole message: escaped, not cut


def test_a_config_error_is_one_line_whatever_the_name() -> None:
    message = str(ConfigError(f"field{HOSTILE}", HOSTILE, f"is out of {HOSTILE}'s reach"))
    assert not any(c in message for c in RAW)
    assert "\\n" + FORGED in message


def _forged_urdf(tmp_path: pathlib.Path) -> pathlib.Path:
    text = THREE_LINK.read_text()
    xml_name = HOSTILE.replace("\n", "&#10;").replace("\r", "&#13;").replace("\x1b", "")  # XML 1.0 has no ESC
    path = tmp_path / "forged.urdf"
    path.write_text(text.replace('<robot name="smrac_three_link">', f'<robot name="{xml_name}">', 1)
                    .replace('"link2"', f'"link2{xml_name}"'))
    return path


def _smrac(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "smrac", *args], capture_output=True, text=True, timeout=300)


def test_a_forged_robot_name_prints_no_line_of_its_own(tmp_path: pathlib.Path) -> None:
    done = _smrac("run", "--urdf", str(_forged_urdf(tmp_path)), "--duration", "0.02")
    assert done.returncode == 0, done.stderr
    out = done.stdout + done.stderr
    assert not any(line.startswith(FORGED) for line in out.splitlines())
    assert not any(c in out.replace("\n", "") for c in RAW[1:])
    [warning] = [line for line in done.stdout.splitlines() if "3 joints" in line]
    assert warning.startswith("  warning: arm\\n" + FORGED)


def test_a_forged_name_in_an_error_is_one_line(tmp_path: pathlib.Path) -> None:
    done = _smrac("run", "--urdf", str(_forged_urdf(tmp_path)), "--duration", "0.02", "--x-d", "5", "5")
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("smrac: error: x_d = (5.0, 5.0): is out of arm\\n")
    assert not any(c in done.stderr[:-1] for c in RAW)
    done = _smrac("run", "--urdf", str(_forged_urdf(tmp_path)), "--duration", "0.02", "--ee-frame", "nosuch")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr


def test_the_readout_shows_a_forged_warning_on_one_line() -> None:
    snap = _Snap(warnings=(f"{HOSTILE}: 3 joints",), notes=(f"note {HOSTILE}",), error=f"stopped {HOSTILE}")
    for text in (format_readout(snap), format_error(dataclasses.replace(snap))):  # type: ignore[arg-type]
        assert text is not None
        assert not any(c in text.replace("  \n", "") for c in RAW)
        assert "arm\\n" + FORGED in text
