"""The dashboard in headless Chromium against a live server with synthetic runs.

Each page must load without console errors and show what the API says; the run page must
follow a running run without a reload. Screenshots of every page at laptop and phone
width go to test-output/screenshots/.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from modgait.server.embedded import live_server

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]

TOKEN = "dash-s3cret"
WORKER = "dash-host-4242-0"  # the synthetic worker of synthetic.py
WIDTHS = {"desktop": 1280, "phone": 390}


# ---------------------------------------------------------------- helpers
def wait_for(
    driver: Any, cond: Callable[[Any], Any], timeout: float = 60.0, what: str = "condition"
) -> Any:
    """Poll `cond(driver)` until truthy; fail with `what` and the page's text otherwise. The
    timeout only bounds a failing wait (a passing one returns at once), so it is generous: a
    CI machine may be several times slower than a laptop."""
    deadline = time.monotonic() + timeout
    last_exc: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = cond(driver)
            if value:
                return value
        except Exception as exc:  # element not there yet, stale after a redraw, ...
            last_exc = exc
        time.sleep(0.05)
    body = driver.execute_script("return document.body.innerText")[:1500]
    raise AssertionError(
        f"timed out waiting for {what} (last error: {last_exc!r}); page text:\n{body}"
    )


def css(driver: Any, selector: str) -> list[Any]:
    from selenium.webdriver.common.by import By

    return driver.find_elements(By.CSS_SELECTOR, selector)


def count(driver: Any, selector: str) -> int:
    return int(
        driver.execute_script("return document.querySelectorAll(arguments[0]).length", selector)
    )


def console_errors(driver: Any, allow: tuple[str, ...] = ()) -> list[str]:
    """SEVERE browser log entries since the last call (reading the log empties it)."""
    entries = driver.get_log("browser")
    return [
        e["message"]
        for e in entries
        if e["level"] == "SEVERE" and not any(a in e["message"] for a in allow)
    ]


def open_page(driver: Any, url: str) -> None:
    # stop the previous page (its polling may still hit a server an earlier test closed),
    # then drop what it logged, so each test sees only its own page's messages
    driver.get("about:blank")
    console_errors(driver)
    driver.set_window_size(WIDTHS["desktop"], 900)
    driver.get(url)


def drawn(driver: Any) -> None:
    """Return once two frames have been drawn: the charts' ResizeObservers redraw them in the
    frame after a resize (charts.mount), so they fit the window by then, however slow the
    machine (a fixed sleep is either too long or, on a busy machine, too short)."""
    driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "requestAnimationFrame(() => requestAnimationFrame(() => done()));"
    )


def shoot(driver: Any, folder: Path, name: str, ready: Callable[[Any], Any] | None = None) -> None:
    """Full-page screenshots at each width, after the charts have redrawn for it."""
    for label, width in WIDTHS.items():
        driver.set_window_size(width, 900)
        drawn(driver)
        if ready:
            wait_for(driver, ready, what=f"{name} ready at {width} px")
        height = driver.execute_script("return document.documentElement.scrollHeight")
        driver.set_window_size(width, min(int(height) + 100, 6000))
        drawn(driver)
        assert driver.save_screenshot(str(folder / f"{name}-{label}.png"))
        overflow = driver.execute_script(
            "return document.documentElement.scrollWidth - document.documentElement.clientWidth"
        )
        assert overflow <= 1, f"{name} scrolls sideways by {overflow} px at {width} px"
    driver.set_window_size(WIDTHS["desktop"], 900)


def points(driver: Any) -> int:
    return count(driver, "[data-series='best'] circle")


# ---------------------------------------------------------------- pages
def test_runs_page_lists_runs_newest_first_and_filters(live, browser, screenshots) -> None:
    api = live["api"]
    open_page(browser, live["url"] + "/#/runs")
    wait_for(browser, lambda d: count(d, "tr[data-run-id]") == 2, what="two run rows")
    expected = [r["id"] for r in api.get("/runs")["runs"]]
    shown = [tr.get_attribute("data-run-id") for tr in css(browser, "tr[data-run-id]")]
    assert shown == expected == [live["bench"]["id"], live["loco"]["id"]]
    loco_row = css(browser, f"tr[data-run-id='{live['loco']['id']}']")[0]
    text = loco_row.text
    for part in ("quadruped-cpg-ga", "finished", "quadruped", "cpg", "ga", "48 / 48"):
        assert part in text
    best = float(
        loco_row.find_element("css selector", "[data-fitness]").get_attribute("data-fitness")
    )
    assert best == api.get(f"/runs/{live['loco']['id']}")["best"]["fitness"]
    assert (
        "rosenbrock (benchmark)" in css(browser, f"tr[data-run-id='{live['bench']['id']}']")[0].text
    )
    shoot(browser, screenshots, "runs")
    assert console_errors(browser) == []

    css(browser, "a.chip[href='#/runs?status=finished']")[0].click()
    wait_for(
        browser,
        lambda d: (
            [t.get_attribute("data-run-id") for t in css(d, "tr[data-run-id]")]
            == [live["loco"]["id"]]
        ),
        what="only the finished run",
    )
    css(browser, "a.chip[href='#/runs?status=cancelled']")[0].click()
    wait_for(
        browser,
        lambda d: "No run has status" in d.find_element("css selector", ".empty").text,
        what="empty filter",
    )
    assert console_errors(browser) == []


def test_finished_run_page_shows_curve_table_tracks_and_gif(live, browser, screenshots) -> None:
    api = live["api"]
    run_id = live["loco"]["id"]
    history = api.get(f"/runs/{run_id}/history")["generations"]
    run = api.get(f"/runs/{run_id}")
    open_page(browser, f"{live['url']}/#/runs/{run_id}")
    wait_for(
        browser,
        lambda d: points(d) == len(history),
        what=f"{len(history)} points on the learning curve",
    )
    assert count(browser, "[data-series='mean'] circle") == len(history)
    assert count(browser, "[data-series='best_so_far'] path") == 1
    # the table's best row is the run's best, and shows its fitness
    wait_for(browser, lambda d: count(d, ".best-table tbody tr") == 10, what="ten best evaluations")
    first = css(browser, ".best-table tbody tr")[0]
    assert first.get_attribute("data-evaluation-id") == run["best"]["evaluation_id"]
    shown = first.find_element("css selector", ".fitness")
    assert float(shown.get_attribute("data-fitness")) == run["best"]["fitness"]
    assert math.isclose(float(shown.text), run["best"]["fitness"], rel_tol=1e-4)
    assert (
        float(css(browser, "#best-fitness")[0].get_attribute("data-fitness"))
        == run["best"]["fitness"]
    )
    best_ev = api.get(f"/evaluations/{run['best']['evaluation_id']}")
    for t in best_ev["trials"]:
        assert f"seed {t['seed']}" in first.text
    assert WORKER in first.text
    # counts, latest-generation histogram, 5 best evaluations x 3 trials of ground track, gif
    assert css(browser, "[data-count='done']")[0].text == str(run["counts"]["done"])
    assert count(browser, ".bars rect") >= 1
    assert f"generation {history[-1]['generation']}" in browser.page_source
    wait_for(browser, lambda d: count(d, ".track") == 15, what="15 ground tracks")
    wait_for(
        browser,
        lambda d: d.execute_script(
            "const i = document.querySelector('img.gait'); return i && i.complete && i.naturalWidth"
        ),
        what="best.gif shown",
    )
    assert "quadruped" in css(browser, ".settings")[0].text
    # hovering the curve names the generation under the pointer
    from selenium.webdriver.common.action_chains import ActionChains

    overlay = css(browser, ".chart-svg rect.overlay")[0]
    ActionChains(browser).move_to_element_with_offset(
        overlay, overlay.size["width"] // 2 - 2, 0
    ).perform()
    tip = wait_for(
        browser, lambda d: [t for t in css(d, ".tooltip") if t.is_displayed()], what="tooltip"
    )
    assert "generation" in tip[0].text and "evaluations" in tip[0].text
    shoot(browser, screenshots, "run-finished-locomotion", ready=lambda d: count(d, ".track") == 15)
    assert console_errors(browser) == []


def test_best_row_opens_the_evaluation(live, browser, screenshots) -> None:
    api = live["api"]
    run = api.get(f"/runs/{live['loco']['id']}")
    open_page(browser, f"{live['url']}/#/runs/{run['id']}")
    wait_for(browser, lambda d: count(d, ".best-table tbody tr") == 10, what="best table")
    css(browser, ".best-table tbody tr td.worker")[0].click()
    wait_for(
        browser,
        lambda d: d.current_url.endswith(f"#/evaluations/{run['best']['evaluation_id']}"),
        what="evaluation URL",
    )
    ev = api.get(f"/evaluations/{run['best']['evaluation_id']}")
    wait_for(
        browser,
        lambda d: count(d, ".trials-table tbody tr") == len(ev["trials"]),
        what="trials table",
    )
    rows = [tr.text for tr in css(browser, ".trials-table tbody tr")]
    for t, row in zip(ev["trials"], rows, strict=True):
        assert str(t["seed"]) in row and WORKER in row
    assert count(browser, ".track") == 3
    assert count(browser, ".params-table tbody tr") == run["dimension"]
    # named after the CPG's coordinates and the robot's joints, with the unit each maps to
    names = [p["name"] for p in run["parameters"]]
    cells = [tr.text for tr in css(browser, ".params-table tbody tr")]
    assert [c.split()[0] for c in cells] == names and names[0] == "frequency"
    assert cells[0].endswith("Hz") and "amplitude.core/left/right#0" in cells[1]
    # the servo's load: power and limit shares of every trial, in units
    servo = [tr.text for tr in css(browser, ".servo-table tbody tr")]
    assert len(servo) == 4 and servo[0].startswith("peak joint power") and servo[0].endswith(" W")
    assert servo[3].startswith("ticks with a joint at its torque limit") and "31.0 %" in servo[3]
    shoot(browser, screenshots, "evaluation")
    assert console_errors(browser) == []


def test_running_run_page_follows_new_generations_without_reload(
    live, browser, screenshots, synth
) -> None:
    api = live["api"]
    run = live["bench"]
    before = api.get(f"/runs/{run['id']}/history")["generations"]
    open_page(browser, f"{live['url']}/#/runs/{run['id']}")
    wait_for(browser, lambda d: points(d) == len(before), what="initial points")
    assert css(browser, ".live"), "a running run is marked live"
    assert count(browser, ".track") == 0 and not css(browser, "img.gait"), (
        "a benchmark has no tracks or gait"
    )
    shoot(browser, screenshots, "run-running-benchmark")
    browser.execute_script("window.__sameDocument = 'yes'")

    # a worker finishes the generation in flight; the task manager posts the next one
    synth.finish_jobs(api, live["held"], "benchmark")
    synth.complete_jobs(api, run["id"], "benchmark")
    synth.post_generation(api, run, len(before) + 1, 8)
    synth.complete_jobs(api, run["id"], "benchmark")
    after = api.get(f"/runs/{run['id']}/history")["generations"]
    assert len(after) == len(before) + 2
    wait_for(
        browser,
        lambda d: points(d) == len(after),
        what=f"{len(after)} points after the update",
    )
    assert browser.execute_script("return window.__sameDocument") == "yes", "the page was reloaded"
    fresh = api.get(f"/runs/{run['id']}")
    wait_for(
        browser,
        lambda d: (
            float(css(d, "#best-fitness")[0].get_attribute("data-fitness"))
            == fresh["best"]["fitness"]
        ),
        what="best fitness updated",
    )
    wait_for(
        browser,
        lambda d: css(d, "[data-count='done']")[0].text == str(fresh["counts"]["done"]),
        what="done count",
    )
    assert f"generation {after[-1]['generation']}" in css(browser, ".grid .card")[1].text
    shoot(browser, screenshots, "run-running-benchmark-updated")
    assert console_errors(browser) == []


def test_workers_page_shows_current_job(live, browser, screenshots, synth) -> None:
    api = live["api"]
    run = live["bench"]
    gen = api.get(f"/runs/{run['id']}")["generation"] + 1
    synth.post_generation(api, run, gen, 4)
    held = api.claim(run["id"], 1)
    try:
        open_page(browser, live["url"] + "/#/workers")
        wait_for(
            browser, lambda d: count(d, f"tr[data-worker-id='{WORKER}']") == 1, what="worker row"
        )
        w = next(x for x in api.get("/workers")["workers"] if x["worker_id"] == WORKER)
        row = css(browser, f"tr[data-worker-id='{WORKER}']")[0]
        assert "alive" in row.text and str(w["jobs_done"]) in row.text
        link = wait_for(browser, lambda d: css(d, "a.job-link"), what="current job link")[0]
        assert "rosenbrock-cma" in link.text and f"gen {gen}" in link.text
        shoot(browser, screenshots, "workers")
        assert console_errors(browser) == []
    finally:
        synth.finish_jobs(api, held, "benchmark")


def test_unknown_run_says_what_went_wrong(live, browser) -> None:
    open_page(browser, f"{live['url']}/#/runs/no-such-run")
    box = wait_for(browser, lambda d: css(d, ".error"), what="error box")[0]
    assert "not found" in box.text and "404" in box.text
    assert console_errors(browser, allow=("404",)) == []


def test_token_prompt_once_then_empty_states(browser, screenshots, tmp_path) -> None:
    with live_server(f"sqlite:///{tmp_path}/empty.db", token=TOKEN) as url:
        open_page(browser, url + "/#/runs")
        wait_for(
            browser,
            lambda d: d.execute_script("return document.getElementById('token-dialog').open"),
            what="token prompt",
        )
        shoot(browser, screenshots, "token-prompt")
        css(browser, "#token-input")[0].send_keys("wrong-token\n")
        wait_for(
            browser,
            lambda d: (
                "rejected" in css(d, "#token-reason")[0].text
                and d.execute_script("return document.getElementById('token-dialog').open")
            ),
            what="the prompt again, saying the token was rejected",
        )
        css(browser, "#token-input")[0].send_keys(TOKEN + "\n")
        empty = wait_for(browser, lambda d: css(d, ".empty"), what="empty runs page")[0]
        assert f"modgait optimise --server {url}" in empty.text
        assert f"modgait worker --server {url} --token $MODGAIT_TOKEN" in empty.text
        assert TOKEN not in browser.page_source, "the token is never shown"
        assert browser.execute_script("return sessionStorage.getItem('modgait.token')") == TOKEN
        shoot(browser, screenshots, "runs-empty")
        browser.refresh()  # the token is kept: no second prompt
        wait_for(browser, lambda d: css(d, ".empty"), what="empty runs page after reload")
        assert not browser.execute_script("return document.getElementById('token-dialog').open")
        css(browser, "a[data-nav='workers']")[0].click()
        empty = wait_for(browser, lambda d: css(d, ".empty"), what="empty workers page")[0]
        assert (
            "No worker has connected" in empty.text
            and f"modgait worker --server {url}" in empty.text
        )
        shoot(browser, screenshots, "workers-empty")
        # the one 401 before the token was entered is expected
        assert console_errors(browser, allow=("401",)) == []


def test_runs_are_paged_and_a_waiting_run_says_what_to_do(
    browser, screenshots, tmp_path, synth
) -> None:
    with live_server(f"sqlite:///{tmp_path}/many.db") as url:
        api = synth.Api(url)
        problem = {"kind": "benchmark", "function": "sphere", "dimension": 3}
        ids = [
            api.post("/runs", {"name": f"sphere-{i:02d}", "problem": problem})["id"]
            for i in range(55)
        ]
        waiting = api.get(f"/runs/{ids[-1]}")
        synth.post_generation(api, waiting, 0, 4)  # nobody works on it
        open_page(browser, url + "/#/runs")
        wait_for(browser, lambda d: count(d, "tr[data-run-id]") == 50, what="first page of 50")
        assert css(browser, "tr[data-run-id]")[0].get_attribute("data-run-id") == ids[-1]
        next(b for b in css(browser, ".pager button") if "Next" in b.text).click()
        wait_for(browser, lambda d: count(d, "tr[data-run-id]") == 5, what="second page of 5")
        assert [t.get_attribute("data-run-id") for t in css(browser, "tr[data-run-id]")] == ids[
            4::-1
        ]
        next(b for b in css(browser, ".pager button") if "Previous" in b.text).click()
        wait_for(
            browser, lambda d: count(d, "tr[data-run-id]") == 50, what="back to the first page"
        )

        open_page(browser, f"{url}/#/runs/{ids[-1]}")
        empty = wait_for(
            browser,
            lambda d: [e for e in css(d, ".empty") if "No worker is alive" in e.text],
            what="the waiting run's hint",
        )[0]
        assert "4 pending" in empty.text and f"modgait worker --server {url}" in empty.text
        shoot(browser, screenshots, "run-waiting-for-workers")
        assert console_errors(browser) == []


def test_a_run_whose_every_evaluation_failed_says_why(browser, screenshots, tmp_path, synth) -> None:
    with live_server(f"sqlite:///{tmp_path}/failed.db", config={"MAX_ATTEMPTS": 1}) as url:
        api = synth.Api(url)
        run = api.post("/runs", {"name": "all-failed", "trials": 2,
                                 "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}})
        synth.post_generation(api, run, 0, 3)
        for job in api.claim(run["id"], 10):
            api.post(f"/jobs/{job['job_id']}/result", {"worker_id": WORKER, "lease_token": job["lease_token"],
                                                    "error": "ZeroDivisionError: division by zero\nmore"})
        api.patch_run(run["id"], status="finished")
        open_page(browser, f"{url}/#/runs/{run['id']}")
        table = wait_for(browser, lambda d: css(d, ".failures-table"), what="the failures table")[0]
        row = table.find_elements("css selector", "tbody tr")
        assert len(row) == 1 and "ZeroDivisionError: division by zero" in row[0].text and "more" not in row[0].text
        assert row[0].text.split()[-3:] == ["6", "3", "open"]  # trials, evaluations, link
        text = browser.execute_script("return document.body.innerText")
        assert "No evaluation succeeded: 3 failed" in text and "No evaluation is done yet" not in text
        assert "has not posted a generation" not in text and "modgait resume" not in text
        shoot(browser, screenshots, "run-all-failed")
        open_page(browser, f"{url}/#/runs")
        row = wait_for(browser, lambda d: css(d, f"tr[data-run-id='{run['id']}']"), what="the run's row")[0]
        assert "all failed" in row.text
        assert console_errors(browser) == []


def test_the_runs_list_shows_an_umbrella_as_a_coevolution_with_its_body_runs_progress(
    browser, screenshots, tmp_path, synth
) -> None:
    # 8 evaluations in its told body runs, 3 done so far in the one being driven, of 20
    sphere = {"kind": "benchmark", "function": "sphere", "dimension": 3}
    with live_server(f"sqlite:///{tmp_path}/umbrellas.db") as url:
        api = synth.Api(url)
        spec = {"problem": sphere, "trials": 1, "budget": {"max_evaluations": 20}}
        umbrella = api.post("/runs", {**spec, "name": "coevolve"})
        plain = api.post("/runs", {**spec, "name": "plain"})  # no evaluations either, and no umbrella
        told = [api.post("/runs", {**spec, "name": f"{umbrella['id']}/g0/b{k}"}) for k in range(2)]
        driven = api.post("/runs", {**spec, "name": f"{umbrella['id']}/g1/b0"})
        synth.post_generation(api, driven, 0, 3)
        assert synth.complete_jobs(api, driven["id"], "benchmark") == 3
        document = {"format": "modgait-coevolution", "version": 1, "config": {"loop": "map-elites"}, "evaluations": 8,
                    "told": [{"generation": 0, "index": k, "run_id": r["id"], "fitness": f, "evaluations": 4}
                             for k, (r, f) in enumerate(zip(told, [0.4, 0.9], strict=True))],
                    "pending": {"generation": 1, "runs": [driven["id"]]}}
        api.put_artifact(umbrella["id"], "coevolution.json", json.dumps(document).encode(), "application/json")
        open_page(browser, f"{url}/#/runs")
        row = wait_for(browser, lambda d: css(d, "tr.umbrella-run"), what="the umbrella's row")
        assert [r.get_attribute("data-run-id") for r in row] == [umbrella["id"]]

        def cell(run: dict[str, Any], label: str) -> Any:
            return css(browser, f"tr[data-run-id='{run['id']}'] td[data-label='{label}']")[0]

        assert cell(umbrella, "Algorithm").text == "co-evolution · map-elites · 3 body runs"
        assert cell(umbrella, "Progress").text == "11 / 20"
        assert float(cell(umbrella, "Progress").find_element("css selector", "progress").get_attribute("value")) == 550
        assert cell(umbrella, "Best fitness").text.startswith("0.9")
        assert (cell(plain, "Algorithm").text, cell(plain, "Progress").text) == ("cma-es", "0 / 20")
        assert cell(driven, "Progress").text == "3 / 20"
        shoot(browser, screenshots, "runs-coevolution-umbrella")
        assert console_errors(browser) == []


@pytest.mark.slow
def test_run_with_100k_evaluations_is_drawn_whole(browser, screenshots, tmp_path, synth) -> None:
    with live_server(f"sqlite:///{tmp_path}/big.db") as url:
        api = synth.Api(url)
        run = api.post(
            "/runs",
            {
                "name": "random-100k",
                "algorithm": {"name": "random"},
                "problem": {"kind": "benchmark", "function": "sphere", "dimension": 10},
                "budget": {"max_evaluations": 100_000},
                "trials": 3,
                "seed": 1,
            },
        )
        rows = [
            (
                g,
                [math.sin(0.37 * i + j) for j in range(10)],
                -((i * 7919) % 1000) / 100.0 + 0.05 * g,
            )
            for g in range(100)
            for i in range(1000)
        ]
        assert url.store.insert_finished_evaluations(run["id"], rows) == 100_000
        best = api.get(f"/runs/{run['id']}")["best"]["fitness"]
        open_page(browser, url + "/")  # load the app once, as a user would have it open
        wait_for(browser, lambda d: count(d, "tr[data-run-id]") == 1, what="runs list")
        # How fast is bench/dashboard_open.py's figure; here only that it is drawn right.
        browser.execute_script("location.hash = arguments[0]", f"#/runs/{run['id']}")
        wait_for(
            browser,
            lambda d: (
                points(d) == 100
                and count(d, ".best-table tbody tr") == 10
                and count(d, ".bars rect") > 0
            ),
            what="big run drawn",
        )
        first = float(
            css(browser, ".best-table tbody tr .fitness")[0].get_attribute("data-fitness")
        )
        assert first == best
        # and from a cold start (new document, no cache of the app's files)
        browser.get("about:blank")
        browser.get(f"{url}/#/runs/{run['id']}")
        wait_for(
            browser,
            lambda d: points(d) == 100 and count(d, ".best-table tbody tr") == 10,
            what="big run drawn cold",
        )
        shoot(browser, screenshots, "run-100k")
        assert console_errors(browser) == []


# ---------------------------------------------------------------- compare + downloads
@pytest.fixture(scope="module")
def compare_live(tmp_path_factory, synth):
    """Two benchmark runs of the same function with different generation sizes (so
    their curves differ against generations and against evaluations) and a third run."""
    db = tmp_path_factory.mktemp("compare") / "modgait.db"
    with live_server(f"sqlite:///{db}") as url:
        api = synth.Api(url)
        runs = []
        for name, generations, size, seed in (("cma-small", 5, 4, 1), ("ga-large", 3, 9, 2), ("other", 1, 3, 3)):
            run = api.post("/runs", {"name": name, "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},
                                     "algorithm": {"name": "random", "options": {}}, "budget": {"max_evaluations": 100},
                                     "trials": 2, "seed": seed})
            for g in range(generations):
                synth.post_generation(api, run, g, size)
                synth.complete_jobs(api, run["id"], "benchmark")
            runs.append(api.get(f"/runs/{run['id']}"))
        yield {"url": str(url), "api": api, "runs": runs}


def _expected_curve(api, run_id):
    """Best so far per evaluation (protocol.tables.learning_curve) as the page draws it:
    the points where it improves, plus the last evaluation."""
    from modgait.protocol.tables import learning_curve

    evaluations = api.get(f"/runs/{run_id}/evaluations", limit=1000, fields="summary")["evaluations"]
    curve = learning_curve(evaluations)
    corners = [p for i, p in enumerate(curve) if i == 0 or p[1] != curve[i - 1][1]]
    if corners[-1] != curve[-1]:
        corners.append(curve[-1])
    return corners


def test_compare_page_overlays_learning_curves_against_evaluations(compare_live, browser, screenshots) -> None:
    api, (a, b, _) = compare_live["api"], compare_live["runs"]
    open_page(browser, f"{compare_live['url']}/#/compare?runs={a['id']},{b['id']}")
    wait_for(browser, lambda d: count(d, ".chart-host[data-axis='evaluations'] .series") == 2, what="two curves")
    assert {s.get_attribute("data-series") for s in css(browser, ".series")} == {a["id"], b["id"]}
    legend = css(browser, ".legend")[0].text
    assert "cma-small" in legend and "ga-large" in legend
    assert "evaluations" in [t.text for t in css(browser, ".axis .label")]
    for run in (a, b):
        corners = _expected_curve(api, run["id"])
        path = css(browser, f".series[data-series='{run['id']}'] path")[0].get_attribute("d")
        assert path.count("H") == len(corners) - 1, "a step at every improvement, and to the last evaluation"
        row = css(browser, f".compare-table tr[data-run-id='{run['id']}']")[0]
        done = run["counts"]["done"] + run["counts"]["failed"]
        assert int(row.get_attribute("data-spent")) == done == corners[-1][0]
        assert float(row.get_attribute("data-best")) == run["best"]["fitness"] == corners[-1][1]
    # the hover names every run's best so far at that point
    from selenium.webdriver.common.action_chains import ActionChains

    overlay = css(browser, ".chart-svg rect.overlay")[0]
    ActionChains(browser).move_to_element_with_offset(overlay, overlay.size["width"] // 2 - 2, 0).perform()
    tip = wait_for(browser, lambda d: [t for t in css(d, ".tooltip") if t.is_displayed()], what="tooltip")
    assert "cma-small" in tip[0].text and "ga-large" in tip[0].text and "evaluations" in tip[0].text
    shoot(browser, screenshots, "compare-evaluations", ready=lambda d: count(d, ".series") == 2)
    # ... and against generations, from the runs' histories
    css(browser, "[data-axis='generations']")[0].click()
    wait_for(browser, lambda d: count(d, ".chart-host[data-axis='generations'] .series") == 2, what="per generation")
    assert "generation" in [t.text for t in css(browser, ".axis .label")]
    for run in (a, b):
        history = api.get(f"/runs/{run['id']}/history")["generations"]
        path = css(browser, f".series[data-series='{run['id']}'] path")[0].get_attribute("d")
        assert path.count("H") == len(history) - 1
    assert console_errors(browser) == []


def test_compare_page_warns_when_the_runs_problems_differ(browser, screenshots, tmp_path, synth) -> None:
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    with live_server(f"sqlite:///{tmp_path}/differ.db") as url:
        api = synth.Api(url)
        far = api.post("/runs", {"name": "far", "problem": {**loco, "sim": {"duration_s": 10.0}}})
        thrifty = api.post("/runs", {"name": "thrifty", "problem": {**loco, "sim": {"duration_s": 4.0},
                                                                  "objective": {"name": "distance-per-joule"}}})
        same = api.post("/runs", {"name": "same", "problem": {**loco, "sim": {"duration_s": 10.0}}})
        open_page(browser, f"{url}/#/compare?runs={far['id']},{thrifty['id']}")
        box = wait_for(browser, lambda d: css(d, ".notice .warning"), what="the warning")[0]
        assert "score different objectives" in box.text
        assert "sim.duration_s: 10 (far) · 4 (thrifty)" in box.text
        assert "objective.name: distance (far) · distance-per-joule (thrifty)" in box.text
        shoot(browser, screenshots, "compare-different-problems")
        open_page(browser, f"{url}/#/compare?runs={far['id']},{same['id']}")
        wait_for(browser, lambda d: css(d, ".compare-table tbody tr"), what="the runs table")
        assert css(browser, ".notice .warning") == []  # the same problem: nothing to say
        assert console_errors(browser) == []


def test_a_single_evaluation_is_a_narrow_bar_with_units_on_the_axes(browser, tmp_path, synth) -> None:
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    with live_server(f"sqlite:///{tmp_path}/one.db") as url:
        api = synth.Api(url)
        run = api.post("/runs", {"name": "one-per-gen", "problem": loco, "trials": 1})
        synth.post_generation(api, run, 0, 1)
        synth.complete_jobs(api, run["id"], "locomotion")
        open_page(browser, f"{url}/#/runs/{run['id']}")
        wait_for(browser, lambda d: count(d, ".bars rect") == 1, what="the histogram's one bar")
        plot = float(browser.execute_script(
            "return document.querySelector('.bars').closest('svg').getBoundingClientRect().width"))
        bar = float(css(browser, ".bars rect")[0].get_attribute("width"))
        assert bar < plot / 5, "one value is one narrow bar, not the whole width"
        labels = [t.text for t in css(browser, ".axis .label")]
        assert "fitness (m)" in labels and labels.count("fitness (m)") == 2  # curve's y, histogram's x
        assert console_errors(browser) == []


def test_ground_tracks_are_drawn_in_each_trials_start_frame(browser, screenshots, tmp_path, synth) -> None:
    # three trials walking 1 m straight ahead from three different random start headings:
    # in world axes they point three ways; in their start frames all end 1 m forward
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    headings = [0.0, 2.0, -2.5]
    with live_server(f"sqlite:///{tmp_path}/frame.db") as url:
        api = synth.Api(url)
        run = api.post("/runs", {"name": "headings", "problem": loco, "trials": 3})
        (ev_id,) = synth.post_generation(api, run, 0, 1)
        for job in api.claim(run["id"], 3):
            a = headings[job["trial"]]
            path = [[2.0 * k, 0.1 * k * math.cos(a), 0.1 * k * math.sin(a)] for k in range(11)]
            metrics = {"distance": 1.0, "path": path, "initial_heading_rad": a}
            body = {"worker_id": WORKER, "lease_token": job["lease_token"], "fitness": 1.0,
                    "metrics": metrics, "wall_time_s": 0.01}
            assert api.post(f"/jobs/{job['job_id']}/result", body)["accepted"]
        open_page(browser, f"{url}/#/evaluations/{ev_id}")
        wait_for(browser, lambda d: count(d, ".track") == 3, what="3 ground tracks")
        origin = css(browser, "path.origin")[0].get_attribute("d")  # "M{x-6},{y}h12M{x},{y-6}v12"
        ox, oy = (float(v) for v in origin.split("h")[0][1:].split(","))
        ox += 6
        ends = [track.find_elements("css selector", "circle")[1] for track in css(browser, ".track")]
        at = [(float(e.get_attribute("cx")), float(e.get_attribute("cy"))) for e in ends]
        assert all(abs(cy - oy) < 1.0 and cx > ox + 10 for cx, cy in at), f"every trial ends ahead: {at}"
        assert all("ended 1.00 m forward" in e.get_attribute("textContent") for e in ends)
        labels = [t.text for t in css(browser, ".axis .label")]
        assert "forward (m)" in labels and "left (m)" in labels
        assert "start frame" in css(browser, "figcaption")[0].text
        shoot(browser, screenshots, "evaluation-start-frame")
        assert console_errors(browser) == []


def test_a_coevolution_umbrella_run_says_what_it_is_and_links_its_best_body_run(
    browser, screenshots, tmp_path, synth
) -> None:
    # the umbrella has no evaluations of its own; its document names the body runs' scores
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    with live_server(f"sqlite:///{tmp_path}/umbrella.db") as url:
        api = synth.Api(url)
        umbrella = api.post("/runs", {"name": "coevolve", "problem": loco, "trials": 1, "budget": {"max_evaluations": 20}})
        bodies = [api.post("/runs", {"name": f"{umbrella['id']}/g0/b{k}", "problem": loco, "trials": 1})
                  for k in range(2)]
        told = [{"generation": 0, "run_id": b["id"], "fitness": f, "evaluations": 4}
                for b, f in zip(bodies, [0.4, 0.9], strict=True)]
        document = {"format": "modgait-coevolution", "config": {"loop": "map-elites"},
                    "evaluations": 8, "told": told}
        api.put_artifact(umbrella["id"], "coevolution.json", json.dumps(document).encode(), "application/json")
        open_page(browser, f"{url}/#/runs/{umbrella['id']}")
        wait_for(browser, lambda d: count(d, ".umbrella a.best-body-run") == 1, what="best body run link")
        line = css(browser, ".umbrella")[0].text
        assert "umbrella run of a co-evolution (map-elites): it has no evaluations of its own" in line
        assert "2 finished, 8 evaluations" in line and f"Best body run: {bodies[1]['id']} (fitness 0.9" in line
        # its counts are its body runs', not the zeros of a run that has no evaluations
        stats = wait_for(browser, lambda d: css(d, ".umbrella-counts"), what="the umbrella's counts")[0].text.lower()
        assert "8 / 20" in stats and "progress (body runs' evaluations)" in stats and "pending" not in stats
        assert css(browser, "[data-count='body runs finished']")[0].text == "2"
        assert css(browser, "#best-fitness")[0].text.startswith("0.9")
        # its curve card points at the outer loop, not at a task manager that "has not posted"
        def page(d: Any) -> str:
            return d.find_element("tag name", "body").text

        wait_for(browser, lambda d: "the outer loop's learning curve is printed by" in page(d), what="curve note")
        assert "has not posted a generation" not in page(browser)
        shoot(browser, screenshots, "run-coevolution-umbrella")
        css(browser, ".umbrella a.best-body-run")[0].click()
        wait_for(browser, lambda d: d.current_url.endswith(f"#/runs/{bodies[1]['id']}"), what="body run URL")
        wait_for(browser, lambda d: "g0/b1" in css(d, "h1")[0].text, what="body run page")
        assert count(browser, ".umbrella p") == 0, "a body run is no umbrella"
        assert console_errors(browser) == []


def test_a_coevolution_shows_its_archive_grid_best_bodies_and_outer_curve(
    browser, screenshots, tmp_path, synth
) -> None:
    # the umbrella's view artifact as the driver writes it, from a loop told four preset bodies
    from modgait.sim.robot.presets import cross_body, hexapod_body, quadruped_body, snake_body
    from modgait.taskmanager.coevolution import MapElites, MapElitesOptions
    from modgait.taskmanager.coevolution.elites import archive_stats, archive_view

    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    presets = [snake_body(4), quadruped_body(), cross_body(), hexapod_body()]
    fitnesses = [0.1, -0.2, 0.5, 0.9]
    loop = MapElites(0, MapElitesOptions(bins=(6, 6)))
    with live_server(f"sqlite:///{tmp_path}/archive.db") as url:
        api = synth.Api(url)
        umbrella = api.post("/runs", {"name": "coevolve", "problem": loco, "trials": 1})
        bodies = [api.post("/runs", {"name": f"{umbrella['id']}/g0/b{k}", "problem": loco, "trials": 1})
                  for k in range(4)]
        loop._pending = [(b, None) for b in presets]
        loop.tell(presets, fitnesses, [{"params": [0.0], "fitness": f} for f in fitnesses])
        told = [{"generation": 0, "index": k, "run_id": b["id"], "fitness": f, "evaluations": 4}
                for k, (b, f) in enumerate(zip(bodies, fitnesses, strict=True))]
        document = {"format": "modgait-coevolution", "version": 1, "config": {"loop": "map-elites", "budget": 16},
                    "loop": loop.to_state(), "evaluations": 16, "told": told, "stop": "budget",
                    "curve": [{"generation": 0, "best": 0.9, **archive_stats(loop)}],
                    "held_out": {bodies[3]["id"]: {"validation_id": None, "trials": 3, "status": "done",
                                                   "score": 0.8, "scores": [0.8, 0.8, 0.8]}}}
        view = archive_view(document)
        api.put_artifact(umbrella["id"], "coevolution.json", json.dumps(document).encode(), "application/json")
        api.put_artifact(umbrella["id"], "coevolution-archive.json", json.dumps(view).encode(), "application/json")
        api.put_artifact(bodies[3]["id"], "best.gif", synth.tiny_gif(), "image/gif")
        open_page(browser, f"{url}/#/runs/{umbrella['id']}")

        # the grid: 6 x 6 cells, the 4 elites' cells filled, each with its body drawn small
        wait_for(browser, lambda d: count(d, ".archive .archive-cell") == 4, what="the archive's cells")
        assert count(browser, ".archive .archive-empty") == 36
        cells = {c.get_attribute("data-cell"): c for c in css(browser, ".archive .archive-cell")}
        assert set(cells) == {",".join(map(str, e["cell"])) for e in view["elites"]}
        hexapod = next(e for e in view["elites"] if e["run_id"] == bodies[3]["id"])
        drawn = cells[",".join(map(str, hexapod["cell"]))]
        assert len(drawn.find_elements("css selector", ".body-sketch rect")) == len(hexapod["modules"])
        colours = {c.get_attribute("data-fitness"): c.find_element("css selector", "rect").get_attribute("fill")
                   for c in cells.values()}
        assert colours["0.9"] == "rgb(253,231,37)" and colours["-0.2"] == "rgb(68,1,84)"  # the legend's ends
        legend = css(browser, ".archive-legend")[0].text
        assert "fitness -0.2" in legend and "0.9" in legend and "hinge" in legend
        assert "4 of 36 cells hold an elite" in css(browser, ".archive")[0].text
        # the best bodies: best first, with held-out score and the rendered gait where there is one
        wait_for(browser, lambda d: count(d, ".best-body img.gait-small") == 1, what="the best body's gait")
        ranked = css(browser, ".best-body")
        assert [b.get_attribute("data-run-id") for b in ranked] == [bodies[3]["id"], bodies[2]["id"], bodies[0]["id"]]
        assert "held-out 0.8 (3 trials)" in ranked[0].text and "no held-out score" in ranked[1].text
        assert f"modgait render {bodies[2]['id']}" in ranked[1].text
        # the outer loop's curve replaces the pointer to `runs show`
        curve = next(c for c in css(browser, ".card") if "Learning curve of the outer loop" in c.text)
        wait_for(browser, lambda d: len(curve.find_elements("css selector", "[data-series='qd_score'] circle")) == 1,
                 what="the QD-score point")
        assert "the outer loop's learning curve is printed by" not in curve.text
        shoot(browser, screenshots, "run-coevolution-archive")
        # the screenshots' widths redrew the grid: find the cell again
        css(browser, f".archive .archive-cell[data-run-id='{bodies[3]['id']}']")[0].click()
        wait_for(browser, lambda d: d.current_url.endswith(f"#/runs/{bodies[3]['id']}"), what="the cell's body run")
        assert console_errors(browser) == []


def test_compare_picker_chooses_runs(compare_live, browser) -> None:
    a, b, c = compare_live["runs"]
    open_page(browser, f"{compare_live['url']}/#/compare")
    wait_for(browser, lambda d: count(d, ".pick input[type=checkbox]") == 3, what="the runs to pick from")
    assert count(browser, ".series") == 0
    for run in (a, c):
        css(browser, f".pick input[value='{run['id']}']")[0].click()
    css(browser, ".picker button[type=submit]")[0].click()
    wait_for(browser, lambda d: count(d, ".series") == 2, what="the two picked runs")
    assert f"runs={a['id']},{c['id']}" in browser.current_url or f"runs={c['id']},{a['id']}" in browser.current_url
    assert {s.get_attribute("data-series") for s in css(browser, ".series")} == {a["id"], c["id"]}
    # an unknown run id is reported, the others still drawn
    open_page(browser, f"{compare_live['url']}/#/compare?runs={b['id']},nope")
    wait_for(browser, lambda d: count(d, ".series") == 1 and count(d, ".notice .error") == 1, what="error + curve")
    assert console_errors(browser, allow=("404",)) == []


def test_run_page_download_buttons_fetch_the_exports(compare_live, browser) -> None:
    import requests

    run = compare_live["runs"][1]
    open_page(browser, f"{compare_live['url']}/#/runs/{run['id']}")
    for fmt in ("csv", "jsonl"):
        button = wait_for(browser, lambda d, f=fmt: css(d, f"[data-export='{f}']"), what=f"{fmt} button")[0]
        button.click()
        size = wait_for(browser, lambda d, f=fmt: css(d, f"[data-export='{f}']")[0].get_attribute("data-bytes"),
                        what=f"{fmt} downloaded")
        body = requests.get(f"{compare_live['url']}/api/v1/runs/{run['id']}/export", params={"format": fmt}, timeout=30)
        assert int(size) == len(body.content) > 0
    link = css(browser, ".downloads a[href^='#/compare']")[0]
    assert link.get_attribute("href").endswith(f"#/compare?runs={run['id']}")
    assert console_errors(browser) == []


def test_workers_page_says_why_jobs_wait(browser, screenshots, tmp_path) -> None:
    """A run needing a controller no live worker has: the workers page says so."""
    from modgait.protocol.client import ApiClient

    with live_server(f"sqlite:///{tmp_path}/m.db") as url, ApiClient(str(url)) as client:
        problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "lsm"}}
        run = client.create_run({"name": "lsm-waits", "problem": problem, "algorithm": {"name": "random"}})
        client.post_evaluations(run["id"], 0, "g0", [[0.0] * run["dimension"]] * 2)
        got = client.claim_jobs("lab-1-1-0", 1, 0.0, plugins=["controller:cpg", "objective:distance"])
        assert got["jobs"] == []  # it cannot run the lsm run, so it gets nothing
        open_page(browser, f"{url}/#/workers")
        box = wait_for(browser, lambda d: css(d, ".waiting-runs"), what="waiting box")[0]
        assert "lsm-waits" in box.text and "controller:lsm" in box.text and "2 evaluations waiting" in box.text
        shoot(browser, screenshots, "workers-waiting")
        assert console_errors(browser) == []


# ---------------------------------------------------------------- held-out validations
@pytest.fixture(scope="module")
def validated_live(tmp_path_factory, synth):
    """Two finished benchmark runs, the first validated (its best two on held-out trials)."""
    db = tmp_path_factory.mktemp("validated") / "modgait.db"
    with live_server(f"sqlite:///{db}") as url:
        api = synth.Api(url)
        runs = []
        for name, seed in (("validated", 1), ("plain", 2)):
            run = api.post("/runs", {"name": name, "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},
                                     "algorithm": {"name": "random", "options": {}}, "budget": {"max_evaluations": 8},
                                     "trials": 2, "seed": seed})
            synth.post_generation(api, run, 0, 8)
            synth.complete_jobs(api, run["id"], "benchmark")
            api.patch_run(run["id"], status="finished")
            runs.append(api.get(f"/runs/{run['id']}"))
        made = api.post(f"/runs/{runs[0]['id']}/validations", {"top": 2})
        synth.complete_jobs(api, made["id"], "benchmark")
        (done,) = api.get(f"/runs/{runs[0]['id']}/validations")["validations"]
        yield {"url": str(url), "runs": runs, "validation": done}


def test_run_and_compare_pages_show_the_held_out_scores(validated_live, browser, screenshots) -> None:
    (a, b), done = validated_live["runs"], validated_live["validation"]
    url = validated_live["url"]
    open_page(browser, f"{url}/#/runs/{a['id']}")
    wait_for(browser, lambda d: count(d, ".validation-table tbody tr") == 2, what="the validation table")
    scores = [r.get_attribute("data-score") for r in css(browser, ".validation-table tbody tr")]
    assert done["status"] == "done" and scores == [str(v["score"]) for v in done["vectors"]]
    shoot(browser, screenshots, "run-validated", ready=lambda d: count(d, ".validation-table tbody tr") == 2)
    open_page(browser, f"{url}/#/runs/{b['id']}")
    wait_for(browser, lambda d: f"modgait validate {b['id']}" in d.find_element("css selector", "body").text,
             what="the validate command")
    open_page(browser, f"{url}/#/runs/{done['id']}")
    wait_for(browser, lambda d: count(d, f".validates a[href='#/runs/{a['id']}']") == 1, what="the link to the validated run")
    open_page(browser, f"{url}/#/compare?runs={a['id']},{b['id']}")
    wait_for(browser, lambda d: count(d, ".compare-table tbody tr") == 2, what="the compare table")
    held = {r.get_attribute("data-run-id"): r.find_element("css selector", "[data-held-out]").get_attribute("data-held-out")
            for r in css(browser, ".compare-table tbody tr")}
    assert held == {a["id"]: str(done["vectors"][0]["score"]), b["id"]: ""}
    assert console_errors(browser) == []


def test_a_multi_objective_run_shows_its_pareto_front_with_units(browser, tmp_path, synth) -> None:
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
            "objectives": [{"name": "distance"}, {"name": "energy"}, {"name": "distance-per-joule"}]}
    # (distance, -energy, distance-per-joule): 0, 1 and 3 on the 3-D front, 2 dominated by 1
    values = [[1.0, -1.0, 0.2], [2.0, -2.0, 0.5], [1.5, -3.0, 0.4], [3.0, -6.0, 0.45]]
    with live_server(f"sqlite:///{tmp_path}/front.db") as url:
        api = synth.Api(url)
        run = api.post("/runs", {"name": "speed-vs-energy", "problem": loco, "trials": 1,
                                 "algorithm": {"name": "optuna-nsga2", "options": {"population_size": 4}}})
        ids = synth.post_generation(api, run, 0, 4)
        for job in api.claim(run["id"], 4):
            v = values[ids.index(job["evaluation_id"])]
            api.post(f"/jobs/{job['job_id']}/result",
                     {"worker_id": synth.WORKER, "lease_token": job["lease_token"], "fitness": v[0], "fitnesses": v})
        open_page(browser, f"{url}/#/runs/{run['id']}")
        wait_for(browser, lambda d: count(d, ".front-dots circle") == 4, what="the front's four points")
        assert count(browser, ".front-dots circle.front") == 3 and count(browser, ".front-dots circle.dominated") == 1
        assert css(browser, ".front-line")[0].get_attribute("d").startswith("M")
        labels = [t.text for t in css(browser, ".axis .label")]
        assert "distance (m)" in labels and "energy (J)" in labels
        # three objectives: the axes are chosen; the y axis switched to distance per joule
        from selenium.webdriver.support.ui import Select

        Select(css(browser, "select[name='front-y']")[0]).select_by_index(2)
        wait_for(browser, lambda d: "distance-per-joule (m/J)" in [t.text for t in css(d, ".axis .label")],
                 what="the chosen y axis")
        assert console_errors(browser) == []
        # an evaluation's page gives each objective's value with its unit
        open_page(browser, f"{url}/#/evaluations/{ids[1]}")
        wait_for(browser, lambda d: count(d, ".stat.objective") == 3, what="the objectives' values")
        labels = browser.execute_script(  # as written: the stats' labels are shown in capitals by CSS
            "return [...document.querySelectorAll('.stat.objective .stat-label')].map((e) => e.textContent)")
        assert labels == ["distance (m)", "energy (J)", "distance-per-joule (m/J)"]
        assert [t.text for t in css(browser, ".stat.objective .stat-value")][1].startswith("-2")
        assert console_errors(browser) == []


def test_a_pruned_evaluation_shows_its_bound_as_a_bound(browser, screenshots, tmp_path, synth) -> None:
    """A run whose batch set prune_below: the run page counts the pruned evaluation and the
    evaluation page gives its upper bound as a bound, never as its fitness."""
    with live_server(f"sqlite:///{tmp_path}/pruned.db") as url:
        api = synth.Api(url)
        run = api.post("/runs", {"name": "pruned", "trials": 3,
                                 "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}})
        ids = api.post(f"/runs/{run['id']}/evaluations", {"params": [[0.1] * 3, [0.2] * 3], "prune_below": -1.0})["ids"]
        for job in api.claim(run["id"], 6):  # both first trials, then the second one's others
            fitness = -3.5 if job["evaluation_id"] == ids[0] else -0.5
            api.post(f"/jobs/{job['job_id']}/result", {"worker_id": WORKER, "lease_token": job["lease_token"],
                                                    "fitness": fitness})
        api.patch_run(run["id"], status="finished")
        open_page(browser, f"{url}/#/runs/{run['id']}")
        wait_for(browser, lambda d: css(d, "[data-count='pruned']"), what="the pruned count")
        assert css(browser, "[data-count='pruned']")[0].text == "1"
        assert css(browser, "#best-fitness")[0].get_attribute("data-fitness") == "-0.5"
        open_page(browser, f"{url}/#/evaluations/{ids[0]}")
        bound = wait_for(browser, lambda d: css(d, "[data-bound]"), what="the upper bound")[0]
        assert bound.text == "≤ -3.5" and bound.get_attribute("data-bound") == "-3.5"
        assert "upper bound, not a fitness" in browser.execute_script("return document.body.textContent")
        assert not css(browser, "[data-fitness]")
        shoot(browser, screenshots, "evaluation-pruned")
        assert console_errors(browser) == []
