"""Evaluations endpoints, including the evaluations/wait long poll."""

from __future__ import annotations

import json
import threading
import time

from modgait.protocol.wire import EvaluationList, WaitResponse

V = [0.1, 0.2, 0.3]


def test_post_is_idempotent_per_batch_key(client, make_run, error_of):
    run = make_run()
    url = f"/api/v1/runs/{run['id']}/evaluations"
    first = client.post(url, json={"generation": 3, "batch_key": "g3", "params": [V, V]})
    again = client.post(url, json={"generation": 3, "batch_key": "g3", "params": [V, V]})
    assert (first.status_code, again.status_code) == (201, 200)
    assert first.json == again.json and len(first.json["ids"]) == 2
    assert client.get(f"/api/v1/runs/{run['id']}").json["counts"]["pending"] == 2
    error_of(client.post(url, json={"generation": 3, "batch_key": "g3", "params": [V]}), 409, "batch_key_conflict")


def test_post_checks_dimension_and_run(client, make_run, error_of):
    run = make_run()
    url = f"/api/v1/runs/{run['id']}/evaluations"
    err = error_of(client.post(url, json={"params": [V, [0.1, 0.2]]}), 400, "invalid_argument")
    assert "dimension 3" in err["message"]
    error_of(client.post("/api/v1/runs/abcdef/evaluations", json={"params": [V]}), 404, "not_found")
    client.patch(f"/api/v1/runs/{run['id']}", json={"status": "finished"})
    error_of(client.post(url, json={"params": [V]}), 409, "run_closed")


def test_get_and_list(client, make_run, post_evals, error_of):
    run = make_run(trials=2)
    ids = post_evals(run["id"], [V, V, V], generation=1)
    ev = client.get(f"/api/v1/evaluations/{ids[1]}").json
    assert ev["index"] == 1 and ev["generation"] == 1 and len(ev["trials"]) == 2
    body = EvaluationList.model_validate(client.get(f"/api/v1/runs/{run['id']}/evaluations?generation=1&limit=2").json)
    assert [e.id for e in body.evaluations] == ids[:2] and body.next_cursor
    rest = client.get(f"/api/v1/runs/{run['id']}/evaluations?generation=1&limit=2&cursor={body.next_cursor}").json
    assert [e["id"] for e in rest["evaluations"]] == ids[2:] and rest["next_cursor"] is None
    assert client.get(f"/api/v1/runs/{run['id']}/evaluations?status=done&sort=-fitness").json["evaluations"] == []
    error_of(client.get(f"/api/v1/evaluations/{'f' * 32}"), 404, "not_found")
    error_of(client.get(f"/api/v1/runs/{run['id']}/evaluations?sort=params"), 400, "invalid_query")
    error_of(client.get(f"/api/v1/runs/{run['id']}/evaluations?cursor=AAAA"), 400, "invalid_query")


def test_wait_times_out_with_pending(client, make_run, post_evals):
    run = make_run()
    ids = post_evals(run["id"], [V])
    start = time.monotonic()
    body = WaitResponse.model_validate(client.post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 0.3}).json)
    assert 0.25 <= time.monotonic() - start < 3
    assert body.done == [] and body.pending == ids


def test_wait_unknown_id(client, error_of):
    error_of(client.post("/api/v1/evaluations/wait", json={"ids": ["nope"], "timeout_s": 1}), 404, "not_found")


def test_wait_answers_as_soon_as_all_are_done(app, make_run, post_evals):
    run = make_run(trials=1)
    ids = post_evals(run["id"], [V, V])
    out: dict = {}

    def waiter():
        start = time.monotonic()
        out["body"] = app.test_client().post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 20}).json
        out["elapsed"] = time.monotonic() - start

    thread = threading.Thread(target=waiter)
    thread.start()
    time.sleep(0.3)
    other = app.test_client()
    jobs = other.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 5}).json["jobs"]
    other.post(f"/api/v1/jobs/{jobs[0]['job_id']}/result", json={"lease_token": jobs[0]["lease_token"], "worker_id": "w-1-0", "fitness": 1.0})
    time.sleep(0.2)
    assert "body" not in out  # one of two done: still waiting
    done_at = time.monotonic()
    other.post(f"/api/v1/jobs/{jobs[1]['job_id']}/result", json={"lease_token": jobs[1]["lease_token"], "worker_id": "w-1-0", "fitness": 2.0})
    thread.join(timeout=25)
    assert out["elapsed"] < 10
    assert time.monotonic() - done_at < 10  # woken by the result, not by the 20 s timeout
    assert {e["id"] for e in out["body"]["done"]} == set(ids) and out["body"]["pending"] == []


def test_wait_wakes_when_the_run_is_cancelled(app, make_run, post_evals):
    run = make_run(trials=1)
    ids = post_evals(run["id"], [V, V])
    out: dict = {}

    def waiter():
        out["body"] = app.test_client().post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 20}).json

    thread = threading.Thread(target=waiter)
    thread.start()
    time.sleep(0.3)
    assert "body" not in out
    cancelled_at = time.monotonic()
    resp = app.test_client().patch(f"/api/v1/runs/{run['id']}", json={"status": "cancelled"})
    assert resp.json["counts"]["cancelled"] == 2
    thread.join(timeout=25)
    assert time.monotonic() - cancelled_at < 10  # woken by the PATCH, not by the 20 s timeout
    body = WaitResponse.model_validate(out["body"])
    assert body.pending == [] and [e.status for e in body.done] == ["cancelled", "cancelled"]
    # and any later wait for them answers at once
    start = time.monotonic()
    again = app.test_client().post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 20}).json
    assert time.monotonic() - start < 10 and again["pending"] == []


