"""Runs endpoints."""

from __future__ import annotations

import csv
import io
import json

import pytest
from modgait.protocol.wire import DEFAULT_ALGORITHM, Evaluation, History, Run, RunList
from modgait.server.openapi import REFUSALS


def test_create_run_validates_and_normalises_problem(client):
    resp = client.post("/api/v1/runs", json={
        "name": "quad", "problem": {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}},
        "algorithm": {"name": "ga", "options": {"population_size": 8}}, "budget": {"max_evaluations": 50},
        "trials": 3, "aggregate": "min", "seed": 7,
    })  # fmt: skip
    assert resp.status_code == 201
    run = Run.model_validate(resp.json).model_dump()
    assert resp.headers["Location"].endswith(f"/api/v1/runs/{run['id']}")
    assert run["dimension"] > 0 and run["status"] == "created" and run["seed"] == 7
    assert "sim" in run["problem"]  # the normalised problem carries every default
    # options validated by the optimiser plugin and stored with every default filled in
    from modgait.taskmanager.optimisers import default_options

    assert run["algorithm"] == {"name": "ga", "options": {**default_options("ga"), "population_size": 8}}
    assert run["budget"] == {"max_evaluations": 50, "max_generations": None}


def test_a_new_run_gets_the_real_servo_written_out_and_keeps_a_named_one(client):
    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    new = client.post("/api/v1/runs", json={"problem": loco}).json["problem"]
    assert new["sim"]["servo"] == "envelope" and new["controller"]["offset_span"] == 2.0
    named = {**loco, "sim": {"servo": "position"}, "controller": {"type": "cpg", "offset_span": 1.0}}
    kept = client.post("/api/v1/runs", json={"problem": named}).json["problem"]
    assert kept["sim"]["servo"] == "position" and kept["controller"]["offset_span"] == 1.0


def test_create_run_defaults(client):
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "rastrigin", "dimension": 4}})
    run = resp.json
    assert resp.status_code == 201
    # the default optimiser is the one experiments/results.md shows learning best
    assert run["algorithm"]["name"] == DEFAULT_ALGORITHM == "cma-es"
    assert (run["name"], run["trials"], run["aggregate"], run["dimension"]) == ("benchmark-cma-es", 3, "min", 4)
    assert 0 <= run["seed"] < 2**31


def test_invalid_problem_names_the_field(client, error_of):
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "nope", "dimension": 3}})
    err = error_of(resp, 400, "invalid_problem")
    assert "function" in err["message"]
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "locomotion", "robot": {"preset": "octopus"}}})
    error_of(resp, 400, "invalid_problem")


@pytest.mark.parametrize(
    ("terrain", "field"),
    [
        ({"type": "hills"}, "sim.terrain"),
        ({"type": "rough", "height_m": -0.02}, "sim.terrain.height_m"),
        ({"type": "steps", "height_m": -0.02}, "sim.terrain.height_m"),
        ({"type": "slope", "angle_deg": 50}, "sim.terrain.angle_deg"),
        ({"type": "rough", "cell_m": 0.02, "size_m": 100}, "sim.terrain"),
    ],
)
def test_bad_terrain_is_refused_at_creation_and_nothing_stored(client, error_of, terrain, field):
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
               "sim": {"terrain": terrain}}
    err = error_of(client.post("/api/v1/runs", json={"problem": problem}), 400, "invalid_problem")
    assert f"{field}:" in err["message"] and [d["loc"] for d in err["details"]] == [field]
    if "field too large" in err["message"]:  # a rule the schema cannot state: a documented refusal
        assert any(r.matches("create_run", {"code": "invalid_problem", **err}) for r in REFUSALS)
    assert client.get("/api/v1/runs").json["runs"] == []
    good = client.post("/api/v1/runs", json={"problem": {**problem, "sim": {"terrain": {"type": "rough"}}}})
    assert good.status_code == 201 and good.json["problem"]["sim"]["terrain"]["cell_m"] == 0.2


