"""Bad input of every kind gets the contract's error JSON, never a 500."""

from __future__ import annotations

import json
import logging

import pytest

V = [0.1, 0.2, 0.3]


@pytest.fixture
def ids(client, make_run, post_evals):
    run = make_run(trials=1)
    ev = post_evals(run["id"], [V])[0]
    job = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0"}).json["jobs"][0]
    return {"run": run["id"], "ev": ev, "job": job["job_id"], "token": job["lease_token"]}


RUN_OK = {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}}

BAD_BODIES = [
    # (path template, body, expected code)
    ("/api/v1/runs", {**RUN_OK, "surprise": 1}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "trials": "3"}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "trials": True}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "trials": 0}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "seed": -1}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "aggregate": "sum"}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "algorithm": {"name": "sgd"}}, "unknown_plugin"),
    ("/api/v1/runs", {**RUN_OK, "name": {"$gt": ""}}, "invalid_body"),
    ("/api/v1/runs", {"problem": {"$where": "sleep(1000)"}}, "invalid_problem"),
    ("/api/v1/runs", {"problem": "sphere"}, "invalid_body"),
    ("/api/v1/runs", [], "invalid_body"),
    ("/api/v1/runs", None, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [[0.1, 0.2]]}, "invalid_argument"),
    ("/api/v1/runs/{run}/evaluations", {"params": []}, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [V], "generation": -1}, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [["0.1", 0.2, 0.3]]}, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [V], "batch_key": {"$ne": None}}, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [V], "batch_key": "a/b"}, "invalid_body"),
    ("/api/v1/runs/{run}/evaluations", {"params": [V], "extra": 1}, "invalid_body"),
    ("/api/v1/evaluations/wait", {"ids": [{"$gt": ""}]}, "invalid_body"),
    ("/api/v1/evaluations/wait", {"ids": ["a" * 65]}, "invalid_body"),
    ("/api/v1/evaluations/wait", {"ids": ["x"], "timeout_s": -1}, "invalid_body"),
    ("/api/v1/evaluations/wait", {"ids": "abc"}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": {"$ne": "x"}}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": "w$1"}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": "w-1-0", "max_jobs": 0}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": "w-1-0", "max_jobs": 1000}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": "w-1-0", "run_id": {"$exists": True}}, "invalid_body"),
    ("/api/v1/jobs/claim", {}, "invalid_body"),
    ("/api/v1/jobs/{job}/heartbeat", {"worker_id": 5}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0"}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "fitness": 1.0, "error": "x"}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "fitness": "1.0"}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "fitness": 1.0, "wall_time_s": -2}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "fitness": 1.0, "metrics": []}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "error": ""}, "invalid_body"),
    ("/api/v1/jobs/{job}/result", {"worker_id": "w-1-0", "fitness": None, "error": None}, "invalid_body"),
    ("/api/v1/jobs/claim", {"worker_id": "w-1-0", "max_jobs": 2.5}, "invalid_body"),
    ("/api/v1/runs", {**RUN_OK, "algorithm": {"name": "ga", "options": {"population_size": "8"}}}, "invalid_options"),
    ("/api/v1/runs", {**RUN_OK, "algorithm": {"name": "ga", "options": {"population_size": 8.5}}}, "invalid_options"),
    ("/api/v1/runs", {"problem": {**RUN_OK["problem"], "dimension": "3"}}, "invalid_problem"),
]


def test_integral_floats_are_integers(client, ids):
    """JSON Schema's integer is a value: 2.0 is the integer 2 (the document says integer)."""
    resp = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 2.0})
    assert resp.status_code == 200, resp.json
    run = client.post("/api/v1/runs", json={**RUN_OK, "trials": 2.0, "seed": 7.0,
                                            "algorithm": {"name": "ga", "options": {"population_size": 8.0}}})  # fmt: skip
    assert run.status_code == 201, run.json
    assert (run.json["trials"], run.json["seed"], run.json["algorithm"]["options"]["population_size"]) == (2, 7, 8)


def test_patch_needs_a_field_that_is_not_null(client, ids, error_of):
    for body in ({}, {"status": None}, {"status": None, "generation": None}):
        error_of(client.patch(f"/api/v1/runs/{ids['run']}", json=body), 400, "invalid_body")
    assert client.patch(f"/api/v1/runs/{ids['run']}", json={"status": None, "generation": 2}).json["generation"] == 2


