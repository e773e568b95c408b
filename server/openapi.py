"""The OpenAPI 3.1 document of the v1 API, generated from ``protocol.wire`` (and the
problem schema of ``sim.problem``), so documentation and validation cannot drift."""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from modgait.protocol import wire
from modgait.sim.terrain import MAX_FIELD_VERTICES, MAX_STEPS
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

REF = "#/components/schemas/{model}"
log = logging.getLogger("modgait.server")


@dataclass(frozen=True)
class Refusal:
    """A schema-valid request the server refuses: the rule depends on stored state (the
    run's dimension) or relates fields in a way JSON Schema cannot state. Each is written
    into its operation's description (and docs/api.md); ``matches`` is the test's check
    that a refusal is one of these (the error's code, then each detail or the message)."""

    operation: str
    code: str
    pattern: str  # searched in "loc: msg" of each detail, or in the message without details
    text: str

    def matches(self, operation: str, error: dict[str, Any]) -> bool:
        if operation != self.operation or error.get("code") != self.code:
            return False
        details = error.get("details")
        lines = [f"{d.get('loc', '')}: {d.get('msg', '')}" for d in details] if isinstance(details, list) else []
        return all(re.search(self.pattern, line) for line in lines or [str(error.get("message", ""))])


REFUSALS: tuple[Refusal, ...] = (
    Refusal("post_evaluations", "invalid_argument", r"^params vectors must have dimension \d+",
            "a vector whose length is not its run's `dimension` (400 invalid_argument)"),
    Refusal("delete_run", "confirm_mismatch", r"^confirm: must be the run's id",
            "a `confirm` that is not the run's id: the id repeated is the confirmation (400 confirm_mismatch)"),
    Refusal("create_validation", "invalid_problem", r"",
            "a `problem_patch` that leaves the run's problem invalid, sets a value to null, or changes its kind or "
            "dimension (400 invalid_problem, `loc` the patched field)"),
    Refusal("create_validation", "invalid_argument", r"^trials must be a multiple of the run's \d+ trials per evaluation",
            "`trials` that is not a multiple of the run's `trials` (whole held-out evaluations; 400 invalid_argument)"),
    Refusal("create_run", "invalid_options", r"^options: ",
            "`algorithm.options` that break a rule across options of the optimiser, e.g. ga's "
            "`lambda_min` above its `lambda_max` (400 invalid_options, `loc` options)"),
    Refusal("create_run", "invalid_problem", r"^sim: control_hz \(.*\) cannot exceed the physics rate",
            "`sim.control_hz` above the physics rate `1 / sim.timestep_s` (400 invalid_problem)"),
    Refusal("create_run", "invalid_problem", r"^controller: freq_min_hz must be smaller than freq_max_hz",
            "a `cpg` controller whose `freq_min_hz` is not below its `freq_max_hz` (400 invalid_problem)"),
    Refusal("create_run", "invalid_problem", r"^robot: ",
            "a `robot.body` tree that breaks the module rules: a core at the root and nowhere else, only "
            "the faces of each module type, no two modules in one grid cell, at least one joint, at most "
            "the module and degree-of-freedom limits (400 invalid_problem, `loc` robot)"),
    Refusal("create_run", "invalid_problem", r"^sim\.terrain: field too large",
            f"a rough or steps `sim.terrain` too large to build: more than {MAX_FIELD_VERTICES:,} heightfield "
            f"vertices (`size_m` / `cell_m`) or {MAX_STEPS} treads (`size_m` / `depth_m`) (400 invalid_problem, "
            "`loc` sim.terrain)"),
    Refusal("create_run", "invalid_problem", r"^objectives: ",
            "a problem's `objectives` naming one objective twice, or an `objective` other than `objectives[0]` "
            "(400 invalid_problem, `loc` objectives)"),
    *(Refusal(op, "invalid_body", r"fitnesses: its first value is the fitness",
              "`fitnesses` whose first value is not `fitness`, or `fitnesses` with an `error` (400 invalid_body)")
      for op in ("post_result", "post_results")),
    Refusal("post_result", wire.INVALID_FITNESSES, r"^fitnesses: the run of job .* has (one objective|\d objectives)",
            "a fitness whose `fitnesses` are not one value per objective of the job's run, or any `fitnesses` for a "
            "run of one objective (400 invalid_fitnesses, `loc` fitnesses, the message saying what the run expects; "
            "nothing stored, the lease kept; in a batch that item's outcome)"),
    Refusal("create_run", "invalid_objectives", r"^(problem\.objectives|algorithm\.name|algorithm\.options\.objectives): ",
            "a multi-objective optimiser (optuna-nsga2) for a problem of one objective (`loc` problem.objectives), a "
            "single-objective optimiser for a problem of several (`loc` algorithm.name), or an `algorithm.options."
            "objectives` other than the problem's count (400 invalid_objectives)"),
)  # fmt: skip