def test_get_list_patch(client, make_run, error_of):
    a, b = make_run(name="a"), make_run(name="b")
    assert client.get(f"/api/v1/runs/{a['id']}").json == a
    listing = RunList.model_validate(client.get("/api/v1/runs").json)
    assert {r.id for r in listing.runs} == {a["id"], b["id"]}
    keys = [(r.created_at, r.id) for r in listing.runs]
    assert keys == sorted(keys, reverse=True)  # newest first
    resp = client.patch(f"/api/v1/runs/{a['id']}", json={"status": "running", "generation": 2})
    assert (resp.json["status"], resp.json["generation"]) == ("running", 2)
    assert [r["id"] for r in client.get("/api/v1/runs?status=running").json["runs"]] == [a["id"]]
    client.patch(f"/api/v1/runs/{a['id']}", json={"status": "cancelled"})
    error_of(client.patch(f"/api/v1/runs/{a['id']}", json={"status": "running"}), 409, "run_closed")
    error_of(client.patch(f"/api/v1/runs/{a['id']}", json={}), 400, "invalid_body")


def test_a_repeated_cancel_answers_the_same_run(client, make_run, post_evals):
    run = make_run()
    ids = post_evals(run["id"], [[0.1, 0.2, 0.3]] * 2)
    first = client.patch(f"/api/v1/runs/{run['id']}", json={"status": "cancelled"})
    second = client.patch(f"/api/v1/runs/{run['id']}", json={"status": "cancelled"})
    assert first.status_code == second.status_code == 200
    assert second.json == first.json and first.json["counts"]["cancelled"] == 2
    wait = client.post("/api/v1/evaluations/wait", json={"ids": ids, "timeout_s": 0})
    assert [e["status"] for e in wait.json["done"]] == ["cancelled", "cancelled"]


def test_paging_with_cursor(client, make_run):
    ids = {make_run()["id"] for _ in range(5)}
    seen, url = [], "/api/v1/runs?limit=2"
    while url:
        body = client.get(url).json
        seen += [r["id"] for r in body["runs"]]
        url = f"/api/v1/runs?limit=2&cursor={body['next_cursor']}" if body["next_cursor"] else None
    assert sorted(seen) == sorted(ids) and len(seen) == 5


def _run_with_results(client, make_run, post_evals):
    run = make_run(trials=1)
    post_evals(run["id"], [[0.1, 0.0, 0.0], [0.5, 0.0, 0.0]], generation=0)
    post_evals(run["id"], [[0.2, 0.0, 0.0]], generation=1)
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 10}).json["jobs"]
    for job in jobs:
        fitness = -sum(x * x for x in job["params"])
        assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json={"lease_token": job["lease_token"], "worker_id": "w-1-0", "fitness": fitness}).json == {"accepted": True}
    return run


def test_history_best_export(client, make_run, post_evals, error_of):
    run = make_run()
    assert client.get(f"/api/v1/runs/{run['id']}/best").status_code == 204  # none done yet
    run = _run_with_results(client, make_run, post_evals)
    hist = History.model_validate(client.get(f"/api/v1/runs/{run['id']}/history").json).model_dump()["generations"]
    assert [(h["generation"], h["evaluations"]) for h in hist] == [(0, 2), (1, 1)]
    assert hist[0]["best"] == pytest.approx(-0.01) and hist[0]["worst"] == pytest.approx(-0.25)
    assert hist[1]["best_so_far"] == hist[0]["best"]
    best = Evaluation.model_validate(client.get(f"/api/v1/runs/{run['id']}/best").json)
    assert best.params == [0.1, 0.0, 0.0]

    resp = client.get(f"/api/v1/runs/{run['id']}/export?format=csv")
    assert resp.status_code == 200 and resp.mimetype == "text/csv"
    rows = list(csv.DictReader(io.StringIO(resp.get_data(as_text=True))))
    assert [r["index"] for r in rows] == ["0", "1", "2"]
    assert float(rows[1]["p0"]) == 0.5 and float(rows[1]["fitness"]) == -0.25 and rows[1]["trial_0_seed"]

    resp = client.get(f"/api/v1/runs/{run['id']}/export?format=jsonl")
    lines = [json.loads(line) for line in resp.get_data(as_text=True).splitlines()]
    assert resp.mimetype == "application/x-ndjson" and [e["index"] for e in lines] == [0, 1, 2]
    assert all(Evaluation.model_validate(e) for e in lines)
    error_of(client.get(f"/api/v1/runs/{run['id']}/export?format=xml"), 400, "invalid_query")
    error_of(client.get("/api/v1/runs/0123456789abcdef/export"), 404, "not_found")