def test_metrics_integers_beyond_64_bits_become_doubles(client, ids):
    resp = client.post(f"/api/v1/jobs/{ids['job']}/result",
                       json={"worker_id": "w-1-0", "lease_token": ids["token"], "fitness": 1.0,
                             "metrics": {"n": 2**70, "m": [-(2**64)]}})  # fmt: skip
    assert resp.json == {"accepted": True}
    trial = client.get(f"/api/v1/evaluations/{ids['ev']}").json["trials"][0]
    assert trial["metrics"] == {"n": float(2**70), "m": [-float(2**64)]}


def test_json_artifacts_must_be_json(client, ids, error_of):
    url = f"/api/v1/runs/{ids['run']}/artifacts/a.json"
    error_of(client.put(url, data=b"{not json", content_type="application/json"), 400, "invalid_json")
    assert client.put(url, data=b'{"a": [1, 2]}', content_type="application/json").status_code == 201


@pytest.mark.parametrize(("path", "body", "code"), BAD_BODIES)
def test_bad_bodies(client, ids, error_of, path, body, code):
    if path.startswith("/api/v1/jobs/{job}") and isinstance(body, dict):
        body = {"lease_token": ids["token"], **body}  # refused for what the case is about, not for a missing secret
    resp = client.post(path.format(**ids), data=json.dumps(body), content_type="application/json")
    error_of(resp, 400, code)


@pytest.mark.parametrize("raw", [
    '{"worker_id": "w-1-0", "fitness": NaN}',
    '{"worker_id": "w-1-0", "fitness": Infinity}',
    '{"worker_id": "w-1-0", "fitness": -Infinity}',
    '{"worker_id": "w-1-0", "fitness": 1e999}',
    '{"worker_id": "w-1-0", "fitness": 1.0, "metrics": {"path": [[0, NaN, 0]]}}',
])  # fmt: skip
def test_non_finite_numbers_are_refused(client, ids, error_of, raw):
    error_of(client.post(f"/api/v1/jobs/{ids['job']}/result", data=raw, content_type="application/json"), 400, "invalid_json")
    # and nothing changed: the job still takes a good result
    assert client.get(f"/api/v1/evaluations/{ids['ev']}").json["status"] == "running"


def test_nan_in_params_refused(client, ids, error_of):
    raw = '{"params": [[0.1, NaN, 0.3]]}'
    error_of(client.post(f"/api/v1/runs/{ids['run']}/evaluations", data=raw, content_type="application/json"), 400, "invalid_json")


@pytest.mark.parametrize("raw", ["{", "not json", '{"a": 1} trailing', "\xff\xfe", "[" * 100_000 + "]" * 100_000])
def test_malformed_json(client, error_of, raw):
    resp = client.post("/api/v1/runs", data=raw.encode("latin-1") if raw.startswith("\xff") else raw, content_type="application/json")
    error_of(resp, 400, "invalid_json")


def test_wrong_content_type(client, error_of):
    error_of(client.post("/api/v1/runs", data=json.dumps(RUN_OK), content_type="text/plain"), 415, "unsupported_media_type")


def test_oversized_body(app, client, error_of):
    app.config["MAX_JSON_BYTES"] = 1000
    big = {"params": [[0.123456789] * 3] * 200}
    error_of(client.post("/api/v1/runs", json=big), 413, "payload_too_large")
    error_of(client.post("/api/v1/runs/abc/evaluations", json=big), 404, "not_found")  # no run: no body read


def test_body_over_hard_limit(app, client, error_of):
    app.config["MAX_CONTENT_LENGTH"] = 2000
    error_of(client.post("/api/v1/runs", data=b"x" * 5000, content_type="application/json"), 413, "payload_too_large")


def test_huge_metrics_refused(client, ids, error_of):
    body = {"worker_id": "w-1-0", "lease_token": ids["token"], "fitness": 1.0,
            "metrics": {"path": [[0.123456, 0.123456, 0.123456]] * 60_000}}
    # 2 MB: over what any valid result weighs, refused unparsed
    error_of(client.post(f"/api/v1/jobs/{ids['job']}/result", json=body), 413, "payload_too_large")


def test_huge_lists_refused(client, ids, error_of):
    error_of(client.post("/api/v1/evaluations/wait", json={"ids": ["a"] * 10_001}), 400, "invalid_body")