def _refusals(op_id: str) -> str:
    texts = [r.text for r in REFUSALS if r.operation == op_id]
    return "Refused although the schema allows it: " + "; ".join(texts) + "." if texts else ""


def _ref(model: type[BaseModel] | str) -> dict[str, str]:
    name = model if isinstance(model, str) else model.__name__
    return {"$ref": REF.format(model=name)}


def _json(model: type[BaseModel] | str) -> dict[str, Any]:
    return {"application/json": {"schema": _ref(model)}}


def _errors(*statuses: int) -> dict[str, Any]:
    text = {400: "invalid input", 401: "missing or wrong token", 404: "unknown id", 408: "request not sent in time",
            409: "conflict", 413: "body too large", 415: "wrong content type", 431: "request headers too large",
            503: "store unreachable"}  # fmt: skip
    return {str(s): {"description": text[s], "content": _json(wire.ErrorResponse)} for s in statuses}


def _query(model: type[BaseModel]) -> list[dict[str, Any]]:
    schema = model.model_json_schema()
    return [
        {"name": name, "in": "query", "required": False, "schema": prop}
        for name, prop in schema.get("properties", {}).items()
    ]


def _confirm() -> list[dict[str, Any]]:
    """DELETE's ``confirm``: required (the one query parameter that is)."""
    return [{**p, "required": True} for p in _query(wire.RunDelete)]


_PATH_PATTERNS = {"name": wire.ARTIFACT_NAME_PATTERN, "evaluation_id": wire.EVALUATION_ID_PATTERN}


def _path(*names: str) -> list[dict[str, Any]]:
    return [
        {"name": n, "in": "path", "required": True,
         "schema": {"type": "string", "pattern": _PATH_PATTERNS.get(n, wire.ID_PATTERN)}}
        for n in names
    ]  # fmt: skip


def _link(op_id: str, description: str, parameters: dict[str, str] | None = None,
          body: dict[str, Any] | None = None) -> dict[str, Any]:
    link: dict[str, Any] = {"operationId": op_id, "description": description}
    if parameters:
        link["parameters"] = parameters
    if body is not None:
        link["requestBody"] = body
    return link


