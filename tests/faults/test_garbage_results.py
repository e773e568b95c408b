"""A worker that posts garbage changes nothing it should not.

A misbehaving client ("evil") claims a job of the fixed-seed run and then posts NaN,
infinities, wrong types, results for jobs that do not exist, results in another worker's
name, and finally a made-up result after its lease was lost to another worker. Each is
refused with the contract's error JSON; the job it held is redone by an honest client,
and the run ends exactly like the undisturbed reference.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
import requests

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

EVIL = "evil-host-1-0"
HONEST = "honest-host-2-0"

# (raw JSON body, expected status) for a result on a job `evil` holds (%(w)s: its worker id,
# %(t)s: its lease's secret).
GARBAGE_RESULTS = [
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": NaN}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": Infinity}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": -Infinity}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 1e999}', 400),  # parses to inf
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": "0.5"}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": true}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": [0.5]}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": {"$gt": 0}}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5, "error": "both"}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s"}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5, "metrics": {"distance": NaN}}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5, "metrics": [1, 2]}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5, "wall_time_s": -1}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5, "status": "done"}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "error": ""}', 400),
    ('{"worker_id": {"$gt": ""}, "lease_token": "%(t)s", "fitness": 0.5}', 400),
    ('{"worker_id": "%(w)s", "fitness": 0.5}', 400),  # no lease secret
    ('{"worker_id": "%(w)s", "lease_token": {"$ne": ""}, "fitness": 0.5}', 400),
    ('{"worker_id": "%(w)s", "lease_token": "%(t)s", "fitness": 0.5', 400),  # truncated
    ("[]", 400),
    ("null", 400),
    ('"%(w)s"', 400),
]


def post(c: Any, path: str, body: str | dict[str, Any]) -> requests.Response:
    if isinstance(body, str):
        return c.http.post(f"{c.url}/api/v1{path}", data=body.encode(),
                           headers={"Content-Type": "application/json"}, timeout=30)
    return c.http.post(f"{c.url}/api/v1{path}", json=body, timeout=30)


def error_code(resp: requests.Response) -> str:
    body = resp.json()
    assert set(body) == {"error"} and {"code", "message"} <= set(body["error"]), body
    assert "Traceback" not in resp.text
    return body["error"]["code"]


def claim(c: Any, worker_id: str, run_id: str, max_jobs: int) -> list[dict[str, Any]]:
    resp = post(c, "/jobs/claim", {"worker_id": worker_id, "max_jobs": max_jobs, "wait_s": 10, "run_id": run_id})
    assert resp.status_code == 200, resp.text
    return resp.json()["jobs"]


def trial_of(c: Any, job: dict[str, Any]) -> dict[str, Any]:
    ev = c.get(f"/evaluations/{job['evaluation_id']}")
    return next(t for t in ev["trials"] if t["trial"] == job["trial"])


def test_garbage_from_a_worker_changes_nothing(cluster: Any, reference: Any) -> None:
    from modgait import sim  # the honest client computes trials exactly like a worker

    c = cluster
    c.start_server()
    tm = c.start_optimise()
    run_id = c.wait_run_id()
    c.wait_until(lambda: (c.counts(run_id) or {}).get("pending"), 30, "first generation posted", proc=tm)

    (job,) = claim(c, EVIL, run_id, 1)
    job_id = job["job_id"]
    for template, status in GARBAGE_RESULTS:
        body = template % {"w": EVIL, "t": job["lease_token"]} if "%(" in template else template
        resp = post(c, f"/jobs/{job_id}/result", body)
        assert resp.status_code == status, f"{body}: {resp.status_code} {resp.text}"
        error_code(resp)

    # jobs that do not exist, or are not evil's
    evil = {"worker_id": EVIL, "lease_token": job["lease_token"]}
    unknown = post(c, f"/jobs/{'0' * 32}-0/result", {**evil, "fitness": 0.5})
    assert unknown.status_code == 404 and error_code(unknown) == "not_found"
    for bad_id in ("..%2F..%2Fetc%2Fpasswd", "%24gt", "x" * 300):
        resp = post(c, f"/jobs/{bad_id}/result", {**evil, "fitness": 0.5})
        assert resp.status_code == 404, (bad_id, resp.status_code, resp.text)
        error_code(resp)
    for path in (f"/jobs/{job_id}/result", f"/jobs/{job_id}/heartbeat"):
        # another worker id with evil's secret, or evil's id with a made-up secret
        for lease in ({**evil, "worker_id": "mallory-3-0"}, {**evil, "lease_token": "A" * 43}):
            body = {**lease, "fitness": 0.5} if path.endswith("result") else lease
            resp = post(c, path, body)
            assert resp.status_code == 409 and error_code(resp) == "lease_lost", resp.text

    held = trial_of(c, job)
    assert (held["status"], held["fitness"], held["worker_id"], held["attempts"]) == ("running", None, EVIL, 1)

    # evil goes quiet past its lease; an honest client claims everything pending, evil's job too
    time.sleep(c.lease_s + 0.5)
    jobs = claim(c, HONEST, run_id, 100)
    retaken = [j for j in jobs if j["job_id"] == job_id]
    assert retaken and retaken[0]["attempt"] == 2, "the expired lease went to the next claim"

    late = post(c, f"/jobs/{job_id}/result", {**evil, "fitness": 1e6})
    assert late.status_code == 409 and error_code(late) == "lease_lost", late.text
    beat = post(c, f"/jobs/{job_id}/heartbeat", evil)
    assert beat.status_code == 409 and error_code(beat) == "lease_lost"

    for j in jobs:
        result = sim.evaluate(j["problem"], j["params"], j["seed"])
        resp = post(c, f"/jobs/{j['job_id']}/result",
                    {"worker_id": HONEST, "lease_token": j["lease_token"], "fitness": result.fitness,
                     "metrics": result.metrics})
        assert resp.status_code == 200 and resp.json() == {"accepted": True}, resp.text

    # results for a finished job are acknowledged and ignored
    for body in ({**evil, "fitness": 1e6}, {**evil, "error": "boom"},
                 {"worker_id": HONEST, "lease_token": retaken[0]["lease_token"], "fitness": -5.0}):
        resp = post(c, f"/jobs/{job_id}/result", body)
        assert resp.status_code == 200 and resp.json() == {"accepted": False}, resp.text

    c.start_worker()  # the rest of the run, done by a real worker
    c.finish(tm)
    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    final = trial_of(c, job)
    assert (final["worker_id"], final["attempts"]) == (HONEST, 2)
    assert final["fitness"] != 1e6
    workers = {w["worker_id"]: w for w in c.get("/workers")["workers"]}
    assert workers[EVIL]["jobs_done"] == 0
