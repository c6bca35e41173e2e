"""The suite's short copy of benchmarks/brute_force.py (issue 24, item 5): what the skeptic did, on every arm.

For each arm (the built-in two-link, the three-link, the Panda, the planar four-link of
benchmarks/data/four_link.urdf and the prismatic-revolute pr_arm) the first two configurations of the benchmark's
seeded stream that the certificate accepts, from a known start, are each run for 20 s at F_max under each of the
benchmark's three forces (bang-bang, a slide along the box's base-facing wall, a steady rotation), on plants at the
corners of the declared set (between the two configurations, every corner). Run by run: the end-effector stays in
the box, the commanded torque within τ_max, the tracking error |x_k − x_r,k+1| within the certificate's derived
margin ē, and the run does not stop singular. A safety stop (the joint-range or the torque monitor) is allowed, and
its status must say so: the figures up to it must hold all the same, so the stop is the first and only thing the
run did wrong. """

from __future__ import annotations

import pytest

from benchmarks.brute_force import ARMS, EE_TOLERANCE, FORCES, RATIO_TOLERANCE, RunRecord, certify, run_one

SEED = 2
DURATION = 20.0  # [s] per run
#: Per arm, two configurations of the stream at SEED that the certificate accepted when this was written (a
#: refusal costs 1–10 s on a chain, so the test does not walk the stream from its start). One that is refused
#: now is replaced by the next certified one after the second, within TRIES more draws.
CONFIGS = {"two_link": (0, 1), "three_link": (1, 4), "panda": (2, 5), "four_link": (20, 130), "pr_arm": (5, 6)}
TRIES = 6  # draws per arm beyond CONFIGS before the test gives up: it then tests too little, and says so


def _runs(arm: str) -> tuple[int, list[RunRecord]]:
    """(certified configurations, their runs): runs 0–2 of the first, 1–3 of the second (run k is at corner
    k mod 4 of the plant set; consecutive runs take the three forces in turn)."""
    certified, records = 0, []
    for config in (*CONFIGS[arm], *range(CONFIGS[arm][1] + 1, CONFIGS[arm][1] + 1 + TRIES)):
        base, verdict, _, _ = certify(arm, SEED, config)
        if base is None or verdict != "certified":
            continue
        records += [run_one(base, arm, SEED, config, k, DURATION) for k in range(certified, certified + 3)]
        certified += 1
        if certified == 2:
            break
    return certified, records


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_long_runs_at_f_max_keep_what_the_certificate_claims(arm: str) -> None:
    certified, records = _runs(arm)
    assert certified == 2, (f"only {certified} configurations of {arm} (#{CONFIGS[arm]} and {TRIES} more) were "
                            "certified: the test tests too little (choose others)")
    assert {r.force.split(" seed")[0] for r in records} == set(FORCES)
    for r in records:
        where = f"{arm} #{r.config} run {r.index} ({r.force}, {r.status}): {r.reproduction}"
        assert r.ending in ("ok", "monitor"), f"stopped, not by a safety stop: {where}"
        if r.ending == "monitor":
            assert r.status.startswith("the safety stop: "), where
        assert r.ee_mm <= EE_TOLERANCE * 1e3, f"{r.ee_mm:.3f} mm beyond the box: {where}"
        assert r.torque_ratio <= 1.0 + RATIO_TOLERANCE, f"|τ| = {r.torque_ratio:.3f} τ_max: {where}"
        assert r.tracking_mm <= r.margin_mm * (1.0 + RATIO_TOLERANCE), (
            f"tracking {r.tracking_mm:.3f} mm > ē = {r.margin_mm:.3f} mm: {where}")
        assert not r.breaks, where