# OpenAPI links: where a response's ids are used next (a run's id, the ids of posted
# evaluations, a claimed job's id), so clients and stateful testers (schemathesis) can
# follow a run from creation through claims and results to its best evaluation.
RUN_ID = "$response.body#/id"
_RUN_LINKS = {name: _link(op, f"this run's {what}", {"run_id": RUN_ID}) for name, op, what in (
    ("GetRun", "get_run", "state"), ("PatchRun", "patch_run", "status or generation"),
    ("PostEvaluations", "post_evaluations", "new evaluations"), ("ListEvaluations", "list_evaluations", "evaluations"),
    ("History", "run_history", "statistics"), ("Export", "export_run", "evaluations, streamed"),
    ("ListArtifacts", "list_artifacts", "artifacts"), ("PutArtifact", "put_artifact", "new artifact"),
    ("Best", "run_best", "best evaluation (204 while none is done)"),
    ("ListValidations", "list_validations", "held-out validations"),
    ("Failures", "run_failures", "failed trials' errors, counted by message"),
    ("Front", "run_front", "Pareto front (a multi-objective run; 409 single_objective otherwise)"),
)}  # fmt: skip
_LINKS: dict[str, dict[str, dict[str, Any]]] = {
    "create_run": _RUN_LINKS,
    "get_run": _RUN_LINKS,
    "patch_run": {k: v for k, v in _RUN_LINKS.items() if k in ("GetRun", "PostEvaluations")},
    "create_validation": {"GetValidationRun": _link("get_run", "the validation run (its held-out evaluations)",
                                                    {"run_id": "$response.body#/id"})},
    "list_runs": {"GetRun": _link("get_run", "the first run of the page", {"run_id": "$response.body#/runs/0/id"})},
    "post_evaluations": {
        "GetEvaluation": _link("get_evaluation", "the first posted evaluation",
                               {"evaluation_id": "$response.body#/ids/0"}),
        "Wait": _link("wait_evaluations", "wait for the posted evaluations", body={"ids": "$response.body#/ids"}),
        "Claim": _link("claim_jobs", "lease the trials of this run", body={"run_id": "$request.path.run_id"}),
        "ListEvaluations": _link("list_evaluations", "the run's evaluations", {"run_id": "$request.path.run_id"}),
    },
    "list_evaluations": {
        "GetEvaluation": _link("get_evaluation", "the first evaluation of the page",
                               {"evaluation_id": "$response.body#/evaluations/0/id"}),
        "Wait": _link("wait_evaluations", "wait for the first evaluation of the page",
                      body={"ids": ["$response.body#/evaluations/0/id"]}),
    },
    "get_evaluation": {
        "Wait": _link("wait_evaluations", "wait for this evaluation", body={"ids": ["$response.body#/id"]}),
        "GetRun": _link("get_run", "its run", {"run_id": "$response.body#/run_id"}),
    },
    "wait_evaluations": {
        "GetEvaluation": _link("get_evaluation", "the first finished one", {"evaluation_id": "$response.body#/done/0/id"}),
        "Best": _link("run_best", "its run's best evaluation", {"run_id": "$response.body#/done/0/run_id"}),
        "History": _link("run_history", "its run's statistics", {"run_id": "$response.body#/done/0/run_id"}),
    },
    "claim_jobs": {
        "Heartbeat": _link("heartbeat", "extend the first lease", {"job_id": "$response.body#/jobs/0/job_id"},
                           {"worker_id": "$request.body#/worker_id", "lease_token": "$response.body#/jobs/0/lease_token"}),
        "PostResult": _link("post_result", "the first job's result", {"job_id": "$response.body#/jobs/0/job_id"},
                            {"worker_id": "$request.body#/worker_id", "lease_token": "$response.body#/jobs/0/lease_token"}),
        "PostResults": _link("post_results", "the first job's result, batched", body={
            "worker_id": "$request.body#/worker_id",
            "results": [{"job_id": "$response.body#/jobs/0/job_id", "lease_token": "$response.body#/jobs/0/lease_token",
                         "fitness": 0.5}]}),
        "GetEvaluation": _link("get_evaluation", "the first job's evaluation",
                               {"evaluation_id": "$response.body#/jobs/0/evaluation_id"}),
        "Wait": _link("wait_evaluations", "wait for the first job's evaluation",
                      body={"ids": ["$response.body#/jobs/0/evaluation_id"]}),
        "ListEvaluations": _link("list_evaluations", "the first job's run's evaluations",
                                 {"run_id": "$response.body#/jobs/0/run_id"}),
        "Best": _link("run_best", "the first job's run's best evaluation", {"run_id": "$response.body#/jobs/0/run_id"}),
    },
    "post_result": {"Heartbeat": _link("heartbeat", "a lease after its result (409 lease_lost)",
                                       {"job_id": "$request.path.job_id"}, {"worker_id": "$request.body#/worker_id",
                                                                            "lease_token": "$request.body#/lease_token"})},
    "list_artifacts": {"GetArtifact": _link("get_artifact", "the first artifact", {
        "run_id": "$request.path.run_id", "name": "$response.body#/artifacts/0/name"})},
    "put_artifact": {"GetArtifact": _link("get_artifact", "the stored artifact", {
        "run_id": "$request.path.run_id", "name": "$request.path.name"})},
}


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
    if op_id in _LINKS:
        for status in (ok, *(extra_ok or {})):
            responses[status]["links"] = _LINKS[op_id]
    # 408 and 431: modgait server's HTTP layer (server/serving.py) may answer any request so
    statuses = set(errors) | {408, 431} | ({400, 413, 415} if body is not None else set())
    if params and any(p["in"] == "query" for p in params):
        statuses.add(400)
    if params and any(p["in"] == "path" for p in params):
        statuses.add(404)
    responses.update(_errors(*sorted(statuses)))
    operation: dict[str, Any] = {"operationId": op_id, "summary": summary, "responses": responses}
    if _refusals(op_id):
        operation["description"] = _refusals(op_id)
    if params:
        operation["parameters"] = params
    if body is not None:
        operation["requestBody"] = {"required": True, "content": _json(body)}
    return operation


