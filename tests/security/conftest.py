"""A token-protected server with a little data in it, for the security and bad-input tests."""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import requests
from modgait.server.embedded import live_server

TOKEN = "sec-tok-5f2a9c81d3e04b7a9e61"


@dataclass
class Secured:
    """A running server (real HTTP, in this process) and ids that exist in it."""

    url: str
    app: Any
    run_id: str
    evaluation_id: str
    job_id: str  # claimed by worker "w-sec-0", still leased
    done_job_id: str  # finished
    session: requests.Session

    def api(self, method: str, path: str, **kw: Any) -> requests.Response:
        kw.setdefault("timeout", 30)
        headers = {"Authorization": f"Bearer {TOKEN}", **kw.pop("headers", {})}
        return self.session.request(method, f"{self.url}/api/v1{path}", headers=headers, **kw)

    def raw(self, method: str, path: str, **kw: Any) -> requests.Response:
        """Without any Authorization header unless given."""
        kw.setdefault("timeout", 30)
        return self.session.request(method, f"{self.url}{path}", **kw)

    def openapi(self) -> dict[str, Any]:
        resp = self.api("GET", "/openapi.json")
        assert resp.status_code == 200
        return resp.json()


class LogCapture(logging.Handler):
    """Keeps every formatted record of the server's loggers (all levels)."""

    def __init__(self) -> None:
        super().__init__(level=logging.DEBUG)
        self.lines: list[str] = []
        self.setFormatter(logging.Formatter("%(name)s %(levelname)s %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        text = self.format(record)
        if record.exc_info and not record.exc_text:
            text += logging.Formatter().formatException(record.exc_info)
        self.lines.append(text)


@pytest.fixture(scope="module")
def server_logs() -> Iterator[LogCapture]:
    handler = LogCapture()
    root = logging.getLogger()
    old_level = root.level
    root.addHandler(handler)
    root.setLevel(logging.DEBUG)
    try:
        yield handler
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)


def seed_data(url: str) -> dict[str, str]:
    auth = {"Authorization": f"Bearer {TOKEN}"}
    s = requests.Session()
    s.headers.update(auth)
    run = s.post(f"{url}/api/v1/runs", json={
        "name": "security", "problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},
        "algorithm": {"name": "random"}, "budget": {"max_evaluations": 100}, "trials": 2, "seed": 5,
    }, timeout=10)
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]
    ids = s.post(f"{url}/api/v1/runs/{run_id}/evaluations",
                 json={"generation": 0, "batch_key": "g0", "params": [[0.1, 0.2, 0.3], [0.0, 0.5, -0.5]]},
                 timeout=10).json()["ids"]
    jobs = s.post(f"{url}/api/v1/jobs/claim", json={"worker_id": "w-sec-0", "max_jobs": 2}, timeout=10).json()["jobs"]
    assert len(jobs) == 2
    done = s.post(f"{url}/api/v1/jobs/{jobs[1]['job_id']}/result",
                  json={"lease_token": jobs[1]["lease_token"], "worker_id": "w-sec-0", "fitness": -0.14}, timeout=10)
    assert done.json() == {"accepted": True}
    art = s.put(f"{url}/api/v1/runs/{run_id}/artifacts/plot.png", data=b"\x89PNG\r\n\x1a\nfake",
                headers={"Content-Type": "image/png"}, timeout=10)
    assert art.status_code == 201, art.text
    return {"run_id": run_id, "evaluation_id": ids[0], "job_id": jobs[0]["job_id"], "done_job_id": jobs[1]["job_id"]}


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory, server_logs: LogCapture) -> Iterator[Secured]:
    path: Path = tmp_path_factory.mktemp("secured")
    # short long-poll caps: a test request never sits for 30-60 s
    config = {"LEASE_S": 30.0, "LEGACY_API": True, "WAIT_CAP_S": 0.2, "TIMEOUT_CAP_S": 0.2}
    with live_server(f"sqlite:///{path}/modgait.db", token=TOKEN, config=config) as url:
        ids = seed_data(url)
        with requests.Session() as session:
            yield Secured(url=str(url), app=url.app, session=session, **ids)


def fill_path(template: str, secured: Secured) -> str:
    """An OpenAPI path with its parameters filled with ids that exist."""
    values = {"run_id": secured.run_id, "evaluation_id": secured.evaluation_id,
              "job_id": secured.job_id, "name": "plot.png"}  # fmt: skip
    return re.sub(r"\{(\w+)\}", lambda m: values[m[1]], template)


@pytest.fixture(scope="session")
def token() -> str:
    return TOKEN


@pytest.fixture(scope="session")
def fill() -> Any:
    return fill_path
