"""Nobody gets in without the token; the token never leaks; no public bind without one."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import requests
from modgait.server.embedded import free_port

# Authorization headers that must all be refused (besides sending none at all).
WRONG_AUTH = [
    "Bearer wrong-token",
    "Bearer ",
    "Bearer",
    "bearer",
    "Basic c2VjOnRvaw==",
    "Token {token}",
    "Bearer {token}x",
    "Bearer x{token}",
    "Bearer {token_prefix}",
    "Bearer {token_upper}",
    "{token}",
]


def operations(doc: dict[str, Any]) -> list[tuple[str, str]]:
    return [(method.upper(), path) for path, ops in doc["paths"].items() for method in ops]


def header(template: str, token: str) -> str:
    return template.format(token=token, token_prefix=token[:-1], token_upper=token.upper())


def test_openapi_lists_every_api_route(secured: Any) -> None:
    documented = set(operations(secured.openapi()))
    assert len(documented) >= 18
    served = set()
    for rule in secured.app.url_map.iter_rules():
        if rule.rule.startswith("/api/v1"):
            path = re.sub(r"<(?:\w+:)?(\w+)>", r"{\1}", rule.rule)
            served |= {(method, path) for method in rule.methods - {"HEAD", "OPTIONS"}}
    assert served == documented, "an endpoint is served but not documented (or the reverse)"


def test_every_endpoint_but_health_needs_the_token(secured: Any, token: str, fill: Any) -> None:
    doc = secured.openapi()
    checked = 0
    for method, template in operations(doc):
        path = fill(template, secured)
        body = {"data": b"{}", "headers": {"Content-Type": "application/json"}} if method in ("POST", "PUT", "PATCH") else {}
        if template.endswith("/health"):
            assert secured.raw(method, path).status_code == 200
            continue
        attempts: list[dict[str, str]] = [{}] + [{"Authorization": header(h, token)} for h in WRONG_AUTH]
        for auth in attempts:
            resp = secured.raw(method, path, headers={**body.get("headers", {}), **auth},
                               data=body.get("data"))
            assert resp.status_code == 401, f"{method} {path} with {auth}: {resp.status_code}"
            err = resp.json()["error"]
            assert err["code"] == "unauthorized"
            assert resp.headers.get("WWW-Authenticate", "").startswith("Bearer")
            assert token not in resp.text and token[:12] not in resp.text
            assert "wrong-token" not in resp.text, "the rejected credential is not echoed either"
            checked += 1
        # and the right token opens it (no 401; other errors are fine for an empty body)
        ok = secured.raw(method, path, headers={**body.get("headers", {}), "Authorization": f"Bearer {token}"},
                         data=body.get("data"))
        assert ok.status_code != 401, f"{method} {path} refuses the right token"
    assert checked >= 17 * (len(WRONG_AUTH) + 1)


def test_unknown_routes_and_legacy_api_need_the_token_too(secured: Any) -> None:
    # routes that do not exist are not endpoints: a plain 404 error JSON (or 401) is fine
    for path in ("/api/v1/nope", "/api/v1/runs/x/y/z", "/api/v2/runs"):
        resp = secured.raw("GET", path)
        assert resp.status_code in (401, 404), path
        assert resp.json()["error"]["code"] in ("unauthorized", "not_found")
    for method, path in (("GET", "/get_params?optim_problem=p"), ("GET", "/get_run_num?optim_problem=p"),
                         ("GET", "/get_results?id=abc"), ("GET", "/post_results?id=abc&res=1")):
        assert secured.raw(method, path).status_code == 401, path
    resp = secured.raw("POST", "/post_params", json={"params": [0.1], "optim_problem": "p"})
    assert resp.status_code == 401


def test_token_never_logged(secured: Any, server_logs: Any, token: str) -> None:
    # a little of everything: good and bad tokens, errors, a 404, a conflict
    secured.api("GET", "/runs")
    secured.api("GET", f"/runs/{secured.run_id}/history")
    secured.raw("GET", "/api/v1/runs", headers={"Authorization": f"Bearer {token}x"})
    secured.api("POST", "/jobs/claim", json={"worker_id": "w-log-0", "max_jobs": 1})
    secured.api("POST", f"/jobs/{secured.job_id}/result", json={"worker_id": "intruder", "lease_token": "A" * 43, "fitness": 1.0})
    secured.api("GET", "/evaluations/doesnotexist")
    secured.api("POST", "/runs", data=b"{not json", headers={"Content-Type": "application/json"})
    assert server_logs.lines, "the server logs its events (otherwise this test proves nothing)"
    for line in server_logs.lines:
        assert token not in line and token[:12] not in line, line


def _modgait_server(args: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "modgait", "server", *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(0.5)
        return sock.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.parametrize(
    ("host", "token_env"),
    [("0.0.0.0", None), ("::", None), ("192.0.2.10", ""), ("lab-server.example.org", None)],
)
def test_public_host_without_token_is_refused(tmp_path: Path, host: str, token_env: str | None) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
    if token_env is not None:
        env["MODGAIT_TOKEN"] = token_env
    port = free_port()
    proc = _modgait_server(["--host", host, "--port", str(port), "--store", f"sqlite:///{tmp_path}/x.db"], env)
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 2, out
    assert "token" in out.lower() and "Traceback" not in out
    assert not _listening(port)
    assert not (tmp_path / "x.db").exists(), "refused before touching the store"


def test_public_host_with_token_passes_the_check(tmp_path: Path, token: str) -> None:
    # With a token, a public --host gets past the refusal; a bad --store then stops the
    # server before it binds anything, so nothing listens on a public address here.
    env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
    env["MODGAIT_TOKEN"] = token
    proc = _modgait_server(["--host", "0.0.0.0", "--port", str(free_port()), "--store", "nosuch://x"], env)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert "--store" in out and "without a token" not in out
    assert token not in out


def test_loopback_without_token_starts(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
    port = free_port()
    proc = _modgait_server(["--host", "127.0.0.1", "--port", str(port), "--store", f"sqlite:///{tmp_path}/x.db",
                            "--dev"], env)
    try:
        deadline = time.monotonic() + 30
        health = None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                health = requests.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).json()
                break
            except requests.RequestException:
                time.sleep(0.1)
        assert health is not None, f"loopback server without token did not start: {proc.poll()}"
        assert health["auth"] is False
        assert requests.get(f"http://127.0.0.1:{port}/api/v1/runs", timeout=5).status_code == 200
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_token_never_in_the_server_process_output(tmp_path: Path, token: str) -> None:
    """The real `modgait server` (gunicorn, debug logging): banner, event log and error
    log never show the token, whatever the clients send."""
    from modgait.local_server import server_process

    log = tmp_path / "server.log"
    with server_process(f"sqlite:///{tmp_path}/p.db", token=token, extra_args=["--log-level", "debug"],
                        log_path=str(log)) as url:
        good = {"Authorization": f"Bearer {token}"}
        run = requests.post(f"{url}/api/v1/runs", headers=good, timeout=10,
                            json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}})
        assert run.status_code == 201
        requests.get(f"{url}/api/v1/runs", headers={"Authorization": f"Bearer {token}-wrong"}, timeout=10)
        requests.get(f"{url}/api/v1/runs?token={token}", headers=good, timeout=10)  # 400: unknown query parameter
        requests.get(f"{url}/api/v1/evaluations/nosuch", headers=good, timeout=10)
    text = log.read_text()
    assert "auth:  on" in text and "store:" in text, text[:500]
    assert token not in text and token[:12] not in text
