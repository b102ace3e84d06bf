"""A person teaches the arm in a real browser: headless Chromium opens the teach session's page,
records two demonstrations by key presses (C: Record, arrow keys: the hand, X: Stop record),
learns (L), and the arm reproduces the learned skill along the recorded paths.

As in test_live_browser.py the simulation runs paced at real time in a background thread; every
wait polls with a timeout. Needs Debian's chromium and chromium-driver and selenium.
"""

import time
import warnings

import numpy as np
import pytest

import browser


def _wait_message(page, session, text, timeout):
    return page.wait_for(lambda: any(text in m for m in session.messages), timeout, repr(text))


@pytest.mark.skipif(browser.missing() is not None, reason=str(browser.missing()))
def test_a_person_teaches_the_melody_arm_in_a_real_browser(tmp_path):
    from selenium.webdriver.common.keys import Keys

    from hsmm_drake.live.teach import TeachSession

    started = time.monotonic()
    warnings.simplefilter("ignore", RuntimeWarning)
    session = TeachSession("melody", out=tmp_path, n_states=4, realtime_rate=1.0, sound=False)
    session.start()
    try:
        url = session.wait_ready(timeout=60)
        with browser.Browser() as page:
            page.open_meshcat(url)
            page.wait_for(lambda: page.has_control("Record"), 30, "the Record button")
            for number in (1, 2):
                page.press("c")                                      # Record
                _wait_message(page, session, f"recording {number} ...", 30)
                page.press(Keys.ARROW_UP * 8)                        # 8 cm along +x
                time.sleep(0.6)
                page.press(Keys.ARROW_RIGHT * 8)                     # 8 cm along -y
                time.sleep(1.0)                                      # the arm arrives
                page.press("x")                                      # Stop record
                _wait_message(page, session, f"recording {number} saved", 30)
                page.press(Keys.ARROW_DOWN * 8 + Keys.ARROW_LEFT * 8)     # back to the start, not recorded
                time.sleep(1.5)
            page.press("l")                                          # Learn
            _wait_message(page, session, "learning from 2 recordings", 30)
            page.wait_for(lambda: session.phase == "reproduce", 180, "the learned skill")
            assert page.wait_for(lambda: any(c.startswith("» learned K = 4") for c in page.control_names()), 30,
                                 "the page saying that learning is done")
            taught = max(len(np.loadtxt(p, delimiter=",", skiprows=1)) * 0.002 for p in session.recordings)
            page.wait_for(lambda: session.latest() is not None and (session.latest().t > taught + 3.0
                                                                    or session.latest().episode > 1), 180,
                          f"the reproduction 3 s longer than the longest recording ({taught:.1f} s)")
    finally:
        session.request_stop()
        session.join(timeout=60)
    recorded = [np.loadtxt(p, delimiter=",", skiprows=1)[:, 1:] for p in session.recordings]
    assert len(recorded) == 2
    points = np.vstack(recorded)
    span = float(np.linalg.norm(np.ptp(points, axis=0)))
    assert span > 0.08
    reproduced = np.array([f.position for f in session.frames() if f.episode == 1])
    distance = np.array([np.min(np.linalg.norm(points - x, axis=1)) for x in reproduced])
    assert distance.max() <= 0.1 * span, (distance.max(), span)
    assert np.linalg.norm(reproduced[-1] - np.mean([r[-1] for r in recorded], axis=0)) <= 0.1 * span
    print(f"teach browser test: {time.monotonic() - started:.1f} s, span {span:.3f} m, "
          f"largest distance {distance.max():.4f} m")
