"""End to end in a real browser: headless Chromium drives the live dashboard of the Panda (issue 14).

``smrac dashboard --arm panda``'s page loads with the robot's meshes; the gizmo's z arrow dragged up with
the mouse lifts the end-effector (x and y stay put); mouse up releases the hand. A screenshot taken during
the drag is saved as docs/dashboard-panda.png with SMRAC_UPDATE_SCREENSHOT=1. A module of its own, so that
one browser renders at a time (and Playwright's sync API runs once per thread). It skips without chromium
or without example-robot-data.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.dashboard import Dashboard
from tests.support.dashboard import CHROMIUM, TWO_FRAMES_JS, mouse_drag_axis, poll, running_dashboard
from tests.test_browser_e2e import EFFECT_TIMEOUT, TIMING, _count_colour, open_page

pytestmark = [pytest.mark.browser, pytest.mark.skipif(
    not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is absent (apt-get install chromium)"
)]

ROOT = Path(__file__).resolve().parents[1]
PANDA_SCREENSHOT = ROOT / "docs" / "dashboard-panda.png"
PANDA_LOAD_TIMEOUT = 240.0  # [s] 60-90 s measured at load 7-9 (59 meshes in software WebGL)
PANDA_LIFT = 0.2  # [m] the z arrow is dragged this far up
PANDA_MIN_RISE = 0.02  # [m] of end-effector travel in z that counts as "followed"
PANDA_CUBE_PIXELS = 80  # [px] of the cube's green in the test's 1024 × 576 page (188 measured during the drag)


@pytest.fixture(scope="module")
def panda_dash() -> Iterator[Dashboard]:
    from smrac.config import SimConfig
    from smrac.errors import ConfigError
    from smrac.robot.catalog import resolve_arm

    try:
        source = resolve_arm("panda")
    except ConfigError:
        pytest.skip("example-robot-data is not installed")
    with running_dashboard("drag", SimConfig(arm="panda", x_d=source.x_d, limit=source.limit)) as dashboard:
        yield dashboard


@pytest.fixture(scope="module")
def panda_page(panda_dash: Dashboard) -> Iterator[Any]:
    yield from open_page(panda_dash, PANDA_LOAD_TIMEOUT)


@pytest.mark.slow
def test_panda_mouse_drag_along_z_lifts_the_end_effector(panda_page: Any, panda_dash: Dashboard,
                                                         tmp_path: Path) -> None:
    from PIL import Image

    from app._scene import REGION_COLOURS
    from app.dashboard import SPATIAL_GIZMO_SCALE

    loop = panda_dash.loop
    poll(lambda: loop.snapshot().hand is None, EFFECT_TIMEOUT)
    ee0 = loop.snapshot().ee.copy()
    shot = tmp_path / "dashboard-panda.png"
    with mouse_drag_axis(panda_page, 2, PANDA_LIFT, scale=SPATIAL_GIZMO_SCALE):
        snap = poll(lambda: (s := loop.snapshot()).ee[2] > ee0[2] + PANDA_MIN_RISE and s, EFFECT_TIMEOUT)
        assert snap.hand is not None and snap.hand[2] > ee0[2] and snap.force[2] > 0.0
        assert abs(snap.ee[0] - ee0[0]) < PANDA_MIN_RISE and abs(snap.ee[1] - ee0[1]) < PANDA_MIN_RISE
        poll(lambda: loop.snapshot().ee[2] > ee0[2] + 2.0 * PANDA_MIN_RISE, EFFECT_TIMEOUT)  # well under way
        panda_page.evaluate(TWO_FRAMES_JS)
        panda_page.screenshot(path=str(shot), timeout=TIMING["timeout_s"] * 1000.0)
    poll(lambda: loop.snapshot().hand is None, EFFECT_TIMEOUT)  # released on mouse up
    if os.environ.get("SMRAC_UPDATE_SCREENSHOT") == "1":
        PANDA_SCREENSHOT.parent.mkdir(exist_ok=True)
        shutil.copyfile(shot, PANDA_SCREENSHOT)
    image = np.asarray(Image.open(shot).convert("RGB"))
    green = _count_colour(image, REGION_COLOURS[1], 40)  # the cube's compliant faces
    assert green >= PANDA_CUBE_PIXELS, f"cube pixels: green {green}"
