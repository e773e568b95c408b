"""Validations endpoints: a run's best vectors re-evaluated by workers on held-out trials."""

from __future__ import annotations

from modgait.protocol.wire import Validation, ValidationList


def _finished(client, make_run, post_evals, fits):
    """A finished run of one evaluation per fitness (each trial of it that fitness)."""
    run = make_run(trials=2)
    ids = post_evals(run["id"], [[f / 10, 0.0, 0.0] for f in fits])
    fitness = dict(zip(ids, fits, strict=True))
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 100}).json["jobs"]
    for job in jobs:
        body = {"worker_id": "w-1-0", "lease_token": job["lease_token"], "fitness": fitness[job["evaluation_id"]]}
        assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}
    assert client.patch(f"/api/v1/runs/{run['id']}", json={"status": "finished"}).status_code == 200
    return run


def test_a_validation_is_posted_worked_by_workers_and_listed_with_its_scores(client, make_run, post_evals):
    run = _finished(client, make_run, post_evals, [1.0, 2.0, 0.5])
    resp = client.post(f"/api/v1/runs/{run['id']}/validations", json={"top": 2, "trials": 4})
    assert resp.status_code == 201
    made = Validation.model_validate(resp.json).model_dump()
    assert made["run_id"] == run["id"] and made["status"] == "running" and [v["index"] for v in made["vectors"]] == [1, 0]
    again = client.post(f"/api/v1/runs/{run['id']}/validations", json={"top": 2, "trials": 4})
    assert again.status_code == 200 and again.json["id"] == made["id"]
    linked = client.get(f"/api/v1/runs/{made['id']}").json
    assert linked["validates"] == run["id"] and linked["algorithm"]["name"] == "held-out"
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-2-0", "max_jobs": 100}).json["jobs"]
    assert len(jobs) == 8 and {job["run_id"] for job in jobs} == {made["id"]}
    seeds = {job["job_id"]: job["seed"] for job in jobs}
    for job in jobs:
        body = {"worker_id": "w-2-0", "lease_token": job["lease_token"], "fitness": 1.0 + job["trial"]}
        client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body)
    listed = ValidationList.model_validate(client.get(f"/api/v1/runs/{run['id']}/validations").json).model_dump()
    (done,) = listed["validations"]
    assert done["status"] == "done" and [v["score"] for v in done["vectors"]] == [1.0, 1.0]  # min of (1, 2), twice
    assert sorted(s for v in done["vectors"] for s in v["trial_seeds"]) == sorted(seeds.values())
    assert client.get(f"/api/v1/runs/{run['id']}").json["counts"]["done"] == 3  # the run's own evaluations only


def test_bad_validation_requests_get_clear_errors(client, make_run, post_evals, error_of):
    open_run = make_run(trials=2)
    error_of(client.post(f"/api/v1/runs/{open_run['id']}/validations", json={}), 409, "run_open")
    run = _finished(client, make_run, post_evals, [1.0])
    error_of(client.post(f"/api/v1/runs/{run['id']}/validations", json={"trials": 3}), 400, "invalid_argument")
    error_of(client.post(f"/api/v1/runs/{run['id']}/validations", json={"top": 0}), 400, "invalid_body")
    error_of(client.post(f"/api/v1/runs/{run['id']}/validations", json={"top": "1"}), 400, "invalid_body")
    error_of(client.post(f"/api/v1/runs/{run['id']}/validations", json={"$where": 1}), 400, "invalid_body")
    error_of(client.post(f"/api/v1/runs/{'0' * 32}/validations", json={}), 404, "not_found")
    error_of(client.get(f"/api/v1/runs/{'0' * 32}/validations"), 404, "not_found")


QUADRUPED = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
             "sim": {"terrain": "flat"}}
ROUGH = {"sim": {"terrain": {"type": "rough", "height_m": 0.025}}}


def test_a_validation_on_other_ground_is_its_own_and_a_bad_patch_stores_nothing(client, make_run, post_evals,
                                                                                 error_of):
    run = make_run(problem=QUADRUPED, trials=1)
    post_evals(run["id"], [[0.0] * run["dimension"]])
    job = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 1}).json["jobs"][0]
    client.post(f"/api/v1/jobs/{job['job_id']}/result",
                json={"worker_id": "w-1-0", "lease_token": job["lease_token"], "fitness": 1.0})
    assert client.patch(f"/api/v1/runs/{run['id']}", json={"status": "finished"}).status_code == 200
    url = f"/api/v1/runs/{run['id']}/validations"
    for patch, field in (({"sim": {"terrain": {"type": "rough", "height_m": -0.01}}}, "sim.terrain.height_m"),
                         ({"sim": {"terrain": {"type": "ice"}}}, "sim.terrain"),
                         ({"sim": {"frobnicate": 1}}, "sim.frobnicate"),
                         ({"sim": {"friction": None}}, "sim.friction"),
                         ({"controller": {"shared_offset": True}}, "dimension"),
                         ({"kind": "benchmark", "function": "sphere", "dimension": run["dimension"]}, "kind")):
        error = error_of(client.post(url, json={"problem_patch": patch}), 400, "invalid_problem")
        assert field in error["message"] and "problem_patch" in error["message"], (patch, error)
    error_of(client.post(url, json={"problem_patch": []}), 400, "invalid_body")
    deep: dict = {}
    for _ in range(500):
        deep = {"sim": deep}
    error_of(client.post(url, json={"problem_patch": deep}), 400, "invalid_body")
    assert client.get(url).json == {"validations": []}  # nothing stored
    assert len(client.get("/api/v1/runs").json["runs"]) == 1

    own = client.post(url, json={})
    rough = client.post(url, json={"problem_patch": ROUGH})
    assert (own.status_code, rough.status_code) == (201, 201) and own.json["id"] != rough.json["id"]
    assert (own.json["problem_patch"], rough.json["problem_patch"]) == ({}, ROUGH)
    terrain = client.get(f"/api/v1/runs/{rough.json['id']}").json["problem"]["sim"]["terrain"]
    assert terrain["type"] == "rough" and terrain["height_m"] == 0.025
    as_is = client.post(url, json={"problem_patch": {"sim": {"terrain": "flat"}}})  # the run's own problem
    assert as_is.status_code == 200 and as_is.json["id"] == own.json["id"]
    again = client.post(url, json={"problem_patch": ROUGH})
    assert again.status_code == 200 and again.json["id"] == rough.json["id"]
