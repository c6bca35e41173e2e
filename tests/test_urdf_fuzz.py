"""A seeded fuzz of generated URDFs (issue 25): every element and every attribute of a small arm is mutated
(missing, NaN, negative, huge, zero, empty, not a number, duplicated) and its joints made cyclic, and each
file must give a run or a one-line refusal (ConfigError; ``smrac run`` exits 2), never a traceback or a hang.

Most files go through the library in process (the readers, build, a few steps); a handful through the real
command line. The counts are recorded as the test's properties (``--junitxml`` shows them) and printed.
"""

from __future__ import annotations

import contextlib
import copy
import pathlib
import random
import signal
import subprocess
import sys
from collections.abc import Iterator
from xml.etree import ElementTree

import numpy as np
import pytest

from smrac.chain_setup import home_posture
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.robot import load_chain
from smrac.robot.dynamics import forward_kinematics
from smrac.sim import run
from smrac.system import build

_SEED = 25
_HANG = 10.0  # [s] a file the library has not answered by then hangs (a loop was walked forever)
_COMPILE = 600.0  # [s] the step's cold compile, on a loaded machine
_CLI_FILES = 2  # files also run through `smrac run` (each a cold process: 5-10 s)
_EE = "tip"  # the arm's end-effector: link2 branches into the finger and the tip
_KINDS = ("missing", "nan", "negative", "huge", "zero", "empty", "text")
_VALUES = {"nan": "nan", "huge": "1e300", "zero": "0", "empty": "", "text": "abc"}

_BASE = """<robot name="fuzz">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/><dynamics damping="0.1" friction="0.01"/></joint>
  <link name="link1"><inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="30" velocity="5"/></joint>
  <link name="link2"><inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial></link>
  <joint name="finger_joint" type="prismatic"><parent link="link2"/><child link="finger"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="5" velocity="1"/></joint>
  <link name="finger"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0"
    izz="1e-4"/></inertial></link>
  <joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
  <link name="tip"/>
</robot>"""


@contextlib.contextmanager
def _within(seconds: float) -> Iterator[None]:
    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"hangs: still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _mutants(rng: random.Random) -> list[tuple[str, str]]:
    """(what was done, the URDF's text): every element missing or duplicated, every attribute given one
    kind drawn from _KINDS, and the joints made cyclic."""
    base = ElementTree.fromstring(_BASE)
    paths = [(i, e) for i, e in enumerate(base.iter()) if e is not base]
    out: list[tuple[str, str]] = []

    def emit(what: str, root: ElementTree.Element) -> None:
        out.append((what, ElementTree.tostring(root, encoding="unicode")))

    for index, element in paths:
        for kind in ("missing", "duplicated"):
            root = copy.deepcopy(base)
            target = list(root.iter())[index]
            parent = next(p for p in root.iter() if target in list(p))
            if kind == "missing":
                parent.remove(target)
            else:
                parent.append(copy.deepcopy(target))
            emit(f"<{element.tag}> #{index} {kind}", root)
        for attribute, value in element.attrib.items():
            kind = rng.choice(_KINDS)
            root = copy.deepcopy(base)
            target = list(root.iter())[index]
            if kind == "missing":
                del target.attrib[attribute]
            elif kind == "negative":
                target.set(attribute, " ".join(f"-{w}" if w.replace(".", "").isdigit() else "-1"
                                               for w in (value.split() or ["1"])))
            else:
                target.set(attribute, " ".join([_VALUES[kind]] * max(1, len(value.split()))))
            emit(f"<{element.tag} {attribute}> #{index} {kind}", root)
    joints = {e.get("name"): e for e in base.iter("joint")}
    for name in joints:  # cyclic: each joint's child made its parent, the base, or a link above it
        for child in ("base", "link1", joints[name].findtext("parent") or "", "link2"):
            root = copy.deepcopy(base)
            joint = next(e for e in root.iter("joint") if e.get("name") == name)
            parent = joint.find("parent")
            if parent is None or joint.find("child") is None or child == parent.get("link"):
                continue
            joint.find("child").set("link", child)  # type: ignore[union-attr]
            emit(f"joint {name} cyclic to {child}", root)
    for a, b in (("tip", "link1"), ("link2", "link2"), ("tip", "tip")):  # an extra joint closing a loop
        root = copy.deepcopy(base)
        extra = ElementTree.SubElement(root, "joint", name="loop", type="fixed")
        ElementTree.SubElement(extra, "parent", link=a)
        ElementTree.SubElement(extra, "child", link=b)
        emit(f"loop joint {a} -> {b}", root)
    root = copy.deepcopy(base)  # the case: a loop ee <-> a beside the root
    for a, b in (("ee", "a"), ("a", "ee")):
        ElementTree.SubElement(root, "link", name=a)
        extra = ElementTree.SubElement(root, "joint", name=f"{a}_{b}", type="revolute")
        ElementTree.SubElement(extra, "parent", link=a)
        ElementTree.SubElement(extra, "child", link=b)
    emit("loop ee <-> a beside the root", root)
    return out


