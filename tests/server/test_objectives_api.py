"""A multi-objective run over the API: what POST /runs refuses (naming the field, storing
nothing), the run's objectives, and GET /runs/{id}/front, the dashboard's data."""

from __future__ import annotations

import pytest
from modgait.protocol.wire import Front, Run
from modgait.server.openapi import REFUSALS

LOCO = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
TWO = {**LOCO, "objectives": [{"name": "distance"}, {"name": "energy"}]}
NSGA2 = {"name": "optuna-nsga2", "options": {"population_size": 4}}


def _runs(client) -> int:
    return len(client.get("/api/v1/runs").json["runs"])


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        ({"problem": TWO, "algorithm": {"name": "cma-es"}}, "algorithm.name"),
        ({"problem": LOCO, "algorithm": NSGA2}, "problem.objectives"),
        ({"problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}, "algorithm": NSGA2}, "problem.objectives"),
        ({"problem": TWO, "algorithm": {"name": "optuna-nsga2", "options": {"objectives": 3}}}, "algorithm.options.objectives"),
        ({"problem": {**LOCO, "objectives": [{"name": "distance"}, {"name": "distance"}]}, "algorithm": NSGA2}, "objectives"),
        ({"problem": {**LOCO, "objectives": [{"name": "distance"}, {"name": "nope"}]}, "algorithm": NSGA2}, "objectives.1"),
        ({"problem": {**LOCO, "objectives": [{"name": n} for n in ("distance", "energy", "directed", "distance-per-joule")]},
          "algorithm": NSGA2}, "objectives"),
    ],
)
def test_bad_objective_setups_are_refused_naming_the_field_and_nothing_is_stored(client, error_of, body, loc):
    error = error_of(client.post("/api/v1/runs", json=body), 400)
    assert [d["loc"] for d in error["details"]] == [loc]
    assert error["message"].startswith(f"{loc}: ") or f"{loc}: " in error["message"]
    if error["code"] == "invalid_objectives":
        assert any(r.matches("create_run", error) for r in REFUSALS)  # documented in the OpenAPI
    assert _runs(client) == 0


def test_a_multi_objective_run_names_its_objectives_and_its_optimiser_their_count(client):
    resp = client.post("/api/v1/runs", json={"problem": TWO, "algorithm": NSGA2, "seed": 1})
    assert resp.status_code == 201, resp.json
    run = Run.model_validate(resp.json).model_dump()
    assert run["objectives"] == [{"name": "distance", "unit": "m"}, {"name": "energy", "unit": "J"}]
    assert run["algorithm"]["options"]["objectives"] == 2 and run["fitness_unit"] == "m"
    assert {"objective:distance", "objective:energy"} <= set(run["requires"])
    single = client.post("/api/v1/runs", json={"problem": LOCO}).json
    assert "objectives" not in single and "objectives" not in single["problem"]


def _finish(client, run_id: str, values: list[list[float]]) -> list[str]:
    dimension = client.get(f"/api/v1/runs/{run_id}").json["dimension"]
    ids = client.post(f"/api/v1/runs/{run_id}/evaluations",
                      json={"params": [[0.1 * k] * dimension for k in range(len(values))]}).json["ids"]
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 100}).json["jobs"]
    for job in jobs:
        v = values[ids.index(job["evaluation_id"])]
        body = {"worker_id": "w-1-0", "lease_token": job["lease_token"], "fitness": v[0], "fitnesses": v}
        assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}
    return ids


def test_the_front_marks_the_non_dominated_evaluations(client, error_of):
    run = client.post("/api/v1/runs", json={"problem": TWO, "algorithm": NSGA2, "trials": 1}).json
    ids = _finish(client, run["id"], [[1.0, -2.0], [2.0, -1.0], [0.5, -3.0], [3.0, -5.0]])
    front = Front.model_validate(client.get(f"/api/v1/runs/{run['id']}/front").json).model_dump()
    assert front["objectives"] == run["objectives"] and front["evaluations"] == 4 and front["front_size"] == 2
    assert [(p["evaluation_id"], p["front"]) for p in front["points"]] == [
        (ids[0], False), (ids[1], True), (ids[2], False), (ids[3], True)]
    assert front["points"][1]["fitnesses"] == [2.0, -1.0]
    single = client.post("/api/v1/runs", json={"problem": LOCO}).json
    error_of(client.get(f"/api/v1/runs/{single['id']}/front"), 409, "single_objective")
    error_of(client.get(f"/api/v1/runs/{'x' * 20}/front"), 404, "not_found")


