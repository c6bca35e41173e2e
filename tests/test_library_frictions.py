"""What a newcomer to the library found (issue 28): four frictions, each fixed and held here.

1. A ForceTable whose last row pushes is refused (that row was never applied: the force is zero after the
   last row), in one line naming the row and its force; a table closed by a zero row pushes as written.
2. ``constant_force`` takes (f_x, f_y) or (f_x, f_y, f_z); f_z on a planar arm is refused. Oracle for the
   Panda's z push: the fixed compliant admittance Δ̈ = −K Δ − D Δ̇ + F (unit mass) has the closed-form step
   response Δ(t) = F/K (1 − (r₂ e^{r₁t} − r₁ e^{r₂t}) / (r₂ − r₁)), r₁,₂ the roots of s² + D s + K; the
   end-effector follows x_d + Δ, so it settles at Δ = F/K along z.
3. ``SimConfig(arm=...)`` brings the arm's catalogued x_d and L (what the command line did on its own),
   unless the caller gives them.
4. ``examples/04_panda_custom_force.py`` runs.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from smrac import cli
from smrac.cli import build_parser, config_from_args
from smrac.config import DEFAULT_LIMIT, DEFAULT_X_D, SimConfig
from smrac.errors import ConfigError
from smrac.forces import ForceTable
from smrac.robot.catalog import arm_box, resolve_arm
from smrac.sim import run
from smrac.system import build

REPO = pathlib.Path(__file__).resolve().parent.parent


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code or 0)


# --- 1. a table's last row ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("t", "f", "message"), [
    ([0.0], [[5.0, 0.0]], "row 1 (t = 0 s), the last, has force (5, 0) N"),
    ([0.0, 1.0, 2.5], [[1.0, 2.0], [0.0, 0.0], [0.0, -3.0]], "row 3 (t = 2.5 s), the last, has force (0, -3) N"),
    ([0.0, 0.5], [[0.0, 0.0, 0.0], [0.0, 0.0, 4.0]], "row 2 (t = 0.5 s), the last, has force (0, 0, 4) N"),
])
def test_a_table_whose_last_row_pushes_is_refused(t: list[float], f: list[list[float]], message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        ForceTable(np.array(t), np.array(f), "push.csv")
    assert str(caught.value) == (f"force-from = 'push.csv': {message}, which is never applied (the force is zero "
                                 "after the last row): end the table with a zero row at the time the push ends")


def test_a_one_row_push_file_is_refused_in_one_line(tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The newcomer's file, ``0, 5, 0``: it did nothing at all before; now it says why and what to write."""
    path = tmp_path / "push.csv"
    path.write_text("t,f_x,f_y\n0,5,0\n", encoding="ascii")
    out = tmp_path / "never.csv"
    assert _main(["run", "--force-from", str(path), "--duration", "1", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == (f"smrac: error: force-from = {str(path)!r}: row 1 (t = 0 s), the last, has force "
                            "(5, 0) N, which is never applied (the force is zero after the last row): end the "
                            "table with a zero row at the time the push ends\n")
    assert captured.out == "" and not out.exists()


def test_a_push_closed_by_a_zero_row_pushes_until_it(tmp_path: pathlib.Path) -> None:
    """``0,5,0`` then ``0.3,0,0``: F = (5, 0) N on each step that starts before 0.3 s, zero after (the zero-order
    hold written out by hand), and the fixed compliant admittance moves as its closed form says."""
    path = tmp_path / "push.csv"
    path.write_text("t,f_x,f_y\n0,5,0\n0.3,0,0\n", encoding="ascii")
    out = tmp_path / "run.csv"
    assert _main(["run", "--force-from", str(path), "--controller", "compliant", "--duration", "0.6",
                  "--out", str(out), "--json"]) == 0
    from smrac.layout import COL

    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape[0] == 600 and np.all(np.isfinite(rows[:, [COL["t"], COL["f_x"], COL["d1_x"]]]))
    on = rows[:, COL["t"]] < 0.3 - 1e-9
    assert on.sum() == 300
    np.testing.assert_array_equal(rows[on][:, [COL["f_x"], COL["f_y"]]], np.broadcast_to([5.0, 0.0], (300, 2)))
    np.testing.assert_array_equal(rows[~on][:, [COL["f_x"], COL["f_y"]]], 0.0)
    # Δ_1 after the push (logged at the start of each step): the compliant model's step response at 0.3 s
    d1_end = _step_response(5.0, 0.3)
    assert rows[on][-1, COL["d1_x"]] == pytest.approx(_step_response(5.0, 0.299), rel=_TOL_RK4)
    assert d1_end > 0.05  # the push did move it: 5 N for 0.3 s is 6 cm of admittance
    assert rows[~on][0, COL["d1_x"]] == pytest.approx(d1_end, rel=_TOL_RK4)


# --- the compliant admittance's closed form (items 1 and 2) --------------------------------------------------

#: The fixed compliant model (controller "compliant"): unit mass, D = 9 N s/m, K = 5 N/m.
_K, _D = 5.0, 9.0
#: RK4 at dt = 1 ms against the exact step response: its error is O(dt⁴) ≈ 1e-12 relative; room for rounding.
_TOL_RK4 = 1e-8


def _step_response(F: float, t: float) -> float:
    """Δ(t) [m] of Δ̈ = −K Δ − D Δ̇ + F from rest, F held from t = 0."""
    disc = math.sqrt(_D * _D - 4.0 * _K)
    r1, r2 = (-_D + disc) / 2.0, (-_D - disc) / 2.0
    return F / _K * (1.0 - (r2 * math.exp(r1 * t) - r1 * math.exp(r2 * t)) / (r2 - r1))


def _not_hand(columns: dict[str, int]) -> list[int]:
    """The log's columns but the hand's (NaN when no hand is coupled)."""
    return [k for name, k in columns.items() if not name.startswith("hand")]


# --- 2. constant_force along z -------------------------------------------------------------------------------


def test_a_constant_f_z_on_a_planar_arm_is_refused_in_one_line() -> None:
    with pytest.raises(ConfigError) as caught:
        SimConfig(force="constant", constant_force=(1.0, 2.0, 3.0))
    assert str(caught.value) == ("constant_force = (1.0, 2.0, 3.0): has f_z = 3 N, and this arm's task has no z "
                                 "axis (2 task axes): give (f_x, f_y) or make f_z 0")
    with pytest.raises(ConfigError, match=r"^constant_force = \(1, 2, 3, 4\): must be 2 or 3 numbers$"):
        SimConfig(force="constant", constant_force=(1, 2, 3, 4))
    with pytest.raises(ConfigError, match=r"^constant_force = \(0.0, 0.0, 25.0\): exceeds f_max = 20.0 N"):
        SimConfig(arm="panda", force="constant", constant_force=(0.0, 0.0, 25.0))  # the norm counts f_z


def test_a_zero_f_z_is_the_planar_push_bit_for_bit() -> None:
    """(f_x, f_y, 0) on the two-link is (f_x, f_y): the same run, every row."""
    results = [run(build(SimConfig(force="constant", constant_force=force, step_time=0.05, duration=0.2)))
               for force in ((3.0, -4.0), (3.0, -4.0, 0.0))]
    runs = [r.log for r in results]
    assert runs[0].shape[0] == 200 and np.all(np.isfinite(runs[0][:, _not_hand(results[0].system.layout.COL)]))
    np.testing.assert_array_equal(runs[0], runs[1])


#: [m] the Panda's end-effector against the admittance's x_r at rest: the PD's steady error under a 0.5 N
#: push, far below a millimetre (4.9e-5 m at most during the transient, measured).
_TOL_TRACK = 1e-5


def test_the_panda_pushed_along_z_settles_at_f_over_k(panda: None) -> None:
    """F = (0, 0, 0.5) N from t0 = 0.5 s on the compliant controller: Δ_z follows the closed-form step response
    at every step, Δ_x = Δ_y = 0, and the end-effector settles at x_d + F/K along z."""
    F, t0 = 0.5, 0.5
    config = SimConfig(arm="panda", controller="compliant", force="constant", constant_force=(0.0, 0.0, F),
                       step_time=t0, duration=12.0)
    system = build(config)
    result = run(system)
    assert result.summary.status == "ok"
    C = system.layout.COL
    log = result.log
    t = log[:, C["t"]]
    assert log.shape[0] == 12000 and np.all(np.isfinite(log[:, _not_hand(C)]))
    np.testing.assert_array_equal(log[:, C["f_z"]], np.where(t >= t0 - 1e-9, F, 0.0))
    np.testing.assert_array_equal(log[:, [C["f_x"], C["f_y"], C["d1_x"], C["d1_y"]]], 0.0)
    expected = np.array([_step_response(F, max(v - t0, 0.0)) for v in t])
    np.testing.assert_allclose(log[:, C["d1_z"]], expected, rtol=_TOL_RK4, atol=1e-12)
    assert expected[-1] == pytest.approx(F / _K, rel=2e-3)  # settled: e^{r₁ 11.5 s} ≈ 1e-3 of F/K is left
    offset = log[-1, [C["ee_x"], C["ee_y"], C["ee_z"]]] - np.asarray(config.x_d)
    np.testing.assert_allclose(offset, [0.0, 0.0, expected[-1]], rtol=0.0, atol=_TOL_TRACK)


# --- 3. SimConfig(arm=...) brings the arm's own x_d and L ------------------------------------------------------


@pytest.fixture
def panda() -> None:
    try:
        resolve_arm("panda")
    except ConfigError as exc:  # the robots extra is not installed
        pytest.skip(str(exc))


@pytest.mark.parametrize("name", ["two_link", "three_link", "panda"])
def test_a_named_arm_brings_its_box_and_reaches_its_x_d(name: str, request: pytest.FixtureRequest) -> None:
    """The library's SimConfig(arm=name) is the command line's ``--arm name``, and the arm's end-effector starts
    at that x_d (forward kinematics at the built System's initial q)."""
    if name == "panda":
        request.getfixturevalue("panda")
    config = SimConfig(arm=name)
    x_d, limit = arm_box(name)
    assert (config.x_d, config.limit) == (x_d, DEFAULT_LIMIT if limit is None else limit)
    assert config_from_args(build_parser().parse_args(["run", "--arm", name])) == config
    result = run(build(dataclasses.replace(config, force="off", duration=0.001)))
    ee = result.log[0, result.system.layout.columns("ee")]
    np.testing.assert_allclose(ee, config.x_d, rtol=0.0, atol=1e-9)


def test_what_the_caller_gives_is_kept(panda: None) -> None:
    config = SimConfig(arm="panda", x_d=(0.4, 0.1, 0.5), limit=0.1)
    assert (config.x_d, config.limit) == ((0.4, 0.1, 0.5), 0.1)
    assert SimConfig(arm="three_link", limit=0.2).x_d == arm_box("three_link")[0]
    assert (SimConfig().x_d, SimConfig().limit) == (DEFAULT_X_D, DEFAULT_LIMIT)
    mine = SimConfig(urdf=str(REPO / "urdf" / "two_link.urdf"))  # a URDF of one's own: the defaults
    assert (mine.x_d, mine.limit) == (DEFAULT_X_D, DEFAULT_LIMIT)
    assert dataclasses.replace(config, arm="three_link", x_d=None, limit=None).limit == arm_box("three_link")[1]


def test_an_unknown_arm_is_refused_where_it_is_named() -> None:
    with pytest.raises(ConfigError) as caught:
        SimConfig(arm="scara")
    assert str(caught.value) == "arm = 'scara': is not a known arm (known: two_link, three_link, pr_arm, panda)"


# --- 4. the example ------------------------------------------------------------------------------------------


def test_the_panda_example_runs(panda: None) -> None:
    """examples/04_panda_custom_force.py as a user runs it: its own process, exit 0, the push inside L."""
    proc = subprocess.run([sys.executable, str(REPO / "examples" / "04_panda_custom_force.py")], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.splitlines()[-1]
    assert last.startswith("status ok;") and last.endswith("violation of L 0.00 mm"), proc.stdout
