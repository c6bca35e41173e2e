"""``smrac franka`` against franka-sim: libfranka's own protocol, a simulated robot, no internet.

A session fixture starts ``smrac franka-sim``: franka-sim with the Panda of example-robot-data as its MJCF (made
from the URDF by the sim's own MuJoCo: meshes dropped, the fingers welded, a rotor inertia added, which the
controller's model is told: see ARMATURE; franka-sim compensates its gravity), on 127.0.0.1, with communication
constraints and motion limits enforced, its physics one step per state sent (``--clock lockstep``), and a push
file that the server reads at each start of torque control (zero but where a test writes one: the ``push``
fixture). The command moves the arm to the ready posture, then runs a controller by the robot's clock: the
certified one with the sim's arm pushed at F_max and the same force fed as the F/T sensor's, and the observer's
under a push of the sim's arm, which reaches the controller only through the joints (the sim's own estimate is
zero).

franka-sim pins numpy 1.26.4 and mujoco < 3.3, which this project's mujoco >= 4.1 excludes: it runs from an
interpreter of its own, ``FRANKA_SIM_PYTHON`` (a venv with ``pip install franka-sim==1.1.7``), or this one if
it imports franka_sim. Without it, or without pylibfranka, or with libfranka's fixed port 1337 taken, the
module skips, saying which.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator

import numpy as np
import pytest

from smrac.cli import main
from smrac.layout import layout

#: libfranka connects to the robot's command port 1337 only (it takes no port), so the sim must serve it.
FCI_PORT = 1337
_STARTUP_S = 120.0
#: [kg m²] the rotor inertia of the sim's joints (MuJoCo Menagerie's Panda's), which the controller's model is
#: told (``--rotor-inertia``): franka-sim's idle hold (a 4.5 kN·m/rad servo) is unstable on the bare links (at 0
#: and at 0.02 it drifts the arm at its start, q1 and q3 at ±2 rad/s, and the move home trips
#: joint_velocity_violation).
ARMATURE = float(os.environ.get("SMRAC_FRANKA_SIM_ARMATURE", "0.1"))
#: The certified Panda of the README, with the sim's rotor inertia in its model: joint 2 then needs 90.8 of its
#: 87 N·m at ā = 3 m/s², so ā = 2 (82.9 N·m, the tracking margin ē = 0.130 mm).
PANDA = (f"--arm panda --controller certified --f-max 1.5 --limit 0.1 --accel-limit 2 --brake-decel 2 "
         f"--speed-limit 0.5 --rotor-inertia {ARMATURE}")
#: [m] how far beyond the box the end-effector may go on the sim: the certificate does not cover the robot's
#: rate limit (the run says so), which changes the law's torque wherever it jumps faster than 1000 N·m/s (a
#: force step: 8.7·10³ N·m/s here, by up to 8.2 N·m). Measured with the sim's clock in lockstep: |x − x_r| up to
#: 0.38 mm against the certified 0.130, the end-effector 99.862 mm from x_d at most, the same alone and beside two
#: CPU burners (docs/franka.md).
_UNCOVERED = 5e-4
#: [N] |F̂| of the momentum observer on the sim with no push, and [m] the end-effector's distance from x_d then:
#: measured 3.4e-5 N and 0.1 µm over 3 s (the default gain, the sim's clock in lockstep, its rotor inertia told).
_STILL_FORCE = 1e-3
_STILL_EE = 1e-5


def _sim_python() -> str | None:
    given = os.environ.get("FRANKA_SIM_PYTHON")
    if given:
        return given
    probe = subprocess.run([sys.executable, "-c", "import franka_sim"], capture_output=True)
    return sys.executable if probe.returncode == 0 else None


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("", port))
        except OSError:
            return False
    return True


def _ready(proc: subprocess.Popen[bytes], log: pathlib.Path) -> bool:
    deadline = time.monotonic() + _STARTUP_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        if "ready for new client" in log.read_text(errors="replace"):
            return True
        time.sleep(0.5)
    return False


#: The push file the sim reads at each start of torque control (the session's; zero unless a test writes it).
_PUSH: list[pathlib.Path] = []
_NO_PUSH = "t,f_x,f_y,f_z\n0,0,0,0\n"


@pytest.fixture(scope="session")
def franka_sim() -> Iterator[str]:
    """``smrac franka-sim`` serving the Panda on 127.0.0.1:1337, for the session; the host to connect to."""
    pytest.importorskip("pylibfranka", reason="pylibfranka is not installed (pip install -e '.[franka]')")
    python = _sim_python()
    if python is None:
        pytest.skip("franka-sim is not installed here (it pins numpy 1.26.4 and mujoco < 3.3): set FRANKA_SIM_PYTHON")
    if not _port_free(FCI_PORT):
        pytest.skip(f"port {FCI_PORT} (libfranka's fixed command port) is taken")
    work = pathlib.Path(tempfile.mkdtemp(prefix="smrac-franka-sim-"))
    push, log = work / "push.csv", work / "server.log"
    push.write_text(_NO_PUSH)
    _PUSH.append(push)
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "smrac", "franka-sim", "--python", python, "--armature",
                                 str(ARMATURE), "--force-from", str(push)], stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        assert _ready(proc, log), log.read_text(errors="replace")[-2000:]
        yield "127.0.0.1"
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        _PUSH.clear()
        shutil.rmtree(work, ignore_errors=True)


@pytest.fixture
def push(franka_sim: str) -> Iterator[pathlib.Path]:
    """The sim's push file, for a test to write before it starts torque control; zero again after it."""
    path = _PUSH[0]
    try:
        yield path
    finally:
        path.write_text(_NO_PUSH)


