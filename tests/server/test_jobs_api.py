"""Jobs endpoints: claim (with long poll), heartbeat, result; workers."""

from __future__ import annotations

import threading
import time

from modgait.protocol.wire import ClaimResponse, Worker, WorkerList

V = [0.1, 0.2, 0.3]


def _claim(client, worker="w-1-0", **body):
    resp = client.post("/api/v1/jobs/claim", json={"worker_id": worker, **body})
    assert resp.status_code == 200, resp.json
    return ClaimResponse.model_validate(resp.json).model_dump()["jobs"]


def test_claim_heartbeat_result_cycle(client, make_run, post_evals, error_of):
    run = make_run(trials=2)
    post_evals(run["id"], [V])
    jobs = _claim(client, max_jobs=4)
    assert len(jobs) == 2 and all(j["problem"] == {"kind": "benchmark", "function": "sphere", "dimension": 3} for j in jobs)
    job = jobs[0]
    lease = {"worker_id": "w-1-0", "lease_token": job["lease_token"]}
    hb = client.post(f"/api/v1/jobs/{job['job_id']}/heartbeat", json=lease)
    assert hb.status_code == 200 and hb.json["lease_expires_at"] >= job["lease_expires_at"]
    other = {"worker_id": "w-2-0", "lease_token": job["lease_token"]}
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/heartbeat", json=other), 409, "lease_lost")
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/result", json={**other, "fitness": 1.0}), 409, "lease_lost")
    body = {**lease, "fitness": 0.8, "metrics": {"path": [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0]]}, "wall_time_s": 0.4}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": False}
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/heartbeat", json=lease), 409, "lease_lost")
    error_of(client.post(f"/api/v1/jobs/{'a' * 32}-0/result", json={**lease, "fitness": 1.0}), 404, "not_found")
    workers = WorkerList.model_validate(client.get("/api/v1/workers").json).model_dump()["workers"]
    assert [(w["worker_id"], w["jobs_done"], w["alive"], w["current_job"]) for w in workers] == [
        ("w-1-0", 1, True, jobs[1]["job_id"])
    ]


def test_claim_without_work_returns_empty_quickly(client):
    start = time.monotonic()
    assert _claim(client, wait_s=0) == []
    assert time.monotonic() - start < 5


def test_claim_long_poll_wakes_on_new_work(app, make_run, post_evals):
    run = make_run(trials=1)
    out = {}

    def waiter():
        out["jobs"] = _claim(app.test_client(), wait_s=20, max_jobs=2)
        out["answered_at"] = time.monotonic()

    thread = threading.Thread(target=waiter)
    thread.start()
    time.sleep(0.4)
    assert "jobs" not in out
    posted_at = time.monotonic()
    post_evals(run["id"], [V])
    thread.join(timeout=25)
    # answered after the work came (it waited for it) and long before the 20 s wait ended
    assert len(out["jobs"]) == 1 and 0 < out["answered_at"] - posted_at < 10


def test_claim_long_poll_times_out(client):
    start = time.monotonic()
    assert _claim(client, wait_s=0.4) == []
    assert 0.35 < time.monotonic() - start < 10


def test_error_result_requeues(client, make_run, post_evals):
    run = make_run(trials=1)
    ids = post_evals(run["id"], [V])
    job = _claim(client)[0]
    body = {"worker_id": "w-1-0", "lease_token": job["lease_token"], "error": "sim blew up"}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}
    again = _claim(client, worker="w-2-0")
    assert again[0]["job_id"] == job["job_id"] and again[0]["attempt"] == 2
    trial = client.get(f"/api/v1/evaluations/{ids[0]}").json["trials"][0]
    assert trial["error"] == "sim blew up"


def test_batched_results(client, make_run, post_evals, error_of):
    run = make_run(trials=2)
    post_evals(run["id"], [V, V])
    jobs = _claim(client, max_jobs=3)
    items = [{"job_id": jobs[0]["job_id"], "lease_token": jobs[0]["lease_token"], "fitness": 1.0, "metrics": {"x": 1}},
             {"job_id": jobs[1]["job_id"], "lease_token": jobs[1]["lease_token"], "fitness": 2.0},
             {"job_id": jobs[2]["job_id"], "lease_token": jobs[2]["lease_token"], "error": "segfault"},
             {"job_id": "0123abcd-0", "lease_token": jobs[0]["lease_token"], "fitness": 1.0}]  # fmt: skip
    body = client.post("/api/v1/jobs/results", json={"worker_id": "w-1-0", "results": items}).json["results"]
    assert [(o["accepted"], o["error"] and o["error"]["code"]) for o in body] == [
        (True, None), (True, None), (True, None), (False, "not_found")
    ]
    again = client.post("/api/v1/jobs/results", json={"worker_id": "w-2-0", "results": items[:3]}).json["results"]
    assert [(o["accepted"], o["error"] and o["error"]["code"]) for o in again] == [
        (False, None), (False, None), (False, "lease_lost")
    ]
    # evaluation 0: both trials done; evaluation 1: trial 0 errored (pending again), trial 1 never claimed
    assert client.get(f"/api/v1/runs/{run['id']}").json["counts"] == {"pending": 0, "running": 1, "done": 1, "failed": 0}
    first = client.get(f"/api/v1/evaluations/{jobs[0]['evaluation_id']}").json
    assert first["status"] == "done" and first["fitness"] == 1.0
    error_of(client.post("/api/v1/jobs/results", json={"worker_id": "w-1-0", "results": []}), 400, "invalid_body")
    both = [{"job_id": "a", "lease_token": "t", "fitness": 1, "error": "x"}]
    error_of(client.post("/api/v1/jobs/results", json={"worker_id": "w-1-0", "results": both}), 400, "invalid_body")