def test_fields_summary_leaves_out_trial_metrics(client, make_run, post_evals, error_of):
    run = make_run(trials=2)
    ids = post_evals(run["id"], [V, V])
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 4}).json["jobs"]
    path = [[0.1 * i, 0.0, 0.0] for i in range(200)]
    for job in jobs:
        client.post(f"/api/v1/jobs/{job['job_id']}/result", json={"lease_token": job["lease_token"], "worker_id": "w-1-0", "fitness": 0.5, "metrics": {"path": path}})
    url = f"/api/v1/runs/{run['id']}/evaluations"
    full = client.get(url + "?status=done")
    summary = client.get(url + "?status=done&fields=summary")
    assert len(summary.get_data()) * 5 < len(full.get_data())
    body = EvaluationList.model_validate(summary.json)
    assert [e.id for e in body.evaluations] == ids
    for ev in summary.json["evaluations"]:
        assert ev["fitness"] == 0.5 and len(ev["trials"]) == 2
        for trial in ev["trials"]:
            assert "metrics" not in trial
            assert trial["fitness"] == 0.5 and trial["status"] == "done" and trial["worker_id"] == "w-1-0"
            assert isinstance(trial["seed"], int)
    assert all(t["metrics"] == {"path": path} for e in full.json["evaluations"] for t in e["trials"])
    waited = client.post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 1, "fields": "summary"}).json
    assert waited["done"] == summary.json["evaluations"]
    error_of(client.get(url + "?fields=metrics"), 400, "invalid_query")
    error_of(client.post("/api/v1/evaluations/wait", json={"ids": ids, "fields": "none"}), 400, "invalid_body")


def test_a_batch_heavier_than_its_run_allows_is_refused_before_it_is_parsed(client, make_run, error_of, monkeypatch):
    """Issue 33, item 4: an 8.4 MB body of params took 3.4 s of CPU and 278 MB before it was
    refused. A run's dimension bounds what a valid batch weighs: more is 413, unparsed."""
    import modgait.server.validation as validation
    from modgait.protocol.wire import batch_body_bytes

    run = make_run()  # dimension 3
    body = json.dumps({"params": [[0.123456789] * 3] * 40_000})
    assert batch_body_bytes(3) < len(body) < 8 * 1024 * 1024
    parsed = []
    monkeypatch.setattr(validation, "loads_strict", lambda data: parsed.append(1))
    resp = client.post(f"/api/v1/runs/{run['id']}/evaluations", data=body, content_type="application/json")
    error_of(resp, 413, "payload_too_large")
    assert parsed == []


def test_metrics_over_64_kb_are_refused(client, make_run, post_evals, error_of):
    run = make_run(trials=1)
    post_evals(run["id"], [V])
    job = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0"}).json["jobs"][0]
    body = {"worker_id": "w-1-0", "lease_token": job["lease_token"], "fitness": 1.0, "metrics": {"blob": "x" * 70_000}}
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body), 400, "invalid_body")
    body["metrics"] = {"blob": "x" * 60_000}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}


def test_a_wait_answers_at_most_a_page_of_metrics(client, make_run, post_evals, monkeypatch):
    """Issue 33, item 4: a wait for 10,000 finished evaluations answered all their metrics
    at once. Beyond the budget they are pending, and the next wait brings them."""
    import modgait.server.store.base as base

    monkeypatch.setattr(base, "MAX_PAGE_METRICS_BYTES", 10_000)
    run = make_run(trials=1)
    ids = post_evals(run["id"], [V] * 5)
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 5}).json["jobs"]
    results = [{"job_id": j["job_id"], "lease_token": j["lease_token"], "fitness": 1.0, "metrics": {"b": "x" * 4000}}
               for j in jobs]  # fmt: skip
    client.post("/api/v1/jobs/results", json={"worker_id": "w-1-0", "results": results})
    seen: list[str] = []
    for _ in range(5):
        answer = client.post("/api/v1/evaluations/wait", json={"ids": [i for i in ids if i not in seen], "timeout_s": 0}).json
        seen += [ev["id"] for ev in answer["done"]]
        assert len(answer["done"]) <= 2
        if not answer["pending"]:
            break
    assert sorted(seen) == sorted(ids)
    summary = client.post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 0, "fields": "summary"}).json
    assert len(summary["done"]) == 5  # no metrics: no budget to spend


def test_prune_below_is_a_finite_number_of_a_min_run(client, make_run, error_of):
    run = make_run()
    url = f"/api/v1/runs/{run['id']}/evaluations"
    for bad, code in [("NaN", "invalid_json"), ("Infinity", "invalid_json"), ("-1e999", "invalid_json"),
                      ('"1.0"', "invalid_body"), ("true", "invalid_body"), ("[1.0]", "invalid_body")]:
        body = '{"params": [[0.1, 0.2, 0.3]], "prune_below": ' + bad + '}'  # as a client's JSON library may write it
        err = error_of(client.post(url, data=body, content_type="application/json"), 400, code)
        assert "prune_below" in json.dumps(err), bad
    posted = client.post(url, json={"params": [V], "prune_below": -2})
    assert posted.status_code == 201
    assert client.get(f"/api/v1/evaluations/{posted.json['ids'][0]}").json["prune_below"] == -2.0
    mean = make_run(aggregate="mean")
    err = error_of(client.post(f"/api/v1/runs/{mean['id']}/evaluations", json={"params": [V], "prune_below": 1.0}),
                   400, "invalid_argument")
    assert "aggregate is min" in err["message"]
