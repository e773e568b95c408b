"""The run page's analysis charts and labels in headless Chromium: parameter importance,
slice plots and parallel coordinates of a run where one parameter decides the score; tags,
note, archive and delete from the run page and the runs list."""

from __future__ import annotations

import importlib.util
import random
import sys
from pathlib import Path

import pytest
from modgait.server.embedded import live_server

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


def _helpers():
    # the browser helpers of test_dashboard.py (tests run with --import-mode=importlib)
    name = "modgait_dashboard_tests"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("test_dashboard.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


T = _helpers()
N = 40  # done evaluations: above the importance minimum (20), a few seconds to simulate nothing


def _decided_by_p1(api, name: str) -> dict:
    """A finished 3-parameter benchmark run whose score is -|p1|, one trial per evaluation."""
    run = api.post("/runs", {"name": name, "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},
                             "algorithm": {"name": "random"}, "trials": 1, "seed": 9})
    rng = random.Random(4)
    api.post(f"/runs/{run['id']}/evaluations", {"generation": 0, "params": [[rng.uniform(-1, 1) for _ in range(3)] for _ in range(N)]})
    while jobs := api.claim(run["id"], 100):
        for job in jobs:
            api.post(f"/jobs/{job['job_id']}/result", {"worker_id": "dash-host-4242-0", "lease_token": job["lease_token"],
                                                        "fitness": -abs(job["params"][1])})
    api.patch_run(run["id"], status="finished")
    return api.get(f"/runs/{run['id']}")


def test_importance_slices_and_parallel_coordinates(browser, screenshots, tmp_path, synth) -> None:
    with live_server(f"sqlite:///{tmp_path}/analysis.db") as url:
        api = synth.Api(url)
        run = _decided_by_p1(api, "decided-by-p1")
        T.open_page(browser, f"{url}/#/runs/{run['id']}")
        ranked = T.wait_for(browser, lambda d: d.execute_script(
            "return document.querySelector('.analysis [data-ranked]')?.dataset.ranked"), what="the importance bars")
        assert ranked.split()[0] == "p1"
        bars = T.css(browser, ".importance-bar")
        assert [b.get_attribute("data-name") for b in bars] == ranked.split()
        assert float(bars[0].get_attribute("data-importance")) > 0.5
        assert T.count(browser, ".slice") == 3
        assert T.count(browser, ".slice .dots circle:not(.best)") == 3 * N
        assert T.count(browser, ".slice .dots circle.best") == 3
        assert T.count(browser, ".lines path:not(.best)") == N and T.count(browser, ".lines path.best") == 1
        labels = [t.text for t in T.css(browser, ".pc-label")]
        assert labels == ["p0", "p1", "p2", "fitness"]  # a benchmark's parameters have no unit, nor its fitness
        T.shoot(browser, screenshots, "run-analysis")
        assert T.console_errors(browser) == []


def test_tags_note_archive_and_delete_from_the_pages(browser, tmp_path, synth) -> None:
    from selenium.webdriver.common.keys import Keys

    with live_server(f"sqlite:///{tmp_path}/labels.db") as url:
        api = synth.Api(url)
        # no evaluations (labels need none, and the page then computes no importance); closed, so deletable
        run = api.post("/runs", {"name": "labelled", "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}})
        api.patch_run(run["id"], status="cancelled")
        other = api.post("/runs", {"name": "other", "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}})
        T.open_page(browser, f"{url}/#/runs/{run['id']}")
        box = T.wait_for(browser, lambda d: T.css(d, ".tag-input")[0], what="the tag input")
        box.send_keys("baseline", Keys.ENTER)
        T.wait_for(browser, lambda d: api.get(f"/runs/{run['id']}")["tags"] == ["baseline"], what="the tag stored")
        T.wait_for(browser, lambda d: T.count(d, ".labels .tag[data-tag='baseline']") == 1, what="the tag shown")
        note = T.css(browser, ".note-input")[0]
        note.send_keys("the reference")
        T.css(browser, "[data-action='save-note']")[0].click()
        T.wait_for(browser, lambda d: api.get(f"/runs/{run['id']}")["note"] == "the reference", what="the note stored")
        T.css(browser, "[data-action='archive']")[0].click()
        T.wait_for(browser, lambda d: api.get(f"/runs/{run['id']}")["archived"] is True, what="the run archived")

        # the list leaves it out until asked, and filters by tag
        T.open_page(browser, f"{url}/#/runs")
        T.wait_for(browser, lambda d: T.count(d, f"tr[data-run-id='{other['id']}']") == 1, what="the other run")
        assert T.count(browser, f"tr[data-run-id='{run['id']}']") == 0
        T.css(browser, "[data-toggle='archived']")[0].click()
        T.wait_for(browser, lambda d: T.count(d, f"tr[data-run-id='{run['id']}'] .badge.archived") == 1, what="the archived run")
        T.css(browser, f"tr[data-run-id='{run['id']}'] .tag a")[0].click()
        T.wait_for(browser, lambda d: "tag=baseline" in d.current_url and T.count(d, f"tr[data-run-id='{other['id']}']") == 0,
                   what="the tag filter")  # fmt: skip

        # delete asks for the id; a wrong one deletes nothing
        T.open_page(browser, f"{url}/#/runs/{run['id']}")
        T.wait_for(browser, lambda d: T.css(d, "[data-action='delete']")[0].is_enabled(), what="the delete button")
        T.css(browser, "[data-action='delete']")[0].click()
        prompt = browser.switch_to.alert
        prompt.send_keys("not-the-id")
        prompt.accept()
        T.wait_for(browser, lambda d: "nothing was deleted" in d.execute_script("return document.body.innerText"), what="refusal")
        assert api.get(f"/runs/{run['id']}")["id"] == run["id"]
        T.css(browser, "[data-action='delete']")[0].click()
        prompt = browser.switch_to.alert
        prompt.send_keys(run["id"])
        prompt.accept()
        T.wait_for(browser, lambda d: d.current_url.endswith("#/runs"), what="back to the list")
        runs = api.get("/runs", archived="true")["runs"]
        assert [r["id"] for r in runs] == [other["id"]]
        assert T.console_errors(browser) == []
