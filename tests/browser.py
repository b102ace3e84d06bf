"""Headless Chromium driven through selenium, for the tests that act on a Meshcat page as a
person would (Debian's chromium and chromium-driver; no network, no display, no GPU)."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage")


def missing() -> str | None:
    """Why a browser test cannot run here, or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            return f"{path} is missing (apt-get install -y chromium chromium-driver)"
    return None


class Browser:
    """A headless Chromium window of ``size`` on a fresh profile; use as a context manager."""

    def __init__(self, size=(1100, 750)):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        self._profile = tempfile.mkdtemp(prefix="hsmm_drake_chromium_")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--window-size={size[0]},{size[1]}")
        options.add_argument(f"--user-data-dir={self._profile}")
        # An explicit driver: selenium then never looks for one on the network.
        self.driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self._profile, ignore_errors=True)

    def wait_for(self, condition, timeout: float, what: str, poll: float = 0.05):
        """Polls ``condition()`` until it returns something truthy (returned) or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
            time.sleep(poll)

    # -- Meshcat's page (dat.GUI controls) ------------------------------------------------------
    # Each action is one script run in the page: the page's main thread is busy rendering the
    # scene (software WebGL) and applying the server's messages, so fewer round trips keep the
    # test fast under load.
    _FIND = """
        function findControl(name) {
            for (const span of document.querySelectorAll('li.cr .property-name')) {
                if (span.textContent.trim() === name) return span.closest('li');
            }
            return null;
        }
    """

    def open_meshcat(self, url: str, timeout: float = 60.0) -> None:
        """Loads the page and opens its control panel."""
        self.driver.get(url)
        opened = """
            const b = document.querySelector('.dg.main .close-button');
            if (!b) return false;
            if (b.textContent.includes('Open')) b.click();
            return true;"""
        self.wait_for(lambda: self.driver.execute_script(opened), timeout, "Meshcat's control panel")

    def control_names(self) -> list[str]:
        """The labels of the controls on the page."""
        return list(self.driver.execute_script(
            "return Array.from(document.querySelectorAll('li.cr .property-name')).map(s => s.textContent.trim());"))

    def has_control(self, name: str) -> bool:
        return bool(self.driver.execute_script(self._FIND + "return findControl(arguments[0]) !== null;", name))

    def click(self, name: str, timeout: float = 30.0) -> None:
        """Clicks the button labelled ``name`` (as a mouse click on its row does)."""
        script = self._FIND + """
            const li = findControl(arguments[0]);
            if (!li) return false;
            li.click();
            return true;"""
        self.wait_for(lambda: self.driver.execute_script(script, name), timeout, f"the button {name!r}")

    def set_slider(self, name: str, value: float, timeout: float = 30.0) -> None:
        """Types ``value`` into the slider labelled ``name``'s box and leaves the box, as a person
        does. (No synthetic key event: Meshcat's page maps key codes to buttons, and an event
        without a code would click a button that has no key.)"""
        script = self._FIND + """
            const li = findControl(arguments[0]);
            if (!li) return false;
            const box = li.querySelector('input');
            box.focus();
            box.value = String(arguments[1]);
            box.dispatchEvent(new Event('change', {bubbles: true}));
            box.blur();
            return true;"""
        self.wait_for(lambda: self.driver.execute_script(script, name, value), timeout, f"the slider {name!r}")

    def press(self, key: str, times: int = 1, pause: float = 0.0) -> None:
        """Presses ``key`` (a character, or a selenium ``Keys`` value such as ``Keys.ARROW_UP``)
        ``times`` times, as real key events on the page (Meshcat maps their codes to buttons)."""
        from selenium.webdriver.common.action_chains import ActionChains

        for _ in range(times):
            ActionChains(self.driver).send_keys(key).perform()
            if pause:
                time.sleep(pause)

    def screenshot(self, path) -> Path:
        path = Path(path)
        self.driver.save_screenshot(str(path))
        return path