@pytest.mark.parametrize("query", [
    "status=bogus", "status[$ne]=x", "limit=0", "limit=1001", "limit=abc", "limit=1.5", "cursor=$gt",
    "status=running&status=created", "unknown=1",
])  # fmt: skip
def test_bad_query_strings(client, error_of, query):
    error_of(client.get(f"/api/v1/runs?{query}"), 400, "invalid_query")


@pytest.mark.parametrize("query", ["generation=-1", "generation=x", "sort=$natural", "status=canceled", "fields=all"])
def test_bad_evaluation_queries(client, ids, error_of, query):
    error_of(client.get(f"/api/v1/runs/{ids['run']}/evaluations?{query}"), 400, "invalid_query")


@pytest.mark.parametrize("path", [
    "/api/v1/runs/$where", "/api/v1/runs/%7B%22%24gt%22%3A%22%22%7D", "/api/v1/runs/" + "a" * 65,
    "/api/v1/runs/0123abcd", "/api/v1/evaluations/0123abcd", "/api/v1/runs/0123abcd/history",
    "/api/v1/runs/0123abcd/best", "/api/v1/runs/0123abcd/evaluations", "/api/v1/runs/0123abcd/artifacts",
    "/api/v1/nothing-here", "/api/v1/runs/../etc/passwd",
])  # fmt: skip
def test_unknown_or_malformed_ids_are_404(client, error_of, path):
    error_of(client.get(path), 404, "not_found")


def test_wrong_method(client, error_of):
    error_of(client.delete("/api/v1/runs"), 405, "method_not_allowed")


def test_params_outside_the_unit_box_are_refused(client, error_of):
    """docs/api.md: all parameters live in [-1, 1]; a vector outside is a 400, not a trial."""
    run = client.post(
        "/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}}
    ).get_json()
    for bad in ([1.5, 0.0], [0.0, -1.0000001], [1e308, 0.0]):
        resp = client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [bad]})
        error_of(resp, 400)
    ok = client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[1.0, -1.0]]})
    assert ok.status_code == 201


def test_large_requests_in_flight_are_bounded(app, client, ids, error_of):
    """Issue 33, item 4: eight 8 MB bodies at once took 1.46 GB and a 30 s stall. Only
    LARGE_REQUESTS are served at once; the next answers 503 at once, unread."""
    app.config["LARGE_BODY_BYTES"] = 10_000
    slots = app.extensions["modgait.large_requests"]
    taken = [slots.acquire(blocking=False) for _ in range(app.config["LARGE_REQUESTS"])]
    assert all(taken)  # as if that many large bodies were being parsed right now
    big = json.dumps({"params": [V] * 2_000})
    resp = client.post(f"/api/v1/runs/{ids['run']}/evaluations", data=big, content_type="application/json")
    error_of(resp, 503, "server_busy")
    assert resp.headers["Retry-After"] == "1"
    assert client.get("/api/v1/health").status_code == 200  # small requests are served
    slots.release()
    assert client.post(f"/api/v1/runs/{ids['run']}/evaluations", data=big, content_type="application/json").status_code == 201


@pytest.mark.parametrize("where", ["problem", "options"])
def test_deep_nesting_is_a_400_with_one_log_line(client, error_of, caplog, where):
    """Issue 33, item 6: a problem or options nested 500-950 levels (a 5.5 KB body) was a
    500 from a RecursionError in sim/strict.py, with ~177 KB of traceback logged per request."""
    nested = "[" * 950 + "1" + "]" * 950
    problem = '{"kind": "benchmark", "function": "sphere", "dimension": 2'
    if where == "problem":
        body = '{"problem": ' + problem + ', "x": ' + nested + "}}"
    else:
        body = '{"problem": ' + problem + '}, "algorithm": {"name": "random", "options": {"batch_size": ' + nested + "}}}"
    with caplog.at_level(logging.DEBUG):
        resp = client.post("/api/v1/runs", data=body, content_type="application/json")
    error_of(resp, 400)
    lines = [r for r in caplog.records if r.name.startswith("modgait")]
    assert len(lines) == 1 and lines[0].getMessage().startswith("refused POST '/api/v1/runs' status=400")
    assert not any(r.exc_info for r in caplog.records) and len(caplog.text) < 2000
