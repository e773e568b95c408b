"""The OpenAPI document covers every v1 route and is built from the validating models."""

from __future__ import annotations

import re

from protocol import wire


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
