"""The OpenAPI document covers every v1 route and is built from the validating models."""

from __future__ import annotations

import re

from modgait.protocol import wire


def _doc_paths(app):
    rules = set()
    for rule in app.url_map.iter_rules():
        if rule.rule.startswith("/api/v1"):
            path = re.sub(r"<(?:\w+:)?(\w+)>", r"{\1}", rule.rule)
            for method in rule.methods - {"HEAD", "OPTIONS"}:
                rules.add((path, method.lower()))
    return rules


def test_every_route_is_documented(app, client):
    doc = client.get("/api/v1/openapi.json").json
    assert doc["openapi"].startswith("3.")
    documented = {(path, method) for path, ops in doc["paths"].items() for method in ops}
    assert _doc_paths(app) == documented


def test_schemas_come_from_the_wire_models(client):
    doc = client.get("/api/v1/openapi.json").json
    schemas = doc["components"]["schemas"]
    for model in wire.REQUEST_MODELS:
        assert schemas[model.__name__]["additionalProperties"] is False, model.__name__
    assert set(schemas["ResultRequest"]["properties"]) == set(wire.ResultRequest.model_fields)
    assert schemas["RunCreate"]["properties"]["problem"]["$ref"] == "#/components/schemas/Problem"
    assert "oneOf" in schemas["Problem"] or "anyOf" in schemas["Problem"]
    text = str(doc)
    assert "#/$defs/" not in text  # every reference resolves inside components
    for ref in re.findall(r"#/components/schemas/([A-Za-z0-9_.-]+)", text):
        assert ref in schemas, ref


def test_every_operation_documents_errors(client):
    doc = client.get("/api/v1/openapi.json").json
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            assert "503" in op["responses"], (path, method)
            if "requestBody" in op and method != "put":
                assert {"400", "413"} <= set(op["responses"]), (path, method)


def test_summary_fields_and_cancelled_status_are_documented(client):
    doc = client.get("/api/v1/openapi.json").json
    params = {p["name"]: p for p in doc["paths"]["/api/v1/runs/{run_id}/evaluations"]["get"]["parameters"]}
    assert params["fields"]["schema"]["enum"] == ["full", "summary"]
    schemas = doc["components"]["schemas"]
    assert "fields" in schemas["WaitRequest"]["properties"]
    assert "cancelled" in str(schemas["Evaluation"]["properties"]["status"])
    assert "metrics" not in schemas["Trial"].get("required", [])


def test_algorithm_is_one_of_the_installed_optimisers(client):
    from modgait.sim.plugins import optimisers

    spec = client.get("/api/v1/openapi.json").json["components"]["schemas"]["AlgorithmSpec"]
    assert spec["properties"]["name"]["enum"] == optimisers.names()
    by_name = {b["properties"]["name"]["const"]: b for b in spec["oneOf"]}
    assert set(by_name) == set(optimisers.names())
    assert "required" not in by_name[wire.DEFAULT_ALGORITHM]  # no name means the default
    assert all("required" in b for n, b in by_name.items() if n != wire.DEFAULT_ALGORITHM)
    assert by_name["ga"]["properties"]["options"]["additionalProperties"] is False
    assert "population_size" in by_name["ga"]["properties"]["options"]["properties"]


def test_links_name_real_operations_and_parameters(client):
    doc = client.get("/api/v1/openapi.json").json
    ops = {op["operationId"]: op for ops in doc["paths"].values() for op in ops.values()}
    links = [(src, status, name, link) for src, op in ops.items() for status, resp in op["responses"].items()
             for name, link in resp.get("links", {}).items()]  # fmt: skip
    assert len(links) >= 20
    for src, status, name, link in links:
        target = ops[link["operationId"]]
        params = {p["name"] for p in target.get("parameters", [])}
        assert set(link.get("parameters", {})) <= params, (src, name)
        assert ("requestBody" in link) <= ("requestBody" in target), (src, name)
        assert status.startswith("2"), (src, name)
    edges = {(src, link["operationId"]) for src, _, _, link in links}
    for edge in [("create_run", "post_evaluations"), ("post_evaluations", "wait_evaluations"),
                 ("post_evaluations", "claim_jobs"), ("claim_jobs", "heartbeat"), ("claim_jobs", "post_result"),
                 ("claim_jobs", "post_results"), ("wait_evaluations", "run_best")]:  # fmt: skip
        assert edge in edges


def test_evaluations_wait_allows_post_only(client):
    for method in ("get", "options", "delete"):
        resp = client.open("/api/v1/evaluations/wait", method=method.upper())
        assert resp.headers["Allow"].replace(" ", "").split(",") in (["POST", "OPTIONS"], ["OPTIONS", "POST"]), method
    assert client.get("/api/v1/evaluations/waits").status_code == 404  # any other id is an id


def test_documented_refusals_are_in_their_operations(client):
    from modgait.server.openapi import REFUSALS

    doc = client.get("/api/v1/openapi.json").json
    ops = {op["operationId"]: op for ops in doc["paths"].values() for op in ops.values()}
    for refusal in REFUSALS:
        assert refusal.text in ops[refusal.operation]["description"]


def test_problem_controller_and_objective_are_the_installed_plugins(client):
    from modgait.sim.plugins import controllers, objectives

    schemas = client.get("/api/v1/openapi.json").json["components"]["schemas"]
    branches = schemas["LocomotionProblem"]["properties"]["controller"]["oneOf"]
    assert [b["properties"]["type"]["const"] for b in branches] == controllers.names()
    assert all("type" in b["required"] and b["additionalProperties"] is False for b in branches)
    objective = schemas["ObjectiveSpec"]
    assert objective["properties"]["name"]["enum"] == objectives.names()
    assert {b["properties"]["name"]["const"] for b in objective["oneOf"]} == set(objectives.names())
