"""Fixtures for the HTTP tests: an app on a temporary SQLite store and its test client."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from modgait.server import create_app

BENCH = {"kind": "benchmark", "function": "sphere", "dimension": 3}


@pytest.fixture
def app_config(tmp_path) -> dict[str, Any]:
    return {"STORE_URL": f"sqlite:///{tmp_path}/modgait.db", "TESTING": True}


@pytest.fixture
def app(app_config):
    app = create_app(app_config)
    yield app
    app.extensions["modgait"].store_holder.close()


@pytest.fixture
def client(app):
    return app.test_client()


@pytest.fixture
def make_run(client) -> Callable[..., dict[str, Any]]:
    def make(**body: Any) -> dict[str, Any]:
        payload = {"name": "t", "problem": BENCH, "algorithm": {"name": "random"}, "seed": 5, **body}
        resp = client.post("/api/v1/runs", json=payload)
        assert resp.status_code == 201, resp.json
        return resp.json

    return make


@pytest.fixture
def post_evals(client) -> Callable[..., list[str]]:
    def post(run_id: str, params: list[list[float]], generation: int = 0, batch_key: str | None = None) -> list[str]:
        body: dict[str, Any] = {"generation": generation, "params": params}
        if batch_key is not None:
            body["batch_key"] = batch_key
        resp = client.post(f"/api/v1/runs/{run_id}/evaluations", json=body)
        assert resp.status_code in (200, 201), resp.json
        return resp.json["ids"]

    return post


def assert_error(resp, status: int, code: str | None = None) -> dict[str, Any]:
    """The contract's error JSON with this status (and code)."""
    assert resp.status_code == status, (resp.status_code, resp.get_data(as_text=True)[:300])
    body = resp.get_json()
    assert set(body) == {"error"} and set(body["error"]) == {"code", "message", "details"}
    assert isinstance(body["error"]["message"], str) and body["error"]["message"]
    assert "Traceback" not in resp.get_data(as_text=True)
    if code is not None:
        assert body["error"]["code"] == code, body
    return body["error"]


@pytest.fixture
def error_of() -> Callable[..., dict[str, Any]]:
    return assert_error
