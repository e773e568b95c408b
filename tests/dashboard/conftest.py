"""Fixtures of the dashboard's browser tests: headless Chromium driven by selenium, a
live server holding synthetic runs, and the screenshot folder.

Skipped, with the reason, when selenium, Chromium or chromedriver is missing.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from modgait.server.embedded import live_server

SCREENSHOTS = Path(__file__).resolve().parents[2] / "test-output" / "screenshots"
WIDTHS = {"desktop": 1280, "phone": 390}
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)


def _load_synthetic() -> ModuleType:
    # tests run with --import-mode=importlib, so a sibling module is loaded by path
    name = "modgait_dashboard_synthetic"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, Path(__file__).with_name("synthetic.py")
        )
        assert spec and spec.loader
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def _find(*names: str) -> str | None:
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="session")
def synth() -> ModuleType:
    return _load_synthetic()


@pytest.fixture(scope="session")
def widths() -> dict[str, int]:
    return dict(WIDTHS)


@pytest.fixture(scope="session")
def chromium_paths() -> tuple[str, str]:
    pytest.importorskip("selenium", reason="selenium is not installed (pip install selenium)")
    browser = _find("chromium", "chromium-browser", "google-chrome")
    driver = _find("chromedriver")
    if not browser or not driver:
        pytest.skip(
            "headless Chromium and chromedriver are needed "
            "(Debian: apt-get install -y chromium chromium-driver)"
        )
    return browser, driver


@pytest.fixture(scope="module")
def browser(chromium_paths: tuple[str, str]) -> Iterator[Any]:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    binary, driver_path = chromium_paths
    profile = tempfile.mkdtemp(prefix="modgait-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")
    opts.add_argument(f"--window-size={WIDTHS['desktop']},900")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=opts)
    driver.set_page_load_timeout(20)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, synth: ModuleType) -> Iterator[dict[str, Any]]:
    """A server holding a finished locomotion run (with best.gif) and a running benchmark
    run whose latest generation is partly pending, partly held by a worker."""
    db = tmp_path_factory.mktemp("dash") / "modgait.db"
    with live_server(f"sqlite:///{db}") as url:
        api = synth.Api(url)
        loco, bench, held = synth.seed_runs(api)
        yield {"url": str(url), "api": api, "loco": loco, "bench": bench, "held": held}


@pytest.fixture(scope="session")
def screenshots() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
