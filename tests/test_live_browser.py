"""A person in a real browser: headless Chromium opens the live S-shape's Meshcat page, clicks
Hold, lets go, switches the weighting, moves the knob, and the simulation shows each effect.

The simulation runs paced at real time in a background thread (it owns the Meshcat); the test
drives the page from this thread and checks what the simulation did through the frames the view
published. Every wait polls with a timeout, nothing waits a fixed time. It needs Debian's
chromium and chromium-driver (``.ci/run`` installs them) and selenium (the ``test`` extra).
"""

import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import browser
from hsmm_drake.live.controls import KNOB, weighting_button
from hsmm_drake.live.session import LiveSession, learn_skill

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = 0.01
"""Of the drawing's span: the S-shape's equivalent of 1 cm on the robot (the point is frozen, so
it stays exactly where it was grabbed)."""


@pytest.fixture(scope="module")
def skill():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return learn_skill("s-shape")


def _colours(png: Path, min_pixels: int = 40) -> int:
    """How many distinct colours (4 bits a channel) cover at least ``min_pixels`` pixels."""
    import matplotlib.image

    image = (matplotlib.image.imread(str(png))[..., :3] * 15).round().astype(int)
    codes = image[..., 0] * 256 + image[..., 1] * 16 + image[..., 2]
    counts = np.bincount(codes.ravel())
    return int(np.sum(counts >= min_pixels))


@pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))
def test_a_person_holds_the_s_shape_in_a_real_browser(skill, tmp_path):
    started = time.monotonic()
    span = float(np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0)))
    session = LiveSession("s-shape", skill, realtime_rate=1.0)
    session.start()
    try:
        url = session.wait_ready(timeout=60)
        with browser.Browser() as page:
            page.open_meshcat(url)
            page.wait_for(lambda: page.has_control("Hold"), 30, "the Hold button")
            latest = session.latest

            for attempt in range(3):            # hold while the point is still on its way
                episode = latest().episode
                page.click("Reset")             # a fresh start: the point leaves the top of the S
                page.wait_for(lambda: latest().episode > episode and latest().t > 0.8, 30,
                              "the point under way after Reset")
                page.click("Hold")
                grabbed = page.wait_for(lambda: latest().held and latest(), 30, "the point held")
                if np.linalg.norm(grabbed.grab_point - skill.goal) > 0.2 * span:
                    break
                page.click("Hold")              # the click came too late (the point had arrived): again
                page.wait_for(lambda: not latest().held, 30, "the point released")
            else:
                pytest.fail("three holds in a row came only after the point had arrived")

            page.wait_for(lambda: latest().held and latest().t - grabbed.t >= 1.0, 30, "a second of holding")
            page.click("Hold")
            released = page.wait_for(lambda: not latest().held and latest(), 30, "the point released")
            moved = page.wait_for(
                lambda: np.linalg.norm(latest().position - grabbed.grab_point) > TOLERANCE * span and latest(),
                30, "the point moving on")
            held = [f for f in session.frames() if f.held and grabbed.t <= f.t < released.t]
            assert len(held) >= 0.9 / session.setup.view.period          # a second of frames
            assert all(np.linalg.norm(f.grab_point - grabbed.grab_point) == 0 for f in held)
            assert max(np.linalg.norm(f.position - f.grab_point) for f in held) <= TOLERANCE * span
            assert moved.t >= released.t and moved.label == "HSMM"

            page.click(weighting_button("GMM"))
            page.wait_for(lambda: latest().label == "GMM", 30, "the GMM weighting")
            page.set_slider(KNOB, 0.8)
            knob = page.wait_for(lambda: latest().label == "knob" and latest(), 30, "the knob")
            assert knob.lam == pytest.approx(0.8)
            page.click(weighting_button("GMM"))
            page.wait_for(lambda: latest().label == "GMM", 30, "GMM again")
            shot = page.screenshot(tmp_path / "live_s_shape.png")
    finally:
        session.request_stop()
        session.join(timeout=30)
    assert shot.stat().st_size > 10_000
    assert _colours(shot) >= 12                           # not blank: the scene, the Gaussians, the controls
    print(f"browser test: {time.monotonic() - started:.1f} s")


def test_ci_installs_the_browser_with_the_readmes_test_command():
    """``.ci/run`` is exactly the README's test command (the browser's install included)."""
    readme = (ROOT / "README.md").read_text()
    command = re.search(r"Run the tests \(this is exactly what `\.ci/run` does\):\n\n```bash\n(.*?)\n```",
                        readme, re.S).group(1).strip()
    assert "chromium-driver" in command and 'pip install -e ".[test]"' in command
    assert (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1].strip() == command
