"""``smrac dashboard`` / ``python -m app``: options, bad input, headless mode, clean stops."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from app._server import exposure_warning
from app.cli import build_parser, main
from smrac.layout import COL, CSV_COLUMNS
from tests.support.dashboard import free_port, poll

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT = 60.0  # [s] numba cache load + viser start on a slow machine
STOP_TIMEOUT = 30.0  # [s] 1.3-1.8 s measured, idle and beside four CPU burners


def run_app(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--port", "x"], "smrac dashboard: error: argument --port: port must be an integer, got 'x'"),
        (["--port", "0"], "smrac dashboard: error: argument --port: port must be in 1..65535, got 0"),
        (["--duration", "-1"],
         "smrac dashboard: error: argument --duration: duration must be positive and finite, got -1"),
        (["--fast"], "smrac dashboard: error: --fast needs --headless"),
        (["--headless"], "smrac dashboard: error: --headless needs --duration S"),
        (["--headless", "--duration", "1", "--gamma1", "-5"],
         "smrac dashboard: error: gamma1 = -5.0: must be > 0 (Γ positive definite)"),
        (["--headless", "--duration", "1", "--record", "/nonexistent/dir/x.csv"],
         "smrac dashboard: error: --record = '/nonexistent/dir/x.csv': directory '/nonexistent/dir' does not exist"),
        # An address this machine does not have: viser would block forever trying to bind it.
        (["--host", "192.0.2.1"],
         "smrac dashboard: error: --host = '192.0.2.1': cannot be bound on this machine "
         "(Cannot assign requested address)"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args: list[str], message: str) -> None:
    result = run_app(*args)
    assert result.returncode == 2
    assert result.stderr.strip() == message
    assert "Traceback" not in result.stderr


def test_bad_scenario_is_rejected_by_argparse() -> None:
    result = run_app("--scenario", "bogus")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert "invalid choice: 'bogus'" in result.stderr


def test_parser_adds_dashboard_to_smracs_subcommands() -> None:
    parser = build_parser()
    args = parser.parse_args(["dashboard"])
    assert (args.host, args.port, args.record, args.headless, args.duration, args.scenario, args.fast) == (
        "127.0.0.1", 8080, None, False, None, None, False,
    )
    assert parser.parse_args(["run"]).command == "run"  # smrac's own subcommands stay


def test_other_subcommands_go_to_smrac(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certify"]) == 0
    assert "CQLF" in capsys.readouterr().out


def test_importing_app_does_not_import_viser() -> None:
    code = "import sys, app; import app.cli; assert 'viser' not in sys.modules, 'viser imported'"
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


@pytest.mark.parametrize(
    ("host", "warns"),
    [("127.0.0.1", False), ("localhost", False), ("::1", False), ("127.0.0.2", False),
     ("0.0.0.0", True), ("192.168.1.5", True), ("::", True)],
)
def test_non_loopback_host_warns(host: str, warns: bool) -> None:
    warning = exposure_warning(host)
    if warns:
        assert warning is not None
        assert warning.startswith(f"warning: serving on {host}: anyone")
        assert "move the arm" in warning
    else:
        assert warning is None


def test_headless_fast_prints_the_run_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dashboard", "--headless", "--duration", "0.5", "--fast"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("SMRAC run (controller paper, force: paper): 0.500 s simulated in ")
    assert "500 steps" in out
    assert "status: ok" in out


def test_headless_record_writes_every_step(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "live.csv"
    assert main(["dashboard", "--headless", "--duration", "0.25", "--fast", "--record", str(path)]) == 0
    with path.open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) - 1 == 250
    assert float(rows[-1][COL["t"]]) == pytest.approx(0.249, abs=1e-9)


#: ``python -m app`` with Ctrl-C as a terminal leaves it. A job that a shell starts in the background
#: (``cmd &`` without job control, as CI scripts do) inherits SIGINT ignored, and Python then keeps it
#: ignored: Ctrl-C could not reach such a server, and the test would say it does not stop.
AS_FROM_A_TERMINAL = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
                      "runpy.run_module('app', run_name='__main__', alter_sys=True)")


def _start_server(*extra: str) -> tuple[subprocess.Popen[str], Callable[[], str]]:
    """The dashboard in a process of its own (with faulthandler, so that SIGABRT prints every thread's
    stack), once it says where it serves; and its stderr once it has ended, read as it comes (a full pipe
    would block the server)."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-c", AS_FROM_A_TERMINAL, "--port", str(port), *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    lines: list[str] = []
    errors: list[str] = []
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("SMRAC dashboard: http://"):
                ready.set()

    def read_errors() -> None:
        assert proc.stderr is not None
        errors.extend(proc.stderr)

    threading.Thread(target=read, daemon=True).start()
    reader = threading.Thread(target=read_errors, daemon=True)
    reader.start()
    if not ready.wait(START_TIMEOUT):
        proc.kill()
        raise AssertionError(f"the dashboard did not start: {lines}")
    assert any(f"http://127.0.0.1:{port}" in line for line in lines)

    def stderr() -> str:
        reader.join(timeout=10.0)
        return "".join(errors)

    return proc, stderr


