"""The OpenAPI 3.1 document of the v1 API, generated from ``protocol.wire`` (and the
problem schema of ``sim.problem``), so documentation and validation cannot drift."""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

from protocol import wire

REF = "#/components/schemas/{model}"


def _ref(model: type[BaseModel] | str) -> dict[str, str]:
    name = model if isinstance(model, str) else model.__name__
    return {"$ref": REF.format(model=name)}


def _json(model: type[BaseModel] | str) -> dict[str, Any]:
    return {"application/json": {"schema": _ref(model)}}


def _errors(*statuses: int) -> dict[str, Any]:
    text = {400: "invalid input", 401: "missing or wrong token", 404: "unknown id", 409: "conflict",
            413: "body too large", 415: "wrong content type", 503: "store unreachable"}  # fmt: skip
    return {str(s): {"description": text[s], "content": _json(wire.ErrorResponse)} for s in statuses}


def _query(model: type[BaseModel]) -> list[dict[str, Any]]:
    schema = model.model_json_schema()
    return [
        {"name": name, "in": "query", "required": False, "schema": prop}
        for name, prop in schema.get("properties", {}).items()
    ]


def _path(*names: str) -> list[dict[str, Any]]:
    pattern = wire.ARTIFACT_NAME_PATTERN
    return [
        {"name": n, "in": "path", "required": True,
         "schema": {"type": "string", "pattern": pattern if n == "name" else wire.ID_PATTERN}}
        for n in names
    ]  # fmt: skip


def _op(
    op_id: str,
    summary: str,
    *,
    ok: str = "200",
    resp: type[BaseModel] | dict[str, Any] | None = None,
    body: type[BaseModel] | None = None,
    params: list[dict[str, Any]] | None = None,
    errors: tuple[int, ...] = (401, 503),
    extra_ok: dict[str, Any] | None = None,
) -> dict[str, Any]:
    content = resp if isinstance(resp, dict) else (_json(resp) if resp is not None else None)
    responses: dict[str, Any] = {ok: {"description": "success", **({"content": content} if content else {})}}
    responses.update(extra_ok or {})
    statuses = set(errors) | ({400, 413, 415} if body is not None else set())
    if params and any(p["in"] == "query" for p in params):
        statuses.add(400)
    if params and any(p["in"] == "path" for p in params):
        statuses.add(404)
    responses.update(_errors(*sorted(statuses)))
    operation: dict[str, Any] = {"operationId": op_id, "summary": summary, "responses": responses}
    if params:
        operation["parameters"] = params
    if body is not None:
        operation["requestBody"] = {"required": True, "content": _json(body)}
    return operation