def _validations(run: list[dict[str, Any]]) -> dict[str, Any]:
    w = wire
    return {
        "post": _op("create_validation", "Validate the run's best vectors on held-out trials, on its problem or a "
                    "patched one (idempotent)",
                    ok="201", resp=w.Validation, body=w.ValidationCreate, params=run, errors=(401, 409, 503),
                    extra_ok={"200": {"description": "asked before (same top, trials and patched problem): that "
                                                     "validation",
                                      "content": _json(w.Validation)}}),
        "get": _op("list_validations", "The run's validations with their held-out scores", resp=w.ValidationList,
                   params=run),
    }


def _paths() -> dict[str, Any]:
    # Over 60 lines because it is the route table itself: one entry per path, data not logic.
    w = wire
    run, ev, job = _path("run_id"), _path("evaluation_id"), _path("job_id")
    # what each artifact type's bytes are: a JSON artifact is checked to be JSON when stored
    binary = {t: {"schema": {"type": "string", "format": "binary"}} for t in w.ARTIFACT_TYPES}
    binary["application/json"] = {"schema": {}}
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
            "patch": _op("patch_run", "Change a run's status or generation, set its tags, note or archived flag",
                         resp=w.Run, body=w.RunPatch, params=run, errors=(401, 409, 503)),
            "delete": _op("delete_run", "Delete a closed run with its evaluations, trials, artifacts and validations",
                          resp=w.RunDeleted, params=run + _confirm(), errors=(401, 409, 503)),
        },
        "/api/v1/runs/{run_id}/importance": {"get": _op(
            "run_importance", "Parameter importance (fANOVA) of the run's done evaluations", resp=w.Importance,
            params=run, errors=(401, 409, 503))},
        "/api/v1/runs/{run_id}/history": {"get": _op("run_history", "Per-generation statistics", resp=w.History, params=run)},
        "/api/v1/runs/{run_id}/best": {"get": _op("run_best", "The best done evaluation", resp=w.Evaluation, params=run,
                                                   extra_ok={"204": {"description": "no evaluation of the run is done yet"}})},
        "/api/v1/runs/{run_id}/front": {"get": _op("run_front", "A multi-objective run's Pareto front: every done "
                                                    "evaluation's objectives, the non-dominated ones marked",
                                                    resp=w.Front, params=run, errors=(401, 409, 503))},
        "/api/v1/runs/{run_id}/failures": {"get": _op("run_failures", "Why evaluations failed: errors by message",
                                                       resp=w.Failures, params=run)},
        "/api/v1/runs/{run_id}/export": {"get": _op(
            "export_run", "Every evaluation, streamed",
            resp={"text/csv": {"schema": {"type": "string"}}, "application/x-ndjson": {"schema": {"type": "string"}}},
            params=run + _query(w.ExportQuery))},
        "/api/v1/runs/{run_id}/validations": _validations(run),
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
        "/api/v1/workers": {"get": _op("list_workers", "Workers seen, newest activity first", resp=w.WorkerList,
                                       params=_query(w.WorkersQuery))},
        "/api/v1/workers/exit": {"post": _op("worker_exit", "A worker says it stops (a clean exit)", resp=w.Worker,
                                             body=w.WorkerExit, errors=(401, 404, 503))},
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


def _int64(node: Any) -> None:
    """Bound every integer of a plugin's options schema to 64 bits, as the server does (the
    stores hold no larger integer; a larger one arrives as a double and is refused)."""
    if isinstance(node, dict):
        if node.get("type") == "integer":
            node.setdefault("minimum", -wire.MAX_INT - 1)
            node.setdefault("maximum", wire.MAX_INT)
        for value in node.values():
            _int64(value)
    elif isinstance(node, list):
        for value in node:
            _int64(value)


