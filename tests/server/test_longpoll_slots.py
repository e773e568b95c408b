"""Long polls never take every thread: beyond the slots a claim answers at once."""

from __future__ import annotations

import threading
import time

import pytest

from server import create_app


@pytest.fixture
def app_config(tmp_path):
    return {"STORE_URL": f"sqlite:///{tmp_path}/m.db", "LONGPOLL_SLOTS": 2, "BUSY_RETRY_S": 1.5}


def test_slots_limit_waiting_claims(app):
    results = []

    def poll():
        start = time.monotonic()
        resp = app.test_client().post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "wait_s": 1.0})
        results.append((time.monotonic() - start, resp.json, resp.headers.get("Retry-After")))

    threads = [threading.Thread(target=poll) for _ in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    waited = [r for r in results if r[1].get("retry_after_s") is None]
    told = [r for r in results if r[1].get("retry_after_s") is not None]
    assert len(waited) == 2 and all(r[0] >= 0.9 for r in waited)
    assert len(told) == 3 and all(r[0] < 0.5 and r[1] == {"jobs": [], "retry_after_s": 1.5} and r[2] == "2" for r in told)


def test_unlimited_by_default(tmp_path):
    app = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"})
    assert app.extensions["modgait"].slots.limit is None


def test_busy_wait_says_when_to_retry(app):
    client = app.test_client()
    run = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}}).json
    ids = client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.0, 0.0]]}).json["ids"]
    slots = app.extensions["modgait"].slots
    with slots.slot(), slots.slot():  # both slots taken
        start = time.monotonic()
        body = client.post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 30}).json
    assert time.monotonic() - start < 10  # answered at once, not after the 30 s wait
    assert body == {"done": [], "pending": ids, "retry_after_s": 1.5}