def test_exports_have_a_column_per_objective(client):
    import csv
    import io

    from modgait.protocol.tables import run_table

    run = client.post("/api/v1/runs", json={"problem": TWO, "algorithm": NSGA2, "trials": 1}).json
    ids = _finish(client, run["id"], [[1.0, -2.0], [2.0, -1.0]])
    rows = list(csv.DictReader(io.StringIO(client.get(f"/api/v1/runs/{run['id']}/export?format=csv").get_data(as_text=True))))
    assert [(r["evaluation_id"], r["fitness"], r["fitness.distance"], r["fitness.energy"]) for r in rows] == [
        (ids[0], "1.0", "1.0", "-2.0"), (ids[1], "2.0", "2.0", "-1.0")]
    evaluations = client.get(f"/api/v1/runs/{run['id']}/evaluations").json["evaluations"]
    columns, trials = run_table(run, evaluations, "trial")
    assert columns.index("evaluation_fitness.energy") < columns.index("trial") < columns.index("fitness.energy")
    assert [(t["evaluation_fitness.energy"], t["fitness.energy"]) for t in trials] == [(-2.0, -2.0), (-1.0, -1.0)]
    # a single-objective run's tables keep their columns
    single = client.post("/api/v1/runs", json={"problem": LOCO}).json
    assert not [c for c in run_table(single, [], "evaluation")[0] if c.startswith("fitness.")]


def test_an_unknown_optimiser_for_several_objectives_is_refused_as_unknown(client, error_of):
    error_of(client.post("/api/v1/runs", json={"problem": TWO, "algorithm": {"name": "no-such-optimiser"}}), 400,
             "unknown_plugin")


def _claimed(client, problem: dict, trials: int = 1) -> tuple[dict, list[dict]]:
    algorithm = NSGA2 if "objectives" in problem else {"name": "random"}
    run = client.post("/api/v1/runs", json={"problem": problem, "algorithm": algorithm, "trials": trials}).json
    client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.1] * run["dimension"]]})
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 10}).json["jobs"]
    return run, sorted(jobs, key=lambda j: j["trial"])


@pytest.mark.parametrize(("problem", "values", "expects"), [
    (TWO, None, "has 2 objectives (distance, energy)"),
    (TWO, [1.0, -2.0, 3.0], "has 2 objectives (distance, energy)"),
    (LOCO, [1.0, -2.0], "has one objective"),
])
def test_a_result_whose_fitnesses_do_not_fit_its_run_is_a_400_naming_the_field(client, error_of, problem, values, expects):
    run, (job,) = _claimed(client, problem)
    lease = {"worker_id": "w-1-0", "lease_token": job["lease_token"]}
    body = {**lease, "fitness": 1.0, **({} if values is None else {"fitnesses": values})}
    error = error_of(client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body), 400, "invalid_fitnesses")
    assert [d["loc"] for d in error["details"]] == ["fitnesses"] and expects in error["message"]
    assert any(r.matches("post_result", error) for r in REFUSALS)  # documented in the OpenAPI
    trial = client.get(f"/api/v1/evaluations/{job['evaluation_id']}").json["trials"][0]
    assert trial["status"] == "running" and trial["fitness"] is None  # nothing stored
    assert client.post(f"/api/v1/jobs/{job['job_id']}/heartbeat", json=lease).status_code == 200  # the lease kept
    fixed = {**lease, "fitness": 1.0, **({"fitnesses": [1.0, -2.0]} if "objectives" in problem else {})}
    assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=fixed).json == {"accepted": True}


def test_a_batch_answers_a_misshaped_item_on_its_own(client):
    from modgait.protocol.wire import ResultsResponse

    run, jobs = _claimed(client, TWO, trials=2)
    items = [{"job_id": jobs[0]["job_id"], "lease_token": jobs[0]["lease_token"], "fitness": 1.0, "fitnesses": [1.0, -2.0]},
             {"job_id": jobs[1]["job_id"], "lease_token": jobs[1]["lease_token"], "fitness": 1.5}]
    resp = client.post("/api/v1/jobs/results", json={"worker_id": "w-1-0", "results": items})
    assert resp.status_code == 200, resp.json
    first, second = ResultsResponse.model_validate(resp.json).model_dump()["results"]
    assert first == {"job_id": jobs[0]["job_id"], "accepted": True, "error": None}
    assert not second["accepted"] and second["error"]["code"] == "invalid_fitnesses"
    assert second["error"]["message"].startswith("fitnesses: ") and "got none" in second["error"]["message"]
    trials = client.get(f"/api/v1/evaluations/{jobs[0]['evaluation_id']}").json["trials"]
    assert [t["status"] for t in trials] == ["done", "running"]
