"""Runs endpoints: tags, note, archive (PATCH /runs/{id}, GET /runs?tag=&archived=), delete
(DELETE /runs/{id}?confirm=) and parameter importance (GET /runs/{id}/importance)."""

from __future__ import annotations

import random

import pytest
from modgait.protocol.wire import (
    MAX_NOTE_CHARS,
    MAX_TAGS,
    MIN_IMPORTANCE_EVALUATIONS,
    Importance,
    Run,
    RunDeleted,
)
from modgait.server.openapi import REFUSALS


def _ids(client, query=""):
    resp = client.get(f"/api/v1/runs{query}")
    assert resp.status_code == 200, resp.json
    return [run["id"] for run in resp.json["runs"]]


def test_patch_sets_and_clears_tags_and_note(client, make_run):
    run = make_run()
    resp = client.patch(f"/api/v1/runs/{run['id']}", json={"tags": ["sweep-3", "baseline", "baseline"], "note": "the reference"})
    assert resp.status_code == 200
    body = Run.model_validate(resp.json).model_dump()
    assert (body["tags"], body["note"], body["status"]) == (["baseline", "sweep-3"], "the reference", "created")
    assert body["parameters"] is not None  # the run's own document, names and all
    cleared = client.patch(f"/api/v1/runs/{run['id']}", json={"tags": [], "note": ""}).json
    assert (cleared["tags"], cleared["note"]) == ([], "")


def test_status_and_labels_in_one_patch(client, make_run):
    run = make_run()
    body = client.patch(f"/api/v1/runs/{run['id']}", json={"status": "cancelled", "archived": True, "tags": ["x"]}).json
    assert (body["status"], body["archived"], body["tags"]) == ("cancelled", True, ["x"])


@pytest.mark.parametrize(
    "patch, field",
    [({"tags": ["no spaces"]}, "tags.0"), ({"tags": ["$gt"]}, "tags.0"), ({"tags": "one"}, "tags"),
     ({"tags": [f"t{i}" for i in range(MAX_TAGS + 1)]}, "tags"), ({"note": "n" * (MAX_NOTE_CHARS + 1)}, "note"),
     ({"note": 5}, "note"), ({"archived": "yes"}, "archived"), ({"tags": [{"$ne": 1}]}, "tags.0")],
)  # fmt: skip
def test_bad_labels_are_400_naming_the_field(client, make_run, error_of, patch, field):
    run = make_run()
    err = error_of(client.patch(f"/api/v1/runs/{run['id']}", json=patch), 400, "invalid_body")
    assert [d["loc"] for d in err["details"]][0] == field
    assert client.get(f"/api/v1/runs/{run['id']}").json["tags"] == []


def test_the_list_filters_by_tag_and_hides_archived_runs(client, make_run):
    a, b, c = make_run(), make_run(), make_run()
    client.patch(f"/api/v1/runs/{a['id']}", json={"tags": ["keep"]})
    client.patch(f"/api/v1/runs/{b['id']}", json={"tags": ["keep"], "archived": True})
    assert set(_ids(client)) == {a["id"], c["id"]}
    assert set(_ids(client, "?archived=true")) == {a["id"], b["id"], c["id"]}
    assert _ids(client, "?tag=keep") == [a["id"]]
    assert set(_ids(client, "?tag=keep&archived=true")) == {a["id"], b["id"]}
    client.patch(f"/api/v1/runs/{b['id']}", json={"archived": False})
    assert set(_ids(client, "?tag=keep")) == {a["id"], b["id"]}


def test_a_bad_tag_filter_is_400(client, error_of):
    err = error_of(client.get("/api/v1/runs?tag=%24where"), 400, "invalid_query")
    assert err["details"][0]["loc"] == "tag"


def test_delete_needs_the_id_repeated_and_a_closed_run(client, make_run, post_evals, error_of):
    run = make_run()
    post_evals(run["id"], [[0.1, 0.2, 0.3]])
    path = f"/api/v1/runs/{run['id']}"
    err = error_of(client.delete(path), 400, "invalid_query")
    assert err["details"][0]["loc"] == "confirm"
    err = error_of(client.delete(f"{path}?confirm=someother"), 400, "confirm_mismatch")
    assert f"?confirm={run['id']}" in err["message"]
    assert any(r.matches("delete_run", err) for r in REFUSALS)  # documented as a refusal
    err = error_of(client.delete(f"{path}?confirm={run['id']}"), 409, "run_open")
    assert "cancel it first" in err["message"]
    assert client.get(path).status_code == 200  # nothing deleted yet
    client.patch(path, json={"status": "cancelled"})
    resp = client.delete(f"{path}?confirm={run['id']}")
    assert resp.status_code == 200 and RunDeleted.model_validate(resp.json).deleted == [run["id"]]
    error_of(client.get(path), 404, "not_found")
    error_of(client.delete(f"{path}?confirm={run['id']}"), 404, "not_found")


def _fill(app, run_id: str, rows) -> None:
    app.extensions["modgait"].store_holder.get().insert_finished_evaluations(run_id, rows)


def test_importance_ranks_the_parameter_that_decides_the_score_first(app, client, make_run):
    run = make_run(problem={"kind": "benchmark", "function": "sphere", "dimension": 4})
    rng = random.Random(3)
    rows = []
    for _ in range(60):
        vec = [rng.uniform(-1, 1) for _ in range(4)]
        rows.append((0, vec, -abs(vec[2])))  # only p2 matters
    _fill(app, run["id"], rows)
    resp = client.get(f"/api/v1/runs/{run['id']}/importance")
    assert resp.status_code == 200, resp.json
    body = Importance.model_validate(resp.json).model_dump()
    first = body["parameters"][0]
    assert (first["name"], first["index"]) == ("p2", 2) and first["importance"] > 0.8
    assert [p["index"] for p in body["parameters"]] != [0, 1, 2, 3]
    assert abs(sum(p["importance"] for p in body["parameters"]) - 1.0) < 1e-9
    assert (body["evaluations"], body["done"], body["seed"]) == (60, 60, 5)
    assert client.get(f"/api/v1/runs/{run['id']}/importance").json == resp.json  # seeded: the same again


def test_importance_with_too_few_evaluations_is_a_clear_409(app, client, make_run, error_of):
    run = make_run()
    err = error_of(client.get(f"/api/v1/runs/{run['id']}/importance"), 409, "too_few_evaluations")
    assert f"at least {MIN_IMPORTANCE_EVALUATIONS}" in err["message"]
    _fill(app, run["id"], [(0, [0.1 * (i % 10), 0.0, 0.0], 1.0) for i in range(MIN_IMPORTANCE_EVALUATIONS)])
    err = error_of(client.get(f"/api/v1/runs/{run['id']}/importance"), 409, "too_few_evaluations")
    assert "same score" in err["message"]
    error_of(client.get("/api/v1/runs/nope/importance"), 404, "not_found")
