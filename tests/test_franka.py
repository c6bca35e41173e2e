"""``smrac franka`` against franka-sim: libfranka's own protocol, a simulated robot, no internet.

A session fixture starts franka-sim (``python -m franka_sim.run_server``) with the Panda of example-robot-data
as its MJCF (made from the URDF by the sim's own MuJoCo: meshes dropped, the fingers welded, a rotor inertia added: see
ARMATURE; franka-sim compensates its gravity), with communication constraints and motion limits enforced.
The command moves the arm to the ready posture, then runs the certified controller for 4 s
by the robot's clock under a recorded push at F_max, fed as the F/T sensor's (franka-sim cannot push its arm).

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
PANDA = ("--arm panda --controller certified --f-max 1.5 --limit 0.1 --accel-limit 3 --brake-decel 3 "
         "--speed-limit 0.5")
#: [kg m²] the rotor inertia the sim's joints get (MuJoCo Menagerie's Panda's), which the controller's model lacks:
#: franka-sim's idle hold (a 4.5 kN·m/rad servo) is unstable on the bare links (at 0 and at 0.02 it drifts the arm
#: at its start, q1 and q3 at ±2 rad/s, and the move home trips joint_velocity_violation).
ARMATURE = float(os.environ.get("SMRAC_FRANKA_SIM_ARMATURE", "0.1"))
#: [m] how far beyond the box the end-effector may go here: the certificate's margin (0.16 mm) is derived for the
#: model's plant, and this robot has the undeclared rotor inertia above and franka-sim's clock (0.10-0.59 mm out
#: measured in four runs on a loaded 2-core machine). A robot the certificate covers holds the box itself.
_UNDECLARED = 1e-3
#: [N] |F̂| of the momentum observer on the sim with no push, and [m] the end-effector's distance from x_d then, at
#: K_O = _SIM_GAIN: measured 2.5e-4 N and 0.6 µm over 3 s.
_STILL_FORCE = 1e-2
_STILL_EE = 1e-5
#: [1/s] the observer's gain on franka-sim. At the default 50 1/s the loop (F̂, the admittance, the arm) diverges
#: there (joint_velocity_violation at 0.3-0.5 s): the sim's physics often advances two 1 ms steps between the states
#: it publishes while libfranka's duration says 1 ms, and the observer reads the net torque itself as a force
#: along the motion (docs/franka.md, "The momentum observer"). At 10 1/s it holds.
_SIM_GAIN = 10.0
#: The MJCF made by the sim's interpreter (its MuJoCo reads what it writes).
_MJCF_SCRIPT = """
import sys, xml.etree.ElementTree as ET, mujoco
urdf, out = sys.argv[1], sys.argv[2]
root = ET.parse(urdf).getroot()
for link in root.findall("link"):
    for e in link.findall("visual") + link.findall("collision"):
        link.remove(e)
keep = {f"panda_joint{i}" for i in range(1, 8)}
for joint in root.findall("joint"):
    if joint.get("type") != "fixed" and joint.get("name") not in keep:
        joint.set("type", "fixed")
        for e in joint.findall("mimic") + joint.findall("limit") + joint.findall("axis"):
            joint.remove(e)
spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
spec.compiler.fusestatic = False
for j in spec.joints:
    j.armature = float(sys.argv[3])
spec.compile()
open(out, "w").write(spec.to_xml())
"""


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


@pytest.fixture(scope="session")
def franka_sim() -> Iterator[str]:
    """franka-sim serving the Panda on 127.0.0.1:1337, for the session; the host to connect to."""
    pytest.importorskip("pylibfranka", reason="pylibfranka is not installed (pip install -e '.[franka]')")
    python = _sim_python()
    if python is None:
        pytest.skip("franka-sim is not installed here (it pins numpy 1.26.4 and mujoco < 3.3): set FRANKA_SIM_PYTHON")
    if not _port_free(FCI_PORT):
        pytest.skip(f"port {FCI_PORT} (libfranka's fixed command port) is taken")
    from smrac.robot.catalog import resolve_arm

    work = pathlib.Path(tempfile.mkdtemp(prefix="smrac-franka-sim-"))
    mjcf, log = work / "panda.xml", work / "server.log"
    made = subprocess.run([python, "-c", _MJCF_SCRIPT, str(resolve_arm("panda").urdf), str(mjcf), str(ARMATURE)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    env = {**os.environ, "FR3_MJCF": str(mjcf)}
    with open(log, "wb") as out:
        proc = subprocess.Popen([python, "-m", "franka_sim.run_server", "--no-gripper", "--enforce-comm-constraints",
                                 "--enforce-motion-limits"], stdout=out, stderr=subprocess.STDOUT, env=env,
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
        shutil.rmtree(work, ignore_errors=True)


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
def test_certified_on_franka_sim_holds_the_box_under_a_push(franka_sim: str, tmp_path: pathlib.Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    force, out = tmp_path / "push.csv", tmp_path / "franka.csv"
    _push(force)
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home",
                 *PANDA.split(), "--duration", "4", "--force-from", str(force), "--out", str(out)])
    text = capsys.readouterr()
    assert code == 0, text.err
    assert text.out.startswith("smrac franka: done: 4 s after "), text.out
    lay = layout(7, 3)
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape[0] >= 3900 and np.all(np.isfinite(rows[:, lay.columns("tau")]))
    x_d = rows[0, lay.columns("xr")]  # x_r(0) = x_d: where the robot stood
    ee, xr = rows[:, lay.columns("ee")], rows[:, lay.columns("xr")]
    assert np.abs(xr - x_d).max() > 0.02  # the push moved the admittance ...
    assert np.abs(ee - x_d).max() <= 0.1 + _UNDECLARED  # ... and the end-effector stayed in the box (L = 0.1 m)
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
    the g(q) the sim adds, the controller's model), F̂ stays near zero and the end-effector near x_d (at _SIM_GAIN:
    see there why not at the default gain)."""
    out = tmp_path / "franka.csv"
    code = main(["franka", "--robot", franka_sim, "--ignore-realtime", "--move-home", "--arm", "panda",
                 "--controller", "stiff", "--force-source", "observer", "--observer-gain", str(_SIM_GAIN),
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