def _plugin_options(registry: Any, name: str, schemas: dict[str, Any]) -> dict[str, Any] | None:
    """A plugin's options schema, its integers bounded to 64 bits and its ``$defs`` moved
    to components as ``<Kind>.<name>.<def>``; None (and a warning) for a plugin that fails
    to load, which the document leaves out, as the server refuses runs naming it."""
    from modgait.sim.plugins import PluginError

    try:
        options = registry.options_schema(name)
    except PluginError as exc:
        log.warning("%s %r left out of the OpenAPI document: %s", registry.kind, name, exc)
        return None
    _int64(options)
    prefix = f"{registry.kind.capitalize()}.{name}."
    options = json.loads(json.dumps(options).replace('"#/$defs/', f'"{REF.format(model=prefix)}'))
    schemas.update({prefix + key: value for key, value in options.pop("$defs", {}).items()})
    return options


def _named_plugin(spec: dict[str, Any], registry: Any, default: str, schemas: dict[str, Any]) -> None:
    """A ``{"name", "options"}`` object (the run's algorithm, the problem's objective) as
    this server checks it: one of the installed plugins, each with its options schema."""
    branches, names = [], []
    for name in registry.names():
        options = _plugin_options(registry, name, schemas)
        if options is None:
            continue
        branch: dict[str, Any] = {"properties": {"name": {"const": name}, "options": options}}
        if name != default:  # no name means the default
            branch["required"] = ["name"]
        branches.append(branch)
        names.append(name)
    spec["properties"]["name"] = {**spec["properties"]["name"], "type": "string", "enum": names}
    spec["properties"]["name"].pop("pattern", None)
    spec["oneOf"] = branches


def _controller(registry: Any, schemas: dict[str, Any]) -> dict[str, Any]:
    """A problem's ``controller``, ``{"type": NAME, **options}``: one of the installed
    controller plugins' specs (``sim.controllers.registry``)."""
    branches = []
    for name in registry.names():
        spec = _plugin_options(registry, name, schemas)
        if spec is None:
            continue
        spec.setdefault("properties", {})["type"] = {"const": name, "type": "string"}
        spec["required"] = sorted({*spec.get("required", []), "type"})
        branches.append(spec)
    return {"description": "one of the controller plugins installed on this server", "oneOf": branches}


def _plugin_schemas(schemas: dict[str, Any]) -> None:
    """The plugin-checked parts of a request as this server checks them (``sim.plugins``):
    ``AlgorithmSpec`` is one of the installed optimisers, a problem's ``objective`` one of
    the installed objectives and its ``controller`` one of the installed controllers, each
    with its own options schema."""
    from modgait.sim.plugins import controllers, objectives, optimisers

    _named_plugin(schemas["AlgorithmSpec"], optimisers, wire.AlgorithmSpec.model_fields["name"].default, schemas)
    if "ObjectiveSpec" in schemas:
        from modgait.sim.problem import ObjectiveSpec

        _named_plugin(schemas["ObjectiveSpec"], objectives, ObjectiveSpec.model_fields["name"].default, schemas)
    locomotion = schemas.get("LocomotionProblem", {}).get("properties", {})
    if "controller" in locomotion:
        locomotion["controller"] = _controller(controllers, schemas)


@lru_cache(maxsize=1)
def _document_text(version: str) -> str:
    models = [(m, "validation") for m in wire.REQUEST_MODELS] + [(m, "serialization") for m in wire.RESPONSE_MODELS]
    _, top = models_json_schema(models, ref_template=REF)
    schemas: dict[str, Any] = dict(top.get("$defs", {}))
    try:
        from modgait.sim.problem import problem_json_schema

        problem = _rewrite_refs(problem_json_schema())
    except ImportError:  # sim not installed: a problem is any object
        problem = {"type": "object"}
    schemas.update(problem.pop("$defs", {}))
    schemas["Problem"] = problem
    _plugin_schemas(schemas)
    for name in ("RunCreate",):
        schemas[name]["properties"]["problem"] = {
            **_ref("Problem"),
            "description": "what one trial evaluates; stored normalised, with what it leaves out filled in "
            "by the defaults of new runs (sim.servo envelope, a CPG's offset_span 2; docs/api.md)",
        }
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
