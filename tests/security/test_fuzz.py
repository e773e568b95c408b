"""Property-based fuzzing of the whole v1 API from its own OpenAPI document (schemathesis).

Every operation of `/api/v1/openapi.json` gets generated requests, valid and invalid,
sent to the real app (in process, through WSGI: no sockets, so it is fast). Checks: no 5xx,
every status code, content type, header and body as the document says. Path ids are
usually swapped for ids that exist, so the fuzzing gets past 404 into the handlers.

Bounded for CI: a few examples per operation, derandomized (the same examples on every
run), no example database, long polls capped at a fraction of a second.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is in the test extra")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis import GenerationMode  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server import create_app  # noqa: E402

TOKEN = "fuzz-token-7d41c0e2"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_headers_conformance, response_schema_conformance]  # fmt: skip
EXAMPLES_PER_OPERATION = int(os.environ.get("MODGAIT_FUZZ_EXAMPLES", "30"))


class Ids:
    run_id = ""  # open run with a done evaluation
    closable_run_id = ""  # PATCH fuzzing may finish or cancel this one
    evaluation_id = ""
    job_id = ""


def seed(app: Any) -> None:
    client = app.test_client()
    problem = {"kind": "benchmark", "function": "rosenbrock", "dimension": 2}
    run = client.post("/api/v1/runs", headers=AUTH, json={"problem": problem, "trials": 2, "seed": 3}).get_json()
    Ids.run_id = run["id"]
    Ids.closable_run_id = client.post("/api/v1/runs", headers=AUTH, json={"problem": problem}).get_json()["id"]
    ids = client.post(f"/api/v1/runs/{run['id']}/evaluations", headers=AUTH,
                      json={"params": [[0.5, 0.5], [0.1, -0.2], [0.0, 0.0]]}).get_json()["ids"]
    Ids.evaluation_id = ids[0]
    jobs = client.post("/api/v1/jobs/claim", headers=AUTH, json={"worker_id": "fz-0", "max_jobs": 6}).get_json()["jobs"]
    first = [j for j in jobs if j["evaluation_id"] == ids[0]]
    for job in first:  # evaluation 0 done: /best and history have something to show
        client.post(f"/api/v1/jobs/{job['job_id']}/result", headers=AUTH, json={"worker_id": "fz-0", "fitness": -1.0})
    Ids.job_id = next(j["job_id"] for j in jobs if j["evaluation_id"] != ids[0])
    client.put(f"/api/v1/runs/{run['id']}/artifacts/best.gif", headers={**AUTH, "Content-Type": "image/gif"},
               data=b"GIF89a\x01\x00\x01\x00")


def documented_operations() -> list[tuple[str, str]]:
    """(METHOD, path) of every operation, from the same generator the server serves."""
    from server.openapi import openapi_document

    doc = openapi_document("0")
    return [(method.upper(), path) for path, ops in doc["paths"].items() for method in ops]


OPERATIONS = documented_operations()


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    path: Path = tmp_path_factory.mktemp("fuzz")
    app = create_app({
        "STORE_URL": f"sqlite:///{path}/modgait.db", "TOKEN": TOKEN, "LEASE_S": 30.0,
        "WAIT_CAP_S": 0.05, "TIMEOUT_CAP_S": 0.05, "DASHBOARD": False,
    })
    seed(app)
    loaded = schemathesis.openapi.from_wsgi("/api/v1/openapi.json", app, headers=AUTH)
    served = {(method.upper(), p) for p, ops in loaded.raw_schema["paths"].items() for method in ops}
    assert served == set(OPERATIONS), "the served document is the generated one"
    yield loaded


def use_real_ids(case: Any) -> None:
    """Most generated ids are replaced by ones that exist (chosen by a hash of the
    generated value, so the choice is as deterministic as the generation)."""

    def often(value: Any) -> bool:
        return zlib.crc32(repr(value).encode()) % 4 != 0

    params = case.path_parameters or {}
    run_id = Ids.closable_run_id if case.method.upper() == "PATCH" else Ids.run_id
    for name, real in (("run_id", run_id), ("evaluation_id", Ids.evaluation_id),
                       ("job_id", Ids.job_id), ("name", "best.gif")):  # fmt: skip
        if name in params and often(params[name]):
            params[name] = real
    body = case.body
    if isinstance(body, dict) and isinstance(body.get("ids"), list) and often(body["ids"]):
        body["ids"] = [Ids.evaluation_id]
    vectors = body.get("params") if isinstance(body, dict) else None
    if isinstance(vectors, list) and vectors and all(isinstance(v, list) for v in vectors) and often(vectors):
        # the run's dimension is 2: make the vectors fit, to reach the store as well
        body["params"] = [[*v, 0.0, 0.0][:2] for v in vectors]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode", ["positive", "negative"])
@pytest.mark.parametrize(("method", "path"), OPERATIONS, ids=[f"{m} {p}" for m, p in OPERATIONS])
def test_api_conforms_to_its_openapi_document(api_schema: Any, method: str, path: str, mode: str) -> None:
    operation = api_schema[path][method]
    definition = api_schema.raw_schema["paths"][path][method.lower()]
    if mode == "negative" and not (definition.get("parameters") or definition.get("requestBody")):
        pytest.skip("no parameters or body to make invalid")
    strategy = operation.as_strategy(generation_mode=GenerationMode(mode))

    @given(case=strategy)
    @settings(
        max_examples=EXAMPLES_PER_OPERATION,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def check(case: Any) -> None:
        use_real_ids(case)
        case.call_and_validate(headers=AUTH, checks=CHECKS)

    check()