BENCH = {"kind": "benchmark", "function": "sphere", "dimension": 3}


def test_invalid_optimiser_options_are_refused_at_creation(client):
    # issue 12: this used to be stored (201) and then killed `modgait resume` with a traceback
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "random", "options": {"turbo": 1}}})
    assert resp.status_code == 400
    err = resp.get_json()["error"]
    assert err["code"] == "invalid_options"
    assert "random: option 'turbo': unknown option" in err["message"]
    assert err["details"] == [{"loc": "turbo", "msg": "unknown option"}]
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "cma-es", "options": {"popsize": 1}}})
    assert resp.status_code == 400 and "'popsize'" in resp.get_json()["error"]["message"]
    assert client.get("/api/v1/runs").get_json()["runs"] == []


def test_unknown_optimiser_is_refused_naming_the_installed_ones(client):
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "pso"}})
    assert resp.status_code == 400
    err = resp.get_json()["error"]
    assert err["code"] == "unknown_plugin"
    assert "unknown optimiser 'pso'" in err["message"]
    assert {"cma-es", "ga", "nelder-mead", "random", "optuna-tpe"} <= set(err["details"]["installed"])
    assert all(name in err["message"] for name in err["details"]["installed"])
    bad = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "../x"}})
    assert bad.status_code == 400 and bad.get_json()["error"]["code"] == "invalid_body"


def test_an_x0_that_does_not_fit_the_problem_is_refused_naming_it(client):
    # cma-es's start vector (a co-evolved child's inherited brain) must match the dimension
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "cma-es", "options": {"x0": [0.5, 0.0]}}})
    assert resp.status_code == 400
    err = resp.get_json()["error"]
    assert err["code"] == "invalid_options"
    assert err["details"] == [{"loc": "x0", "msg": "2 values for a problem of dimension 3"}]
    assert client.get("/api/v1/runs").get_json()["runs"] == []
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "cma-es", "options": {"x0": [0.5, 0.0, -1]}}})
    assert resp.status_code == 201 and resp.get_json()["algorithm"]["options"]["x0"] == [0.5, 0.0, -1.0]


def test_optimiser_options_are_strict_like_the_problem(client):
    resp = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "random", "options": {"batch_size": "4"}}})
    assert resp.status_code == 400 and resp.get_json()["error"]["code"] == "invalid_options"
    ok = client.post("/api/v1/runs", json={"problem": BENCH, "algorithm": {"name": "random", "options": {"batch_size": 4.0}}})
    assert ok.status_code == 201 and ok.get_json()["algorithm"]["options"] == {"batch_size": 4, "prune": True}


def test_a_run_names_its_parameters_everywhere_it_is_sent(client, make_run, post_evals):
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    created = make_run(problem=problem, trials=1)
    names = [p["name"] for p in created["parameters"]]
    assert len(names) == created["dimension"] == 12
    assert created["parameters"][:2] == [{"name": "frequency", "unit": "Hz"}, {"name": "amplitude.core/left/right#0", "unit": "rad"}]
    got = Run.model_validate(client.get(f"/api/v1/runs/{created['id']}").json)
    assert [p.name for p in got.parameters] == names
    listed = RunList.model_validate(client.get("/api/v1/runs").json).runs
    assert listed[0].parameters is None and listed[0].fitness_unit == "m"  # the list stays small
    patched = client.patch(f"/api/v1/runs/{created['id']}", json={"generation": 1}).json
    assert [p["name"] for p in patched["parameters"]] == names
    # the CSV export: run_id first, the parameters under their names
    post_evals(created["id"], [[0.25] * 12])
    text = client.get(f"/api/v1/runs/{created['id']}/export?format=csv").get_data(as_text=True)
    header, row = list(csv.reader(io.StringIO(text)))
    assert header[0] == "run_id" and row[0] == created["id"]
    assert header[-13:-1] == names and row[header.index("frequency")] == "0.25"
    assert header[-1] == "upper_bound" and row[-1] == ""  # appended; empty: not pruned
    # a benchmark's coordinates have no other names, and its fitness no unit
    bench = make_run()
    assert [p["name"] for p in bench["parameters"]] == [f"p{i}" for i in range(bench["dimension"])]
    assert created["fitness_unit"] == "m" and bench["fitness_unit"] is None
    per_joule = make_run(problem={**problem, "objective": {"name": "distance-per-joule"}})
    assert per_joule["fitness_unit"] == "m/J"


