"""Long polls never take every thread: beyond the slots a claim answers at once."""

from __future__ import annotations

import threading
import time

import pytest
from modgait.server import create_app


@pytest.fixture
def app_config(tmp_path):
    return {"STORE_URL": f"sqlite:///{tmp_path}/m.db", "LONGPOLL_SLOTS": 2, "BUSY_RETRY_S": 1.5}


def test_slots_limit_waiting_claims(app):
    slots = app.extensions["modgait"].slots
    claim = {"worker_id": "w-1-0", "wait_s": 30, "max_jobs": 1}
    waited = []

    def wait_for_work():
        waited.append(app.test_client().post("/api/v1/jobs/claim", json=claim).json)

    waiters = [threading.Thread(target=wait_for_work) for _ in range(2)]
    for t in waiters:
        t.start()
    deadline = time.monotonic() + 30
    while slots.waiting < 2:  # both long polls hold their slot (no timing: we wait for the state)
        assert time.monotonic() < deadline, "the two claims never waited"
        time.sleep(0.01)
    client = app.test_client()
    for _ in range(3):
        start = time.monotonic()
        resp = client.post("/api/v1/jobs/claim", json=claim)
        assert time.monotonic() - start < 10  # told at once, not after its 30 s wait
        assert resp.json == {"jobs": [], "retry_after_s": 1.5} and resp.headers.get("Retry-After") == "2"
    run = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}}).json
    client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.0, 0.0], [0.5, 0.5]]})
    for t in waiters:  # the new work wakes the waiting claims
        t.join(timeout=25)
    assert [len(body["jobs"]) for body in waited] == [1, 1]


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
