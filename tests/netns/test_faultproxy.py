"""The fault proxy's reading of result posts (no namespaces needed): it must see the job ids
of both result endpoints, or its holds silently stop matching what workers send."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

_spec = importlib.util.spec_from_file_location("faultproxy", Path(__file__).with_name("faultproxy.py"))
assert _spec and _spec.loader
faultproxy = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(faultproxy)


def head(line: str) -> bytes:
    return f"{line}\r\nHost: x\r\nContent-Type: application/json\r\n\r\n".encode()


def test_single_result_post_names_its_job() -> None:
    assert faultproxy.result_job_ids(head("POST /api/v1/jobs/ab-1/result HTTP/1.1"), b"{}") == ["ab-1"]


def test_batched_results_post_names_every_job_from_its_body() -> None:
    body = json.dumps({"worker_id": "lab2-1-0", "results": [
        {"job_id": "ab-0", "fitness": 0.5, "metrics": {}}, {"job_id": "cd-2", "error": "diverged"},
    ]}).encode()  # fmt: skip
    assert faultproxy.result_job_ids(head("POST /api/v1/jobs/results HTTP/1.1"), body) == ["ab-0", "cd-2"]


def test_a_batch_it_cannot_read_is_a_result_post_of_no_job() -> None:
    for body in (b"", b"{not json", b'{"results": 3}', b"[]"):
        assert faultproxy.result_job_ids(head("POST /api/v1/jobs/results HTTP/1.1"), body) == []


def test_other_requests_are_not_result_posts() -> None:
    for line in ("POST /api/v1/jobs/claim HTTP/1.1", "POST /api/v1/jobs/ab-1/heartbeat HTTP/1.1",
                 "GET /api/v1/jobs/results HTTP/1.1"):  # fmt: skip
        assert faultproxy.result_job_ids(head(line), b"{}") is None
