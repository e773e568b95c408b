"""The original optim_server endpoints (behind LEGACY_API)."""

from __future__ import annotations

import math

import pytest
from modgait.server import create_app


@pytest.fixture
def app_config(tmp_path):
    return {"STORE_URL": f"sqlite:///{tmp_path}/m.db", "LEGACY_API": True}


def test_legacy_round_trip(client):
    run_num = int(client.get("/get_run_num?optim_problem=rosen").get_data(as_text=True))
    assert run_num == 0
    resp = client.post("/post_params", json={"params": [0.1, 0.2], "optim_problem": "rosen", "optim_run": run_num})
    assert resp.status_code == 200 and resp.mimetype == "text/plain"
    eid = resp.get_data(as_text=True)
    assert client.get(f"/get_results?id={eid}").json == {"res": None}
    # v1 workers never get legacy jobs
    assert client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 5}).json["jobs"] == []
    got = client.get("/get_params?optim_problem=rosen").json
    assert got == {"_id": {"$oid": eid}, "params": [0.1, 0.2], "optim_problem": "rosen", "optim_run": 0,
                   "done": False, "assigned": True}  # fmt: skip
    assert client.get("/get_params?optim_problem=rosen").json is None
    assert client.get(f"/post_results?id={eid}&res=1.5").json is None
    assert client.get(f"/get_results?id={eid}").json == {"res": 1.5}
    assert int(client.get("/get_run_num?optim_problem=rosen").get_data(as_text=True)) == 1
    runs = client.get("/api/v1/runs").json["runs"]
    assert [r["name"] for r in runs] == ["rosen/0"] and runs[0]["best"]["fitness"] == 1.5


def test_legacy_bad_input(client, error_of):
    error_of(client.post("/post_params", json={"params": [float("nan")], "optim_problem": "p"}), 400)
    error_of(client.post("/post_params", json={"params": [1.0], "optim_problem": {"$gt": ""}}), 400, "invalid_body")
    error_of(client.get("/get_params?optim_problem[$ne]=x"), 400, "invalid_query")
    error_of(client.get("/get_params?optim_problem=$where"), 400, "invalid_query")
    eid = client.post("/post_params", json={"params": [1.0], "optim_problem": "p"}).get_data(as_text=True)
    error_of(client.get(f"/post_results?id={eid}&res=abc"), 400, "invalid_query")
    error_of(client.get("/post_results?id=0123abcd&res=1"), 404, "not_found")
    error_of(client.get("/get_results?id={}"), 400, "invalid_query")
    error_of(client.post("/post_params", json={"params": [1.0, 2.0], "optim_problem": "p"}), 400, "invalid_argument")


@pytest.mark.parametrize("res", ["nan", "inf", "-inf"])
def test_legacy_worker_reporting_a_non_finite_result_gets_a_failed_trial(client, res):
    """An original worker sends whatever its simulation returned (``res={}".format(score)``):
    a diverged one sends nan, which must fail the trial, not answer an HTTP error that would
    crash the worker. The trial is retried like any failed one, then its evaluation fails."""
    eid = client.post("/post_params", json={"params": [1.0], "optim_problem": "p"}).get_data(as_text=True)
    for attempt in (1, 2, 3):  # the server's default max attempts
        assert client.get("/get_params?optim_problem=p").json["_id"] == {"$oid": eid}
        resp = client.get(f"/post_results?id={eid}&res={res}")
        assert resp.status_code == 200 and resp.json is None
        ev = client.get(f"/api/v1/evaluations/{eid}").json
        trial = ev["trials"][0]
        assert trial["status"] == ("failed" if attempt == 3 else "pending"), attempt
        assert res in trial["error"]
    assert ev["status"] == "failed"
    assert client.get("/get_params?optim_problem=p").json is None  # not handed out again
    # finished, as a number an original client's float(res) takes: NaN, as its workers send
    answer = client.get(f"/get_results?id={eid}").json
    assert answer == {"res": "nan", "status": "failed"} and math.isnan(float(answer["res"]))


def test_legacy_results_of_a_cancelled_run_are_final_too(client):
    """An original client polls get_results while res is null: a vector whose run was
    cancelled must not keep it waiting forever."""
    eid = client.post("/post_params", json={"params": [1.0], "optim_problem": "p"}).get_data(as_text=True)
    assert client.get(f"/get_results?id={eid}").json == {"res": None}  # pending: keep polling
    run_id = client.get(f"/api/v1/evaluations/{eid}").json["run_id"]
    assert client.patch(f"/api/v1/runs/{run_id}", json={"status": "cancelled"}).status_code == 200
    assert client.get(f"/get_results?id={eid}").json == {"res": "nan", "status": "cancelled"}


def test_legacy_results_touch_legacy_evaluations_only(client, error_of):
    """Issue 33, item 2: a forced legacy result for a v1 evaluation (pending, or held by a
    v1 worker) is refused and changes nothing."""
    run = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 1},
                                           "algorithm": {"name": "random"}, "trials": 1}).json  # fmt: skip
    held, pending = client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.1], [0.2]]}).json["ids"]
    assert len(client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0"}).json["jobs"]) == 1
    for eid in (held, pending):
        error_of(client.get(f"/post_results?id={eid}&res=1.79e308"), 404, "not_found")
    assert [client.get(f"/api/v1/evaluations/{e}").json["status"] for e in (held, pending)] == ["running", "pending"]
    assert client.get(f"/api/v1/runs/{run['id']}").json["best"] is None


@pytest.mark.parametrize("media_type", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"])
def test_legacy_post_params_takes_no_body_another_site_could_send(client, error_of, media_type):
    """Issue 33, item 5: a page elsewhere can POST these types without a preflight."""
    body = '{"params": [0.1], "optim_problem": "p"}'
    error_of(client.post("/post_params", data=body, content_type=media_type), 415, "unsupported_media_type")
    assert client.get("/api/v1/runs").json["runs"] == []
    assert client.post("/post_params", data=body, content_type="").status_code == 200  # an original client's untyped body


def test_legacy_off_by_default(tmp_path, error_of):
    client = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"}).test_client()
    error_of(client.get("/get_run_num?optim_problem=p"), 404, "not_found")


def test_legacy_workers_share_one_id_so_only_their_address_is_capped(tmp_path):
    """Original workers all claim as "legacy": the cap per worker id would cap them all
    together; the cap per client address applies to them as to any client."""
    app = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db", "LEGACY_API": True,
                      "MAX_LEASED_PER_WORKER": 2, "MAX_LEASED_PER_ADDRESS": 3})  # fmt: skip
    client = app.test_client()
    for x in (0.1, 0.2, 0.3, 0.4):
        client.post("/post_params", json={"params": [x], "optim_problem": "p"})
    got = [client.get("/get_params?optim_problem=p").json for _ in range(4)]
    assert [g is not None for g in got] == [True, True, True, False]
    app.extensions["modgait"].store_holder.close()