def _stacks_of(proc: subprocess.Popen[str], stderr: Callable[[], str]) -> str:
    """Every thread's stack of a server that does not stop (faulthandler on SIGABRT), and its stderr."""
    proc.send_signal(signal.SIGABRT)
    try:
        proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10.0)
    return stderr()[-6000:]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_stop_signal_stops_thread_and_server_cleanly(sig: signal.Signals, tmp_path: Path) -> None:
    record = tmp_path / "live.csv"
    proc, stderr_of = _start_server("--record", str(record))
    # The recording reaches the disk while running (flushed at least every second) ...
    try:
        poll(lambda: record.exists() and len(record.read_text().splitlines()) > 1, 10.0)
    except TimeoutError:
        proc.kill()  # a failed test must not leave its server running (one ran on for 35 min)
        raise
    rows_before = len(record.read_text().splitlines())
    proc.send_signal(sig)
    try:
        code = proc.wait(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the server did not stop within {STOP_TIMEOUT:g} s of {sig.name}; its threads:\n"
                             f"{_stacks_of(proc, stderr_of)}") from None
    stderr = stderr_of()
    assert code == 0, stderr
    assert "Traceback" not in stderr
    # ... and after the stop it is closed: a header and whole rows, none lost.
    lines = record.read_text().splitlines()
    assert lines[0] == ",".join(CSV_COLUMNS)
    assert len(lines) >= rows_before
    assert all(line.count(",") == len(CSV_COLUMNS) - 1 for line in lines[1:])


_SIGNAL_TO_A_THREAD = """
import signal, sys, threading, time
from smrac.faces import install_sigterm, wait_for_stop
signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal (AS_FROM_A_TERMINAL)
install_sigterm()
def other():
    time.sleep(0.3)  # then the signal goes to this thread, not to the main one
    signal.pthread_kill(threading.get_ident(), getattr(signal, sys.argv[1]))
threading.Thread(target=other).start()
try:
    wait_for_stop(None)
except KeyboardInterrupt:
    print("stopped")
"""


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_stop_signal_that_another_thread_receives_stops_the_wait(name: str) -> None:
    """The kernel may deliver Ctrl-C to any thread of the dashboard's process (the loop's, viser's): the
    main thread's wait answers it all the same (an Event().wait() without a timeout never did)."""
    run = subprocess.run([sys.executable, "-c", _SIGNAL_TO_A_THREAD, name], cwd=ROOT, capture_output=True,
                         text=True, timeout=STOP_TIMEOUT)
    assert run.stdout.strip() == "stopped", run.stderr


def test_python_m_app_serves_for_a_duration_then_prints_summary() -> None:
    port = free_port()
    result = run_app("--port", str(port), "--duration", "1")
    assert result.returncode == 0, result.stderr
    assert f"SMRAC dashboard: http://127.0.0.1:{port}" in result.stdout
    assert "SMRAC run (controller paper, force: the hand's spring):" in result.stdout


