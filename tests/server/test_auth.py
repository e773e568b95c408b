"""Bearer-token auth: every /api/v1 endpoint but /health needs it; never logged."""

from __future__ import annotations

import logging

import pytest
from modgait.server import create_app

TOKEN = "s3cret-token-value-4242"

ENDPOINTS = [
    ("get", "/api/v1/runs"), ("post", "/api/v1/runs"), ("get", "/api/v1/runs/abc"), ("patch", "/api/v1/runs/abc"),
    ("get", "/api/v1/runs/abc/history"), ("get", "/api/v1/runs/abc/best"), ("get", "/api/v1/runs/abc/export"),
    ("post", "/api/v1/runs/abc/evaluations"), ("get", "/api/v1/runs/abc/evaluations"), ("get", "/api/v1/evaluations/abc"),
    ("post", "/api/v1/evaluations/wait"), ("post", "/api/v1/jobs/claim"), ("post", "/api/v1/jobs/abc/heartbeat"),
    ("post", "/api/v1/jobs/abc/result"), ("get", "/api/v1/workers"), ("get", "/api/v1/openapi.json"),
    ("get", "/api/v1/runs/abc/artifacts"), ("get", "/api/v1/runs/abc/artifacts/best.gif"),
    ("put", "/api/v1/runs/abc/artifacts/best.gif"),
]  # fmt: skip


@pytest.fixture
def app_config(tmp_path):
    return {"STORE_URL": f"sqlite:///{tmp_path}/m.db", "TOKEN": TOKEN, "LEGACY_API": True}


@pytest.mark.parametrize(("method", "path"), ENDPOINTS)
@pytest.mark.parametrize("header", [None, "Bearer wrong", f"Basic {TOKEN}", "Bearer", f"Bearer {TOKEN}x"])
def test_requires_token(client, error_of, method, path, header):
    headers = {"Authorization": header} if header else {}
    resp = getattr(client, method)(path, headers=headers, json={})
    err = error_of(resp, 401, "unauthorized")
    assert resp.headers["WWW-Authenticate"] == "Bearer"
    assert TOKEN not in resp.get_data(as_text=True) and TOKEN not in err["message"]


def test_legacy_endpoints_require_token_too(client, error_of):
    error_of(client.get("/get_run_num?optim_problem=p"), 401, "unauthorized")
    ok = client.get("/get_run_num?optim_problem=p", headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 200


def test_health_is_open_and_says_only_up_or_down_without_the_token(client):
    """Issue 33, item 6: /health showed the store's URL to anyone."""
    resp = client.get("/api/v1/health")
    assert resp.status_code == 200 and resp.json == {"status": "ok"}
    wrong = client.get("/api/v1/health", headers={"Authorization": "Bearer nope"})
    assert wrong.status_code == 200 and wrong.json == {"status": "ok"}
    full = client.get("/api/v1/health", headers={"Authorization": f"Bearer {TOKEN}"}).json
    assert full["status"] == "ok" and full["auth"] is True and full["store"].startswith("sqlite:///")


def test_right_token_passes_and_is_never_logged(client, caplog):
    caplog.set_level(logging.DEBUG)
    auth = {"Authorization": f"Bearer {TOKEN}"}
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}}, headers=auth)
    assert resp.status_code == 201
    client.get("/api/v1/runs", headers={"Authorization": "Bearer nope"})
    assert client.get("/api/v1/openapi.json", headers=auth).status_code == 200
    assert TOKEN not in caplog.text


def test_no_token_configured_means_open(tmp_path):
    app = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"})
    assert app.test_client().get("/api/v1/runs").status_code == 200

