"""``smrac identify``: a payload's mass and centre of mass from a run's log (smrac.identify), and the known tool
(``--tool-mass``, ``--tool-com``) that puts an estimate into the controller's model.

Oracles: the payload the plant was given (our RK4 of the URDF's chain, and MuJoCo's own model of the URDF with
the payload as a body of its own, which computes its dynamics independently); a model that carries the estimate,
on which the same log shows no payload; and the lumping of a tool and of a payload, one copy, giving the same
arrays (the parallel-axis theorem's closed form).
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from smrac.cli import main
from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.identify import identify_payload
from smrac.system import build

#: The payload the plant carries: 0.5 kg, 2, −1, 5 cm off the Panda's tool centre point.
MASS, COM = 0.5, (0.02, -0.01, 0.05)
#: [kg], [m] the estimate against it under the excitation: measured 3.7e-5 kg and 0.35 mm (c_z, the component
#: that only the accelerations excite; c_x, c_y to 0.02 mm).
TOL_MASS, TOL_COM = 1e-3, 1e-3


def _excitation(path: pathlib.Path) -> pathlib.Path:
    """Seeded pushes of up to 1.2 N per axis, held 0.25 s each, for 6 s: the compliant Panda moves at about 1 m/s²."""
    t = np.arange(0.0, 6.0, 0.25)
    f = np.random.default_rng(0).uniform(-1.2, 1.2, size=(t.size, 3))
    f[-1] = 0.0
    np.savetxt(path, np.column_stack([t, f]), delimiter=",", header="t,f_x,f_y,f_z", comments="")
    return path


def _log(tmp_path: pathlib.Path, *extra: str) -> pathlib.Path:
    out = tmp_path / "log.csv"
    assert main(["run", "--arm", "panda", "--controller", "compliant", "--payload", str(MASS), "--payload-com",
                 *map(str, COM), "--force-from", str(_excitation(tmp_path / "push.csv")), "--out", str(out),
                 "--json", *extra]) == 0
    return out


def _identify(log: pathlib.Path, capsys: pytest.CaptureFixture[str], *extra: str) -> dict:
    capsys.readouterr()
    assert main(["identify", "--from", str(log), "--arm", "panda", "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("plant", ["smrac", "mujoco"])
def test_the_payload_the_plant_carries_is_found(plant: str, tmp_path: pathlib.Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    r = _identify(_log(tmp_path, "--plant", plant), capsys)
    assert r["unseen"] == [] and r["rows"] > 5000
    assert abs(r["mass"] - MASS) <= TOL_MASS
    np.testing.assert_allclose(r["com"], COM, atol=TOL_COM)
    assert r["explained"] > 0.999
    assert r["flags"].startswith("--tool-mass 0.5 --tool-com ")


def test_a_model_that_carries_the_estimate_shows_no_payload(tmp_path: pathlib.Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The flags identify prints, given to the run's controller and to identify: the same log's payload is the
    tool's, and what is left is nothing but the estimate's own error."""
    log = _log(tmp_path)
    flags = _identify(log, capsys)["flags"].split()
    left = _identify(log, capsys, *flags)
    assert abs(left["mass"]) <= TOL_MASS
    assert left["flags"].split()[:2] == flags[:2] or abs(float(left["flags"].split()[1]) - float(flags[1])) <= TOL_MASS


