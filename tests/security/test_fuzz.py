"""The OpenAPI document says what the server enforces: schemathesis against a live server.

``schemathesis run --checks all`` (its CLI, as a user would run it) against a real server
with a token, every phase: examples, coverage (every boundary and type of every field),
fuzzing, and stateful (the document's OpenAPI links chain create run -> post evaluations
-> claim -> heartbeat / result -> wait -> best). The server holds a little pending work
first, so claims return jobs and the stateful phase reaches leases and results.

Every check must pass except the refusals the document itself lists
(``server.openapi.REFUSALS``: a vector of the wrong dimension for its run, and the rules
of a problem that relate its fields in ways JSON Schema cannot state). Anything else, a
5xx, a response off the schema, a schema-valid request refused, a schema-violating one
accepted, a wrong ``Allow`` header, fails the test with schemathesis's own report.

Bounded for CI: a few examples per operation, a fixed seed and deterministic generation,
long polls capped at a fraction of a second, and a hard time limit on the child.
"""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import requests

pytest.importorskip("schemathesis", reason="schemathesis is in the test extra")

from modgait.server.embedded import live_server  # noqa: E402
from modgait.server.openapi import REFUSALS, openapi_document  # noqa: E402

TOKEN = "fuzz-token-7d41c0e2"
SEED = 20261216
MAX_EXAMPLES = int(os.environ.get("MODGAIT_FUZZ_EXAMPLES", "5"))
# A bound that stops a hung run, not a speed claim: 25-40 s on 2 shared cores, and a CI
# machine may be 3x slower with other tests still finishing.
TIME_LIMIT_S = 400
CONFIG = {"LEASE_S": 30.0, "WAIT_CAP_S": 0.05, "TIMEOUT_CAP_S": 0.05, "DASHBOARD": False}


