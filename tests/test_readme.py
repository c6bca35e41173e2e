"""Every ``smrac …`` command the README shows is one the command line accepts.

A newcomer copies the README's commands first; a flag renamed in smrac/cli/ but not in the README
would fail there, with exit 2. The commands are only parsed (``build_parser().parse_args``), never
run, so this file takes well under a second. Three sources, all from README.md:

- the fenced ``bash`` blocks: every ``smrac …`` command in them (after ``&&`` too, with ``\\``
  continuations joined and ``#`` comments dropped);
- the inline code spans that start with ``smrac ``: the prose's commands;
- the ``text`` block of the Command line section, a synopsis with ``[…]`` and ``|`` that argparse
  cannot take as it stands: there every ``--flag`` must be an option of its subcommand.

argparse accepts an unambiguous prefix of a flag (``--dur`` for ``--duration``), so besides parsing,
every flag a command spells must be one of its subcommand's own option strings, exactly.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import pathlib
import re
import shlex

import pytest

from smrac.cli import build_parser

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"

_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.MULTILINE | re.DOTALL)
_INLINE = re.compile(r"`(smrac [^`]+)`")
_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
#: the shell's separators between commands on one line
_SEPARATORS = {"&&", "||", ";", "|", "&"}


@functools.cache
def _parser() -> argparse.ArgumentParser:
    """``smrac``'s one parser, built once: parsing does not change it."""
    return build_parser()


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    """``smrac``'s subparsers by name (``run``, ``certify``, …)."""
    for action in _parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("smrac's parser has no subcommands")


def _options(sub: str) -> set[str]:
    """Every option string of subcommand ``sub``, exactly as argparse defines them."""
    return set(_subcommands()[sub]._option_string_actions)


def _shell_commands(block: str) -> list[list[str]]:
    """The ``smrac …`` commands of a shell block, each as its argv (``smrac`` first)."""
    commands = []
    for line in block.replace("\\\n", " ").splitlines():
        command: list[str] = []
        for token in [*shlex.split(line, comments=True), "&&"]:
            if token in _SEPARATORS:
                if command[:1] == ["smrac"]:
                    commands.append(command)
                command = []
            else:
                command.append(token)
    return commands


def readme_commands(text: str) -> list[list[str]]:
    """Every ``smrac …`` command of the README's bash blocks and inline code spans."""
    commands = []
    for lang, body in _FENCE.findall(text):
        if lang in ("bash", "sh", "shell"):
            commands += _shell_commands(body)
    prose = _FENCE.sub("", text)
    for span in _INLINE.findall(prose):
        commands += _shell_commands(span)
    return commands


def parse_error(argv: list[str]) -> str | None:
    """Why ``smrac``'s parser refuses ``argv`` (``smrac`` first), or None when it accepts it.

    Parsing only: nothing is simulated. A flag must also be spelt out in full (no prefixes)."""
    assert argv[0] == "smrac", argv
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            _parser().parse_args(argv[1:])
    except SystemExit as exc:
        if exc.code not in (0, None):  # 0: --help printed its text
            return err.getvalue().strip() or f"exit status {exc.code}"
    options = _options(argv[1])
    unknown = [token.split("=")[0] for token in argv[2:]
               if token.startswith("--") and token.split("=")[0] not in options]
    return f"not an option of smrac {argv[1]} (only a prefix of one?): {unknown}" if unknown else None


def synopsis_errors(block: str) -> list[str]:
    """The flags of a Command line synopsis that are not options of their subcommand.

    A line ``smrac SUB …`` (and the indented lines after it) names SUB's flags; a ``PARAMETERS:``
    paragraph names flags that every simulating subcommand takes (checked against ``run``'s)."""
    errors, sub = [], None
    for line in block.splitlines():
        words = line.split("#")[0].split()
        if not words:
            continue
        if words[0] == "smrac":
            sub = words[1]
        elif words[0] == "PARAMETERS:":
            sub = "run"
        elif not line[:1].isspace():
            sub = None
        if sub is None:
            continue
        options = _options(sub)
        errors += [f"smrac {sub}: {flag}" for flag in _FLAG.findall(line.split("#")[0]) if flag not in options]
    return errors


def _synopsis(text: str) -> str:
    """The ``text`` block of the README's Command line section."""
    section = text.split("\n## Command line", 1)[1].split("\n## ", 1)[0]
    blocks = [body for lang, body in _FENCE.findall(section) if lang == "text"]
    assert len(blocks) == 1, "the Command line section has one ```text synopsis"
    return blocks[0]


_TEXT = README.read_text(encoding="utf-8")
_COMMANDS = readme_commands(_TEXT)


def test_the_readme_shows_its_commands() -> None:
    """The extraction finds the README's commands: the start, the paper run, certify, compare, sweep, worst."""
    subcommands = {argv[1] for argv in _COMMANDS}
    assert {"dashboard", "run", "certify", "compare", "sweep", "worst", "bench"} <= subcommands
    assert len(_COMMANDS) >= 20


@pytest.mark.parametrize("argv", _COMMANDS, ids=[" ".join(argv)[:80] for argv in _COMMANDS])
def test_each_readme_command_parses(argv: list[str]) -> None:
    assert parse_error(argv) is None, " ".join(argv) + "\n" + str(parse_error(argv))


def test_the_synopsis_names_only_real_flags() -> None:
    assert synopsis_errors(_synopsis(_TEXT)) == []


@pytest.mark.parametrize("line", [
    "smrac run --scenerio paper",  # a misspelled flag
    "smrac certify --arm three_link --fmax 5",  # a flag that does not exist
    "smrac run --dur 5",  # a prefix argparse itself would take for --duration
    "smrac sweep --controllers paper",  # sweep's flag is --controller (compare's is --controllers)
    "smrac run --scenario papre",  # a value outside the flag's choices
])
def test_a_wrong_line_is_caught(line: str) -> None:
    """The check fails for the right reason: a README line with a wrong flag does not pass."""
    [argv] = readme_commands(f"```bash\n{line}   # deliberately wrong\n```\n")
    assert parse_error(argv) is not None


def test_a_wrong_synopsis_flag_is_caught() -> None:
    wrong = "smrac run [--scenario paper] [--figure DIR]\nPARAMETERS: --config FILE.toml --gama1\n"
    assert synopsis_errors(wrong) == ["smrac run: --figure", "smrac run: --gama1"]


def test_commands_are_found_after_and_and_across_continuations() -> None:
    block = ("```bash\npip install -e . && smrac dashboard   # the dashboard\n"
             "smrac sweep --grid \"dt=0.001,0.002\" \\\n    --duration 2\n```\n")
    assert readme_commands(block) == [["smrac", "dashboard"],
                                      ["smrac", "sweep", "--grid", "dt=0.001,0.002", "--duration", "2"]]