def test_the_terminal_says_it_compiles_with_the_time_so_far_and_when_the_loop_runs(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """``_say_when_compiled`` on a loop whose compile outlasts the 1.5 s grace: the estimate for its arm, a
    line every 10 s with the seconds so far (the clock here runs 10× fast), and the loop's start."""
    import time as real_time

    from app import cli

    class Clock:  # time.monotonic/perf_counter run 10× fast, sleep as asked
        start = real_time.monotonic()

        @staticmethod
        def monotonic() -> float:
            return Clock.start + 10.0 * (real_time.monotonic() - Clock.start)

        perf_counter = monotonic
        sleep = staticmethod(real_time.sleep)

    monkeypatch.setattr(cli, "time", Clock)

    class Loop:
        system = None  # the two-link arm: no chain
        compiling = threading.Event()
        compile_started = Clock.perf_counter()
        compile_seconds: float | None = None

    Loop.compiling.set()
    cli._say_when_compiled(Loop)
    real_time.sleep(3.0)  # 30 s on the fast clock
    Loop.compile_seconds = 31.0
    Loop.compiling.clear()
    real_time.sleep(0.5)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == ("smrac dashboard: compiling the controller (first run on this machine, about 15 s here, "
                      "30 s on a busy machine); the page already answers")
    so_far = [line for line in err if "s so far" in line]
    assert len(so_far) >= 2 and all(line.startswith("smrac dashboard: compiling, ") for line in so_far)
    assert err[-1] == "smrac dashboard: compiled in 31 s; the loop runs"


def test_a_warm_start_says_it_loads_or_that_the_loop_runs(capsys: pytest.CaptureFixture[str]) -> None:
    """A warm start is not called a first run: a load from numba's cache that outlasts the 1.5 s grace (a busy
    machine) says it loads, and one within it says that the loop runs (a newcomer saw "first run on this
    machine … compiled in 4 s" on a warm start, and nothing at all on a quick one)."""
    import time as real_time

    from app import cli
    from app.dashboard import format_compiling

    class Slow:
        system = None
        compiling = threading.Event()
        compile_started = real_time.perf_counter()
        compile_seconds: float | None = None
        from_cache: bool | None = None

    Slow.compiling.set()
    assert format_compiling(Slow).startswith("**⏳ Getting the controller ready.**")
    cli._say_when_compiled(Slow)
    real_time.sleep(2.0)  # past the grace, numba still looking
    assert capsys.readouterr().err == ""
    Slow.from_cache = True
    assert format_compiling(Slow).startswith("**⏳ Loading the compiled controller** (slow: the machine is busy).")
    real_time.sleep(0.3)
    Slow.compile_seconds = 2.4
    Slow.compiling.clear()

    def said(lines: int) -> list[str]:  # the watcher's lines, waited for (a loaded machine runs it late)
        err: list[str] = []
        deadline = real_time.monotonic() + 30.0
        while len(err) < lines and real_time.monotonic() < deadline:
            real_time.sleep(0.05)
            err += capsys.readouterr().err.splitlines()
        return err

    assert said(2) == [
        "smrac dashboard: loading the compiled controller (slow: the machine is busy); the page already answers",
        "smrac dashboard: loaded in 2 s; the loop runs"]
    assert format_compiling(Slow) is None

    class Quick:
        compiling = threading.Event()

    Quick.compiling.set()
    cli._say_when_compiled(Quick)
    real_time.sleep(0.2)
    Quick.compiling.clear()
    assert said(1) == ["smrac dashboard: the loop runs (its controller was compiled before)"]


@pytest.mark.parametrize(("arm", "estimate"), [(None, "about 15 s here, 30 s on a busy machine"),
                                               ("three_link", "about 40 s here, 90 s on a busy machine")])
def test_the_compile_estimate_is_the_arms_own(arm: str | None, estimate: str) -> None:
    """The closed forms' step compiles in about 15 s, a chain's family in about 40 s (app.dashboard's
    measurements): the estimate asks the loop's arm which it has."""
    from app.dashboard import compile_estimate
    from smrac.config import SimConfig
    from smrac.system import build

    class Loop:
        system = build(SimConfig(arm=arm, duration=0.0))

    assert compile_estimate(Loop) == estimate