def test_at_rest_the_centre_of_mass_along_gravity_is_not_seen(tmp_path: pathlib.Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """With no push the arm holds still, and gravity alone cannot tell where along itself the mass sits: the
    tool centre point's z points down, so c_z is not estimated (its estimate was 88 mm off), and said so."""
    out = tmp_path / "rest.csv"
    assert main(["run", "--arm", "panda", "--controller", "compliant", "--payload", str(MASS), "--payload-com",
                 *map(str, COM), "--scenario", "off", "--duration", "1", "--out", str(out), "--json"]) == 0
    r = _identify(out, capsys)
    assert r["unseen"] == ["z"] and r["com"][2] == 0.0
    assert abs(r["mass"] - MASS) <= TOL_MASS
    # c_x, c_y estimated as if c_z were 0: off by about the end-effector's tilt times c_z (0.8 mm measured)
    np.testing.assert_allclose(r["com"][:2], COM[:2], atol=2e-3)


def test_a_tool_and_a_payload_are_lumped_by_one_rule() -> None:
    """A tool (in the model and the plant) and a payload (in the plant) of the same mass and place give the same
    plant arrays; the tool's model arrays are those too; and the lumped body's mass, first moment and inertia
    about the last joint's origin are the body's plus the point's (the parallel-axis theorem)."""
    plain = build(SimConfig(arm="panda", controller="compliant", duration=0.01))
    tool = build(SimConfig(arm="panda", controller="compliant", tool_mass=MASS, tool_com=COM, duration=0.01))
    payload = build(SimConfig(arm="panda", controller="compliant", payload=MASS, payload_com=COM, duration=0.01))
    assert tool.arm.arrays is not None and payload.arm.arrays is not None and plain.arm.arrays is not None
    for k in (4, 5, 6):
        np.testing.assert_array_equal(tool.arm.arrays[1][k], payload.arm.arrays[1][k])
        np.testing.assert_array_equal(tool.arm.arrays[0][k], payload.arm.arrays[1][k])
        np.testing.assert_array_equal(plain.arm.arrays[0][k], payload.arm.arrays[0][k])
    chain = plain.arm.chain
    assert chain is not None
    point = chain.ee_p + chain.ee_R @ np.array(COM)
    m0, c0, i0 = chain.mass[-1], chain.com[-1], chain.inertia[-1]
    m1, c1, i1 = tool.arm.arrays[0][4][-1], tool.arm.arrays[0][5][-1], tool.arm.arrays[0][6][-1]
    assert m1 == pytest.approx(m0 + MASS)
    np.testing.assert_allclose(m1 * c1, m0 * c0 + MASS * point, atol=1e-14)

    def about_origin(m: float, c: np.ndarray, i: np.ndarray) -> np.ndarray:
        return i + m * (c @ c * np.eye(3) - np.outer(c, c))

    np.testing.assert_allclose(about_origin(m1, c1, i1),
                               about_origin(m0, c0, i0) + MASS * (point @ point * np.eye(3) - np.outer(point, point)),
                               atol=1e-12)


@pytest.mark.parametrize(("argv", "line"), [
    (["run", "--tool-mass", "0.5"], "tool_mass = 0.5: the built-in two-link's closed forms carry no tool"),
    (["run", "--arm", "panda", "--tool-mass", "-1"], "tool_mass = -1.0: must be >= 0"),
    (["run", "--rotor-inertia", "0.1"], "rotor_inertia = 0.1: the built-in two-link's closed forms carry no rotor"),
    (["run", "--arm", "panda", "--rotor-inertia", "-0.1"], "rotor_inertia = -0.1: must be >= 0"),
    (["run", "--arm", "panda", "--tool-mass", "1", "--tool-com", "0", "0", "3"],
     "tool_com = (0.0, 0.0, 3.0): lies 3 m from the end-effector"),
    (["identify", "--from", "nope.csv", "--arm", "panda"], "from = 'nope.csv': cannot be read as a run's CSV"),
    (["identify", "--from", "README.md"], "arm = None: identify needs the arm as a chain"),
])
def test_bad_input_is_one_line(argv: list[str], line: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, "--duration", "0.01"] if argv[0] == "run" else argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and line in err, err


def test_a_log_of_another_arm_or_too_short_is_refused(tmp_path: pathlib.Path) -> None:
    from smrac.identify import read_log

    system = build(SimConfig(arm="panda", controller="compliant", duration=0.01))
    other = tmp_path / "three.csv"
    assert main(["run", "--arm", "three_link", "--duration", "0.05", "--out", str(other)]) == 0
    with pytest.raises(ConfigError, match="has no column q4"):
        read_log(other, system)
    t = np.arange(5) * system.model.dt
    with pytest.raises(ConfigError, match="rows: a fit needs 20 or more"):
        identify_payload(system, t, np.zeros((5, 7)), np.zeros((5, 7)), np.zeros((5, 3)))