def seed_work(url: str) -> None:
    """A run with pending trials (claims get jobs), one with a done evaluation (/best)."""
    s = requests.Session()
    s.headers["Authorization"] = f"Bearer {TOKEN}"
    problem = {"kind": "benchmark", "function": "sphere", "dimension": 2}
    for trials, vectors in ((1, 40), (2, 1)):
        run = s.post(f"{url}/api/v1/runs", json={"problem": problem, "trials": trials, "seed": 3}, timeout=10)
        assert run.status_code == 201, run.text
        posted = s.post(f"{url}/api/v1/runs/{run.json()['id']}/evaluations",
                        json={"params": [[0.1, -0.2]] * vectors}, timeout=10)  # fmt: skip
        assert posted.status_code == 201, posted.text
    jobs = s.post(f"{url}/api/v1/jobs/claim", json={"worker_id": "seed-0", "max_jobs": 2, "run_id": run.json()["id"]},
                  timeout=10).json()["jobs"]  # fmt: skip
    for job in jobs:
        done = s.post(f"{url}/api/v1/jobs/{job['job_id']}/result", json={"lease_token": job["lease_token"], "worker_id": "seed-0", "fitness": -0.05},
                      timeout=10)  # fmt: skip
        assert done.json() == {"accepted": True}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    path: Path = tmp_path_factory.mktemp("fuzz")
    with live_server(f"sqlite:///{path}/modgait.db", token=TOKEN, config=CONFIG) as url:
        seed_work(url)
        # the first answer builds the document (it loads every optimiser's options model):
        # build it here, not inside schemathesis's schema-loading timeout
        doc = requests.get(f"{url}/api/v1/openapi.json", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
        assert doc.status_code == 200
        yield str(url)


def _decode(blob: Any) -> bytes:
    if isinstance(blob, dict) and "$base64" in blob:
        return base64.b64decode(blob["$base64"])
    return str(blob or "").encode()


def failed_checks(ndjson: Path) -> list[dict[str, Any]]:
    """Every failed check of the run, with its operation and the response it judged."""
    out = []
    for line in ndjson.read_text().splitlines():
        event = json.loads(line) if line.strip() else {}
        finished = event.get("ScenarioFinished")
        if not finished:
            continue
        recorder = finished.get("recorder") or {}
        for case_id, checks in (recorder.get("checks") or {}).items():
            for check in checks:
                if check["status"] == "success":
                    continue
                response = (recorder.get("interactions") or {}).get(case_id, {}).get("response") or {}
                try:
                    body = json.loads(_decode(response.get("content")))
                except ValueError:
                    body = None
                failure = (check.get("failure_info") or {}).get("failure") or {}
                out.append({"check": check["name"], "code": failure.get("code"), "title": failure.get("title"),
                            "operation": failure.get("operation") or recorder.get("label"),
                            "status": response.get("status_code"), "body": body})  # fmt: skip
    return out


def operation_ids() -> dict[str, str]:
    doc = openapi_document("0")
    return {f"{m.upper()} {p}": op["operationId"] for p, ops in doc["paths"].items() for m, op in ops.items()}


def is_documented_refusal(failure: dict[str, Any], op_ids: dict[str, str]) -> bool:
    body = failure["body"]
    if failure["check"] != "positive_data_acceptance" or failure["status"] != 400 or not isinstance(body, dict):
        return False
    op_id = op_ids.get(failure["operation"], "")
    error = body.get("error") or {}
    details = error.get("details")
    if isinstance(details, list) and len(details) > 1:
        # one request may break several documented rules at once: each detail must be one of them
        return all(any(r.matches(op_id, {**error, "details": [d]}) for r in REFUSALS) for d in details)
    return any(r.matches(op_id, error) for r in REFUSALS)


def test_documented_refusals_are_operations_of_the_document():
    ids = set(operation_ids().values())
    assert {r.operation for r in REFUSALS} <= ids


def test_refusal_matching_needs_every_detail_documented():
    dim = next(r for r in REFUSALS if r.operation == "post_evaluations")
    assert dim.matches("post_evaluations", {"code": "invalid_argument", "message": "params vectors must have dimension 2, got 3"})
    assert not dim.matches("post_evaluations", {"code": "invalid_argument", "message": "cursor is not valid"})
    assert not dim.matches("create_run", {"code": "invalid_argument", "message": "params vectors must have dimension 2"})
    rate = next(r for r in REFUSALS if "control_hz" in r.pattern)
    one = {"loc": "sim", "msg": "control_hz (100) cannot exceed the physics rate 1/timestep_s (50)"}
    assert rate.matches("create_run", {"code": "invalid_problem", "details": [one]})
    assert not rate.matches("create_run", {"code": "invalid_problem", "details": [one, {"loc": "sim.friction", "msg": "x"}]})
    freq = {"loc": "controller", "msg": "freq_min_hz must be smaller than freq_max_hz"}
    both = {"check": "positive_data_acceptance", "status": 400, "operation": "POST /api/v1/runs",
            "body": {"error": {"code": "invalid_problem", "details": [one, freq]}}}
    assert is_documented_refusal(both, operation_ids())
    both["body"]["error"]["details"].append({"loc": "sim.friction", "msg": "x"})
    assert not is_documented_refusal(both, operation_ids())


@pytest.mark.slow
@pytest.mark.timeout(TIME_LIMIT_S + 30)
def test_schemathesis_finds_only_the_documented_refusals(server: str, tmp_path: Path) -> None:
    report = tmp_path / "report"
    config = tmp_path / "schemathesis.toml"
    # the stateful phase is cheap and the one that reaches leases and results: more of it
    config.write_text(f"[phases.stateful.generation]\nmax-examples = {4 * MAX_EXAMPLES}\n")
    cmd = [
        sys.executable, "-m", "schemathesis.cli", "--config-file", str(config), "run", f"{server}/api/v1/openapi.json",
        "--checks", "all", "--phases", "examples,coverage,fuzzing,stateful",
        "--header", f"Authorization: Bearer {TOKEN}",
        "--max-examples", str(MAX_EXAMPLES), "--seed", str(SEED), "--generation-deterministic",
        "--workers", "1", "--continue-on-failure",
        "--request-timeout", "30", "--no-color", "--report", "ndjson,json", "--report-dir", str(report),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIME_LIMIT_S, cwd=tmp_path)
    output = proc.stdout + proc.stderr
    assert "Stateful" in output and "Coverage" in output and "Fuzzing" in output, output[-4000:]
    ndjson, summary = list(report.glob("*.ndjson")), list(report.glob("*.json"))
    assert len(ndjson) == 1 and len(summary) == 1, output[-4000:]
    run = json.loads(summary[0].read_text())
    assert run["complete"] and not run["errors"], json.dumps(run["errors"])[:4000] + output[-4000:]
    assert {name: phase["status"] != "skip" for name, phase in run["phases"].items()} == {
        "examples": False, "coverage": True, "fuzzing": True, "stateful": True}  # no examples in the document
    op_ids = operation_ids()
    failures = failed_checks(ndjson[0])
    unexpected = [f for f in failures if not is_documented_refusal(f, op_ids)]
    assert not unexpected, json.dumps(unexpected[:10], indent=1)[:6000] + "\n" + output[-6000:]
    # exit code 1 only for the documented refusals; anything else (2: usage or schema error) is a failure
    assert proc.returncode in (0, 1), output[-4000:]
    assert proc.returncode == 0 or failures, output[-4000:]