def _x_d(path: pathlib.Path) -> tuple[float, ...]:
    """The end-effector's point at the arm's home posture (a run starts there); (0.6, 0.3) when unread."""
    try:
        chain = load_chain(path, _EE)
    except ConfigError:
        return (0.6, 0.3)
    p, _ = forward_kinematics(chain, home_posture(SimConfig(), chain))
    planar = bool(np.all(np.abs(chain.axis[chain.jtype == 0] - (0, 0, 1)) < 1e-12)) and chain.n == 2
    return (float(p[0]), float(p[1])) if planar else tuple(float(v) for v in p)


def _outcome(path: pathlib.Path, hang: float = _HANG) -> str:
    """"ran" or "refused", in process; anything else fails the test."""
    with _within(hang):
        x_d = _x_d(path)
        try:
            system = build(SimConfig(urdf=str(path), ee_frame=_EE, x_d=x_d, limit=0.02, duration=0.004))
            run(system, raise_on_failure=False)
        except ConfigError as exc:
            message = str(exc)
            assert "\n" not in message and len(message) < 300 + len(str(path)), message
            return "refused"
    return "ran"


def test_generated_urdfs_run_or_are_refused_in_one_line(tmp_path: pathlib.Path,
                                                        record_property: pytest.RecordProperty) -> None:
    base = tmp_path / "base.urdf"
    base.write_text(_BASE, encoding="utf-8")
    assert _outcome(base, _COMPILE) == "ran"  # the compile (or the cache's load) first, outside the hang limit
    mutants = _mutants(random.Random(_SEED))
    counts = {"generated": len(mutants), "refused": 0, "ran": 0, "tracebacks": 0, "hangs": 0}
    failures: list[str] = []
    paths: dict[str, list[pathlib.Path]] = {"ran": [], "refused": []}
    for k, (what, text) in enumerate(mutants):
        path = tmp_path / f"m{k:03d}.urdf"
        path.write_text(text, encoding="utf-8")
        try:
            outcome = _outcome(path)
        except TimeoutError:
            counts["hangs"] += 1
            failures.append(f"{what}: hangs")
            continue
        except Exception as exc:  # every other exception is the failure being counted
            counts["tracebacks"] += 1
            failures.append(f"{what}: {type(exc).__name__}: {str(exc)[:200]}")
            continue
        counts[outcome] += 1
        paths[outcome].append(path)
    # a handful through the real command line: exit 0, or exit 2 with one line and no traceback
    rng = random.Random(_SEED)
    chosen = rng.sample(paths["ran"], min(1, len(paths["ran"]))) + rng.sample(
        paths["refused"], min(_CLI_FILES - 1, len(paths["refused"])))
    for path in chosen:
        x_d = _x_d(path)
        command = [sys.executable, "-m", "smrac", "run", "--urdf", str(path), "--ee-frame", _EE, "--duration", "0.004",
                   "--limit", "0.02", "--x-d", *(f"{v:.17g}" for v in x_d)]
        done = subprocess.run(command, capture_output=True, text=True, timeout=120)
        expected = 0 if path in paths["ran"] else 2
        lines = done.stderr.strip().splitlines()
        if done.returncode != expected or "Traceback" in done.stderr or (expected == 2 and len(lines) != 1):
            failures.append(f"{path.name} via the CLI: exit {done.returncode}, stderr {done.stderr[-300:]!r}")
    for key, value in counts.items():
        record_property(key, value)
    print(f"URDF fuzz (seed {_SEED}): {counts}")  # the counts the closing note quotes
    assert not failures, "\n".join(failures)
    assert counts["refused"] + counts["ran"] == counts["generated"]
    assert counts["ran"] >= 10 and counts["refused"] >= 40  # both outcomes are exercised
