"""End to end in a real browser: headless Chromium drives the live dashboard.

The dashboard's four acceptance steps, against the real loop and a real viser server:

1. load the dashboard and wait for the scene (docs/viser-notes.md);
2. take a screenshot that shows the arm (saved as docs/dashboard.png with SMRAC_UPDATE_SCREENSHOT=1);
3. drag the end-effector gizmo along +x with the mouse; the server's F_ext
   turns positive along x and the end-effector moves in +x;
4. change the Γ1 slider from the page; the loop receives the new value.

The Panda's page is driven the same way in ``tests/test_browser_panda.py``.

It skips only when /usr/bin/chromium is absent (``.ci/run`` installs it).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.dashboard import Dashboard
from tests.support.dashboard import (
    CHROMIUM,
    chromium,
    mouse_drag_x,
    poll,
    running_dashboard,
    wait_for_scene,
)

pytestmark = [pytest.mark.browser, pytest.mark.skipif(
    not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is absent (apt-get install chromium)"
)]

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOT = ROOT / "docs" / "dashboard.png"
LOAD_TIMEOUT = 90.0  # [s] the page needs 5-8 s here; SwiftShader under load can take longer
EFFECT_TIMEOUT = 15.0  # [s] for a server-side effect of a page action
DRAG_DISTANCE = 0.3  # [m] along +x
MIN_MOTION = 0.03  # [m] of end-effector travel that counts as "moved"
ARM_PIXELS = 400  # pixels of each link's colour that count as "the arm is in the picture" (in the tests'
# 1024 × 576 page: 1191 blue and 987 orange measured)
#: Browser timeouts are this many times one calibration screenshot of the page, taken here with no timeout:
#: software WebGL takes 1-2 s per screenshot on an idle machine and 40-60 s at load 6 (a fixed 30 s failed).
CALIBRATION_FACTOR = 5.0
MIN_BROWSER_TIMEOUT = 30.0  # [s]
TIMING: dict[str, float] = {}


@pytest.fixture(scope="module")
def dash() -> Iterator[Dashboard]:
    with running_dashboard("drag") as dashboard:
        yield dashboard


def open_page(dash: Dashboard, load_timeout: float = LOAD_TIMEOUT) -> Iterator[Any]:
    """A headless Chromium page on ``dash``, its scene ready and its timeouts calibrated (in TIMING)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as playwright, chromium(playwright) as context:
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{dash.port}")
        wait_for_scene(page, load_timeout)  # step 1
        start = time.monotonic()
        page.screenshot(timeout=0)  # the calibration: how long one screenshot takes on this machine now
        TIMING["screenshot_s"] = time.monotonic() - start
        TIMING["timeout_s"] = max(MIN_BROWSER_TIMEOUT, CALIBRATION_FACTOR * TIMING["screenshot_s"])
        page.set_default_timeout(TIMING["timeout_s"] * 1000.0)
        yield page


@pytest.fixture(scope="module")
def page(dash: Dashboard) -> Iterator[Any]:
    yield from open_page(dash)


def _count_colour(image: np.ndarray, rgb: tuple[int, int, int], tolerance: int) -> int:
    diff = np.abs(image[..., :3].astype(int) - np.asarray(rgb)).max(axis=-1)
    return int((diff <= tolerance).sum())


@pytest.mark.slow
def test_screenshot_shows_the_arm(page: Any, tmp_path: Path) -> None:
    from PIL import Image

    shot = tmp_path / "dashboard.png"
    page.screenshot(path=str(shot), timeout=TIMING["timeout_s"] * 1000.0)
    if os.environ.get("SMRAC_UPDATE_SCREENSHOT") == "1":  # refresh the README's picture on request
        SCREENSHOT.parent.mkdir(exist_ok=True)
        shutil.copyfile(shot, SCREENSHOT)
    image = np.asarray(Image.open(shot).convert("RGB"))
    # The two links' URDF colours (link1 blue, link2 orange), lit by the scene.
    blue = _count_colour(image, (41, 107, 204), 45)
    orange = _count_colour(image, (242, 140, 31), 45)
    assert blue >= ARM_PIXELS and orange >= ARM_PIXELS, f"arm pixels: blue {blue}, orange {orange}"


def test_mouse_drag_along_x_pushes_the_arm(page: Any, dash: Dashboard) -> None:
    loop = dash.loop
    poll(lambda: loop.snapshot().hand is None, EFFECT_TIMEOUT)
    ee0 = loop.snapshot().ee.copy()
    with mouse_drag_x(page, DRAG_DISTANCE):
        snap = poll(
            lambda: (s := loop.snapshot()).force[0] > 0.0 and s.ee[0] > ee0[0] + MIN_MOTION and s,
            EFFECT_TIMEOUT,
        )
        assert snap.hand is not None and snap.hand[0] > ee0[0]
    poll(lambda: loop.snapshot().hand is None, EFFECT_TIMEOUT)  # released on mouse up


def test_gamma1_slider_from_the_page_reaches_the_loop(page: Any, dash: Dashboard) -> None:
    slider = dash.controls.sliders["gamma1"]
    before = dash.loop.snapshot().config.gamma1
    control = page.locator(f'[id="{slider._impl.uuid}"]')
    control.scroll_into_view_if_needed()  # the panel is taller than the window since the torque bars
    box = control.bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + 0.3 * box["width"], box["y"] + 0.5 * box["height"])
    poll(lambda: slider.value != before, EFFECT_TIMEOUT)
    poll(lambda: dash.loop.snapshot().config.gamma1 == slider.value, EFFECT_TIMEOUT)
    assert dash.loop.snapshot().config.gamma1 != before