def _push(path: pathlib.Path) -> None:
    """F_max along +x, then +y, then −x, a second each, then nothing."""
    path.write_text("t,f_x,f_y,f_z\n0,0,0,0\n0.5,1.5,0,0\n1.5,0,1.5,0\n2.5,-1.5,0,0\n3.5,0,0,0\n4,0,0,0\n")


def test_without_pylibfranka_the_command_says_what_to_install(monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "pylibfranka", None)  # import pylibfranka raises ImportError
    assert main(["franka", "--robot", "127.0.0.1"]) == 2
    assert capsys.readouterr().err == ("smrac: error: robot = '127.0.0.1': needs the pylibfranka package: "
                                       "pip install -e '.[franka]'\n")


@pytest.mark.slow
def test_certified_on_franka_sim_holds_the_box_under_a_push(franka_sim: str, push: pathlib.Path,
                                                            tmp_path: pathlib.Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The sim's arm pushed at F_max (x, then y, then −x) and the controller's F/T sensor reading the same force,
    both by the sim's clock from the start of torque control: the plant is the model (the rotor inertia told)
    but for MuJoCo's integrator and the robot's rate limit, which the run names as not covered."""
    force, out = tmp_path / "push.csv", tmp_path / "franka.csv"
    _push(force)
    _push(push)
    scheduling = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home",
                 *PANDA.split(), "--duration", "4", "--force-from", str(force), "--out", str(out)])
    text = capsys.readouterr()
    assert code == 0, text.err
    # libfranka raised this thread to SCHED_FIFO 99 (as root, kIgnore too): given back, or every process the
    # worker starts after (a browser) runs at real-time priority and starves the machine
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == scheduling
    lines = text.out.splitlines()
    assert lines[-1].startswith("smrac franka: done: 4 s after "), text.out
    assert [line for line in lines if "not covered: " in line and "rate limit of 1000 N·m/s" in line], text.out
    lay = layout(7, 3)
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape[0] >= 3900 and np.all(np.isfinite(rows[:, lay.columns("tau")]))
    x_d = rows[0, lay.columns("xr")]  # x_r(0) = x_d: where the robot stood
    ee, xr = rows[:, lay.columns("ee")], rows[:, lay.columns("xr")]
    assert np.abs(xr - x_d).max() > 0.02  # the push moved the admittance ...
    assert np.abs(ee - x_d).max() <= 0.1 + _UNCOVERED  # ... and the end-effector stayed in the box (L = 0.1 m)
    # no torque discontinuity: franka-sim enforces libfranka's 1000 N·m/s on what it was sent (exit 0, no reflex)


@pytest.mark.slow
def test_a_stalled_client_gets_the_reflex_and_stops_in_one_line(franka_sim: str, tmp_path: pathlib.Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "franka.csv"
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home", *PANDA.split(),
                 "--duration", "3", "--stall-at", "1", "--out", str(out)])
    text = capsys.readouterr()
    assert code == 1, text.out
    lines = text.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smrac franka: stopped: "), text.err
    assert "communication_constraints_violation" in lines[0]
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert 900 <= rows.shape[0] <= 1100  # the log up to the stall


@pytest.mark.slow
def test_the_observer_on_franka_sim_reads_no_push_while_the_arm_holds_still(franka_sim: str, tmp_path: pathlib.Path,
                                                                           capsys: pytest.CaptureFixture[str]) -> None:
    """franka-sim cannot push its arm: with the force from the momentum observer alone (q, q̇, the torque sent and
    the g(q) the sim adds, the controller's model, at the default gain), F̂ stays near zero and the end-effector
    near x_d."""
    out = tmp_path / "franka.csv"
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home", "--arm", "panda",
                 "--controller", "stiff", "--force-source", "observer", "--rotor-inertia", str(ARMATURE),
                 "--duration", "3", "--out", str(out)])
    text = capsys.readouterr()
    assert code == 0, text.err
    lay = layout(7, 3)
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    f, ee = rows[:, lay.columns("f")], rows[:, lay.columns("ee")]
    x_d = rows[0, lay.columns("xr")]
    assert rows.shape[0] >= 2900 and np.all(np.isfinite(f))
    assert np.abs(f).max() <= _STILL_FORCE
    assert np.abs(ee - x_d).max() <= _STILL_EE


#: [N] the push on the sim's end-effector (x, y, z), from the start of torque control for 2.5 s of the sim's clock.
_SIM_PUSH = (2.0, 0.0, -1.5)
#: [N] F̂ against the push on the plateau and after the release: measured 2.4e-3 N and 4.9e-5 N (two runs).
_PUSH_FORCE = 0.05


@pytest.mark.slow
def test_the_observer_reads_the_push_of_the_sims_arm_through_the_joints(franka_sim: str, push: pathlib.Path,
                                                                       tmp_path: pathlib.Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """smrac franka-sim pushes its arm (MuJoCo's xfrc_applied on the end-effector); the sim's own estimate stays
    zero, so the controller feels the push only through the momentum observer: F̂ reads the push on its plateau,
    the stiff admittance gives way along it, and once the push ends F̂ returns to zero: the plateau is judged on
    [0.8, 1.3] s, and the release 0.8 s after the push."""
    push.write_text("t,f_x,f_y,f_z\n0,{},{},{}\n2.5,0,0,0\n".format(*_SIM_PUSH))
    out = tmp_path / "franka.csv"
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home", "--arm", "panda",
                 "--controller", "stiff", "--force-source", "observer", "--rotor-inertia", str(ARMATURE),
                 "--duration", "3.5", "--out", str(out)])
    text = capsys.readouterr()
    assert code == 0, text.err
    lay = layout(7, 3)
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    t, f, ee = rows[:, 0], rows[:, lay.columns("f")], rows[:, lay.columns("ee")]
    x_d = rows[0, lay.columns("xr")]
    assert rows.shape[0] >= 3400 and np.all(np.isfinite(f))
    plateau = (t >= 0.8) & (t <= 1.3)
    assert np.abs(f[plateau] - np.array(_SIM_PUSH)).max() <= _PUSH_FORCE
    moved = ee[plateau][-1] - x_d
    assert moved[0] > 5e-3 and moved[2] < -3e-3  # the admittance gave way along the push, as F̂ told it
    assert np.abs(f[t >= 3.3]).max() <= _PUSH_FORCE  # released: F̂ back to zero