def test_a_result_or_heartbeat_without_the_lease_secret_is_refused_and_stores_nothing(client, make_run, post_evals, error_of):
    """Issue 33, item 2: ids are public (``GET /workers`` names each worker's job), so a post
    with only the job and the holder's id, or with a made-up secret, must not count."""
    run = make_run(trials=1)
    (ev,) = post_evals(run["id"], [V])
    (job,) = _claim(client, worker="honest-1-0")
    workers = client.get("/api/v1/workers").get_data(as_text=True)
    assert job["job_id"] in workers and job["lease_token"] not in workers  # who holds what is public, the secret not
    forged = {"worker_id": "honest-1-0", "fitness": 1.797e308}
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/result", json=forged), 400, "invalid_body")
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/heartbeat", json={"worker_id": "honest-1-0"}), 400, "invalid_body")
    error_of(client.post("/api/v1/jobs/results", json={"worker_id": "honest-1-0",
                                                       "results": [{"job_id": job["job_id"], "fitness": 1.797e308}]}),
             400, "invalid_body")  # fmt: skip
    guessed = {**forged, "lease_token": "A" * 43}
    error_of(client.post(f"/api/v1/jobs/{job['job_id']}/result", json=guessed), 409, "lease_lost")
    assert client.get(f"/api/v1/evaluations/{ev}").json["status"] == "running"
    assert client.get(f"/api/v1/runs/{run['id']}").json["best"] is None
    honest = {"worker_id": "honest-1-0", "lease_token": job["lease_token"], "fitness": 0.5}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=honest).json == {"accepted": True}
    assert client.get(f"/api/v1/runs/{run['id']}").json["best"]["fitness"] == 0.5


def test_answers_say_where_their_time_went(client, make_run, post_evals):
    """``Server-Timing``: the whole request, and for a write on the SQLite store the write
    lock's wait and hold (what bench/server_load.py compares with what workers measure)."""
    run = make_run()
    post_evals(run["id"], [V])
    resp = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 1})
    parts = dict(part.strip().split(";dur=") for part in resp.headers["Server-Timing"].split(","))
    assert set(parts) == {"lockwait", "lock", "commit", "app"}
    assert all(float(ms) >= 0 for ms in parts.values())
    assert float(parts["app"]) >= float(parts["lockwait"]) + float(parts["lock"]) + float(parts["commit"])
    health = client.get("/api/v1/health").headers["Server-Timing"]
    assert health.startswith("app;dur=")  # no store write: only the request's time


def test_a_worker_says_it_exits(client, make_run, post_evals, error_of):
    run = make_run(trials=1)
    post_evals(run["id"], [V])
    _claim(client, worker="lab-1-0")
    assert [w["alive"] for w in client.get("/api/v1/workers").json["workers"]] == [True]
    gone = Worker.model_validate(client.post("/api/v1/workers/exit", json={"worker_id": "lab-1-0"}).json)
    assert not gone.alive and gone.exited_at is not None
    assert [w["alive"] for w in client.get("/api/v1/workers").json["workers"]] == [False]
    error_of(client.post("/api/v1/workers/exit", json={"worker_id": "nobody-1-0"}), 404, "not_found")
    error_of(client.post("/api/v1/workers/exit", json={"worker_id": "bad id"}), 400, "invalid_body")


def test_one_client_under_many_worker_ids_cannot_take_every_job(tmp_path, error_of):
    """Issue 33, item 3: five claims of 100 under five worker ids took all 500 jobs. The cap
    per client address leaves work for an honest worker elsewhere."""
    from modgait.server import create_app

    app = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db", "MAX_LEASED_PER_WORKER": 100, "MAX_LEASED_PER_ADDRESS": 150})
    client = app.test_client()
    run = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 1},
                                           "algorithm": {"name": "random"}, "trials": 1}).json  # fmt: skip
    assert client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.1]] * 500}).status_code == 201
    hoard = [len(_claim(client, worker=f"hoarder-{i}", max_jobs=100)) for i in range(5)]
    assert hoard == [100, 50, 0, 0, 0]
    honest = app.test_client()
    honest.environ_base["REMOTE_ADDR"] = "192.0.2.7"
    assert len(_claim(honest, worker="honest-1-0", max_jobs=100)) == 100
    app.extensions["modgait"].store_holder.close()


def test_a_lease_longer_than_the_longest_lease_is_refused(tmp_path):
    import pytest
    from modgait.server import create_app

    with pytest.raises(ValueError, match="MAX_LEASE_S"):
        create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db", "LEASE_S": 600.0, "MAX_LEASE_S": 300.0})


def test_workers_are_paged(client, error_of):
    for i in range(3):
        _claim(client, worker=f"w-{i}-0")
    first = client.get("/api/v1/workers?limit=2").json
    assert len(first["workers"]) == 2 and first["next_cursor"]
    rest = client.get("/api/v1/workers", query_string={"limit": 2, "cursor": first["next_cursor"]}).json
    assert len(rest["workers"]) == 1 and rest["next_cursor"] is None
    assert {w["worker_id"] for w in first["workers"] + rest["workers"]} == {"w-0-0", "w-1-0", "w-2-0"}
    assert client.get("/api/v1/workers").json["next_cursor"] is None  # up to 1,000 on one page
    error_of(client.get("/api/v1/workers?cursor=nonsense"), 400, "invalid_query")
    assert client.get("/api/v1/workers?cursor=-34e462~g.").json["workers"] == []  # schemathesis' find: a position too
    error_of(client.get("/api/v1/workers?limit=1001"), 400, "invalid_query")