def _paths() -> dict[str, Any]:
    w = wire
    run, ev, job = _path("run_id"), _path("evaluation_id"), _path("job_id")
    binary = {t: {"schema": {"type": "string", "format": "binary"}} for t in w.ARTIFACT_TYPES}
    return {
        "/api/v1/health": {"get": {**_op("health", "Liveness and store reachability", resp=w.Health, errors=(503,)),
                                   "security": []}},
        "/api/v1/openapi.json": {"get": _op("openapi", "This document", resp={"application/json": {"schema": {"type": "object"}}})},
        "/api/v1/runs": {
            "post": _op("create_run", "Create a run", ok="201", resp=w.Run, body=w.RunCreate),
            "get": _op("list_runs", "List runs, newest first", resp=w.RunList, params=_query(w.RunsQuery)),
        },
        "/api/v1/runs/{run_id}": {
            "get": _op("get_run", "A run", resp=w.Run, params=run),
            "patch": _op("patch_run", "Change a run's status or generation", resp=w.Run, body=w.RunPatch,
                         params=run, errors=(401, 409, 503)),
        },
        "/api/v1/runs/{run_id}/history": {"get": _op("run_history", "Per-generation statistics", resp=w.History, params=run)},
        "/api/v1/runs/{run_id}/best": {"get": _op("run_best", "The best done evaluation", resp=w.Evaluation, params=run)},
        "/api/v1/runs/{run_id}/export": {"get": _op(
            "export_run", "Every evaluation, streamed",
            resp={"text/csv": {"schema": {"type": "string"}}, "application/x-ndjson": {"schema": {"type": "string"}}},
            params=run + _query(w.ExportQuery))},
        "/api/v1/runs/{run_id}/evaluations": {
            "post": _op("post_evaluations", "Post a batch of parameter vectors (idempotent per batch_key)",
                        ok="201", resp=w.IdList, body=w.EvaluationsCreate, params=run, errors=(401, 409, 503),
                        extra_ok={"200": {"description": "batch_key seen before: the same ids, nothing created",
                                          "content": _json(w.IdList)}}),
            "get": _op("list_evaluations", "A page of a run's evaluations", resp=w.EvaluationList,
                       params=run + _query(w.EvaluationsQuery)),
        },
        "/api/v1/evaluations/{evaluation_id}": {"get": _op("get_evaluation", "An evaluation with its trials",
                                                           resp=w.Evaluation, params=ev)},
        "/api/v1/evaluations/wait": {"post": _op("wait_evaluations", "Long poll until evaluations finish",
                                                 resp=w.WaitResponse, body=w.WaitRequest, errors=(401, 404, 503))},
        "/api/v1/jobs/claim": {"post": _op("claim_jobs", "Lease jobs (long poll)", resp=w.ClaimResponse, body=w.ClaimRequest)},
        "/api/v1/jobs/{job_id}/heartbeat": {"post": _op("heartbeat", "Extend a lease", resp=w.HeartbeatResponse,
                                                        body=w.HeartbeatRequest, params=job, errors=(401, 409, 503))},
        "/api/v1/jobs/{job_id}/result": {"post": _op("post_result", "Post a trial's result (idempotent)",
                                                     resp=w.ResultResponse, body=w.ResultRequest, params=job,
                                                     errors=(401, 409, 503))},
        "/api/v1/jobs/results": {"post": _op("post_results", "Extension: post several results in one request",
                                             resp=w.ResultsResponse, body=w.ResultsRequest)},
        "/api/v1/workers": {"get": _op("list_workers", "Workers seen", resp=w.WorkerList)},
        "/api/v1/runs/{run_id}/artifacts": {"get": _op("list_artifacts", "A run's artifacts", resp=w.ArtifactList, params=run)},
        "/api/v1/runs/{run_id}/artifacts/{name}": {
            "put": {**_op("put_artifact", "Store an artifact (raw bytes, at most 20 MB)", ok="201", resp=w.Artifact,
                          params=_path("run_id", "name"), errors=(400, 401, 413, 415, 503)),
                    "requestBody": {"required": True, "content": binary}},
            "get": _op("get_artifact", "An artifact's bytes", resp=binary, params=_path("run_id", "name")),
        },
    }  # fmt: skip


def _rewrite_refs(node: Any) -> Any:
    text = json.dumps(node).replace('"#/$defs/', '"#/components/schemas/')
    return json.loads(text)


@lru_cache(maxsize=1)
def _document_text(version: str) -> str:
    models = [(m, "validation") for m in wire.REQUEST_MODELS] + [(m, "serialization") for m in wire.RESPONSE_MODELS]
    _, top = models_json_schema(models, ref_template=REF)
    schemas: dict[str, Any] = dict(top.get("$defs", {}))
    try:
        from sim.problem import problem_json_schema

        problem = _rewrite_refs(problem_json_schema())
    except ImportError:  # sim not installed: a problem is any object
        problem = {"type": "object"}
    schemas.update(problem.pop("$defs", {}))
    schemas["Problem"] = problem
    for name in ("RunCreate",):
        schemas[name]["properties"]["problem"] = {**_ref("Problem"), "description": "what one trial evaluates"}
    doc = {
        "openapi": "3.1.0",
        "info": {"title": "modgait task server", "version": version,
                 "description": "The v1 wire contract; see docs/api.md."},
        "paths": _paths(),
        "components": {"schemas": schemas,
                       "securitySchemes": {"bearerAuth": {"type": "http", "scheme": "bearer"}}},
        "security": [{"bearerAuth": []}],
    }  # fmt: skip
    return json.dumps(doc, sort_keys=True)


def openapi_document(version: str = "1") -> dict[str, Any]:
    """A fresh copy of the document."""
    return json.loads(_document_text(version))