def test_optimiser_sizes_and_generations_are_bounded(client, make_run, error_of):
    """Issue 33, item 6: cma-es took popsize 1e9 and PATCH generation 2^63 - 1."""
    from modgait.protocol.wire import MAX_BATCH, MAX_GENERATION

    problem = {"kind": "benchmark", "function": "sphere", "dimension": 3}
    for algorithm in ({"name": "cma-es", "options": {"popsize": 10**9}}, {"name": "ga", "options": {"population_size": MAX_BATCH + 1}},
                      {"name": "random", "options": {"batch_size": 10**9}}, {"name": "cma-es", "options": {"max_restarts": 10**9}}):  # fmt: skip
        error_of(client.post("/api/v1/runs", json={"problem": problem, "algorithm": algorithm}), 400, "invalid_options")
    ok = client.post("/api/v1/runs", json={"problem": problem, "algorithm": {"name": "cma-es", "options": {"popsize": MAX_BATCH}}})
    assert ok.status_code == 201
    run = make_run()
    error_of(client.patch(f"/api/v1/runs/{run['id']}", json={"generation": 2**63 - 1}), 400, "invalid_body")
    error_of(client.post(f"/api/v1/runs/{run['id']}/evaluations", json={"generation": MAX_GENERATION + 1, "params": [[0.1, 0.2, 0.3]]}),
             400, "invalid_body")  # fmt: skip
    assert client.patch(f"/api/v1/runs/{run['id']}", json={"generation": MAX_GENERATION}).json["generation"] == MAX_GENERATION


def test_a_ga_elitism_past_its_survivors_is_refused_at_creation(client, error_of):
    # the GA's constructor refused it at the first ask, after the run was stored
    problem = {"kind": "benchmark", "function": "sphere", "dimension": 3}  # 12 individuals, 6 survivors
    error_of(client.post("/api/v1/runs", json={"problem": problem, "algorithm": {"name": "ga", "options": {"elitism": 6}}}),
             400, "invalid_options")
    assert client.post("/api/v1/runs", json={"problem": problem, "algorithm": {"name": "ga", "options": {"elitism": 5}}}).status_code == 201


def test_the_csv_export_keeps_a_pruned_evaluations_upper_bound(client, make_run):
    run = make_run(trials=2)
    url = f"/api/v1/runs/{run['id']}/evaluations"
    (pruned,) = client.post(url, json={"params": [[0.1, 0.2, 0.3]], "prune_below": 0.0}).json["ids"]
    (done,) = client.post(url, json={"params": [[0.3, 0.2, 0.1]]}).json["ids"]
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 10}).json["jobs"]
    for job in jobs:
        if job["evaluation_id"] == pruned and job["trial"] == 1:
            continue  # never run: the first trial's -1.5 prunes the evaluation
        body = {"worker_id": "w-1-0", "lease_token": job["lease_token"], "fitness": -1.5 if job["evaluation_id"] == pruned else 2.0}
        assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}
    text = client.get(f"/api/v1/runs/{run['id']}/export?format=csv").get_data(as_text=True)
    header, *rows = list(csv.reader(io.StringIO(text)))
    assert header[-1] == "upper_bound" and header[:6] == ["run_id", "evaluation_id", "generation", "index", "status", "fitness"]
    by_id = {row[1]: dict(zip(header, row, strict=True)) for row in rows}
    assert (by_id[pruned]["status"], by_id[pruned]["fitness"], by_id[pruned]["upper_bound"]) == ("pruned", "", "-1.5")
    assert (by_id[done]["status"], by_id[done]["fitness"], by_id[done]["upper_bound"]) == ("done", "2.0", "")
