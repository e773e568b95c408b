"""How long the dashboard takes to draw a run of 100,000 evaluations (docs/dashboard.md).

Starts an in-process server on a temporary SQLite file, inserts 100 generations x 1,000
finished evaluations, and times headless Chromium drawing the run page (100-point curve,
histogram, best table): once following the link from an open runs page ("warm") and once
from a new document ("cold"). Prints both. Needs Debian's chromium + chromium-driver.

    python bench/dashboard_open.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import requests
from modgait.server.embedded import live_server

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--window-size=1280,900")


def browser() -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not binary or not driver:
        raise SystemExit("needs chromium and chromedriver (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={tempfile.mkdtemp(prefix='modgait-bench-')}")
    return webdriver.Chrome(service=Service(driver), options=opts)


def count(driver: Any, selector: str) -> int:
    return int(driver.execute_script("return document.querySelectorAll(arguments[0]).length", selector))


def drawn(driver: Any) -> bool:
    return count(driver, "[data-series='best'] circle") == 100 and count(driver, ".best-table tbody tr") == 10


def timed(action: Callable[[], None], driver: Any, limit_s: float = 30.0) -> float:
    t0 = time.perf_counter()
    action()
    while not drawn(driver):
        if time.perf_counter() - t0 > limit_s:
            raise SystemExit(f"the run page was not drawn within {limit_s} s")
        time.sleep(0.01)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="openings of each kind (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp, live_server(f"sqlite:///{tmp}/big.db") as url:
        run = requests.post(f"{url}/api/v1/runs", json={
            "name": "random-100k", "algorithm": {"name": "random"},
            "problem": {"kind": "benchmark", "function": "sphere", "dimension": 10},
            "budget": {"max_evaluations": 100_000}, "trials": 3, "seed": 1}, timeout=30).json()
        rows = [(g, [math.sin(0.37 * i + j) for j in range(10)], -((i * 7919) % 1000) / 100.0 + 0.05 * g)
                for g in range(100) for i in range(1000)]
        url.store.insert_finished_evaluations(run["id"], rows)
        page = f"{url}/#/runs/{run['id']}"
        driver = browser()
        try:
            warm, cold = [], []
            for _ in range(args.repeat):
                driver.get(f"{url}/")
                while count(driver, "tr[data-run-id]") != 1:
                    time.sleep(0.01)
                warm.append(timed(lambda: driver.execute_script(
                    "location.hash = arguments[0]", f"#/runs/{run['id']}"), driver))
                driver.get("about:blank")
                cold.append(timed(lambda: driver.get(page), driver))
        finally:
            driver.quit()
    print(f"run of 100,000 evaluations drawn: from the runs page median {statistics.median(warm):.2f} s "
          f"(max {max(warm):.2f}); cold start median {statistics.median(cold):.2f} s (max {max(cold):.2f})")


if __name__ == "__main__":
    main()
