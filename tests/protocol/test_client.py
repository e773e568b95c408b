"""modgait.protocol.client against a scripted loopback HTTP server: URLs, auth, error mapping,
retries with backoff on 503 and refused connections, no blind retry of non-idempotent calls."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from modgait.protocol.client import ApiClient, ApiError, Retry, ServerUnavailable

FAST = Retry(attempts=4, base_s=0.01, max_s=0.02)


CUT = b"<cut mid-answer>"


class Scripted(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self) -> None:
        super().__init__(("127.0.0.1", 0), Handler)
        self.answers: deque[tuple[int, object, float]] = deque()
        self.seen: list[dict] = []

    def answer(self, status: int, body: object, delay_s: float = 0.0) -> None:
        self.answers.append((status, body, delay_s))

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}"


class Handler(BaseHTTPRequestHandler):
    server: Scripted

    def log_message(self, *args: object) -> None:
        pass

    def _serve(self) -> None:
        length = int(self.headers.get("Content-Length") or 0)
        raw = self.rfile.read(length) if length else b""
        self.server.seen.append(
            {"method": self.command, "path": self.path, "headers": dict(self.headers), "body": raw}
        )
        status, body, delay = self.server.answers.popleft() if self.server.answers else (404, {}, 0)
        if delay:
            time.sleep(delay)
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        if body is CUT:  # the server dies mid-answer: headers promise more than arrives
            data = b'{"jobs": ['
        try:
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data) + (100 if body is CUT else 0)))
            self.end_headers()
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up on purpose (timeout tests)

    do_GET = do_POST = do_PATCH = do_PUT = _serve


@pytest.fixture
def srv():
    server = Scripted()
    thread = threading.Thread(target=server.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_token_paths_and_json(srv):
    srv.answer(200, {"ids": ["a", "b"]})
    client = ApiClient(srv.url, "s3cret", retry=FAST)
    ids = client.post_evaluations("run/1", 2, "g2", [[0.5, -1.0], [1, 0]])
    assert ids == ["a", "b"]
    req = srv.seen[0]
    assert req["method"] == "POST"
    # the id is quoted as one path segment: it cannot address another endpoint
    assert req["path"] == "/api/v1/runs/run%2F1/evaluations"
    assert req["headers"]["Authorization"] == "Bearer s3cret"
    assert json.loads(req["body"]) == {
        "generation": 2,
        "batch_key": "g2",
        "params": [[0.5, -1.0], [1.0, 0.0]],
    }


def test_no_token_sends_no_auth_header(srv, monkeypatch):
    monkeypatch.delenv("MODGAIT_TOKEN", raising=False)
    srv.answer(200, {"runs": [], "next_cursor": None})
    ApiClient(srv.url, retry=FAST).list_runs(status="running")
    assert "Authorization" not in srv.seen[0]["headers"]
    assert srv.seen[0]["path"] == "/api/v1/runs?status=running&limit=100"


def test_a_clone_has_the_token_and_policy_but_its_own_session(srv, monkeypatch):
    monkeypatch.setenv("MODGAIT_TOKEN", "from-env")
    srv.answer(200, {"runs": [], "next_cursor": None})
    srv.answer(200, {"runs": [], "next_cursor": None})
    original = ApiClient(srv.url, "s3cret", timeout_s=7.0, retry=FAST)
    clone = original.clone()
    assert clone._session is not original._session
    assert (clone.server, clone.timeout_s, clone.retry) == (original.server, 7.0, FAST)
    clone.list_runs()
    assert srv.seen[0]["headers"]["Authorization"] == "Bearer s3cret"
    monkeypatch.delenv("MODGAIT_TOKEN")
    ApiClient(srv.url, "", retry=FAST).clone().list_runs()  # no token stays no token
    assert "Authorization" not in srv.seen[1]["headers"]


def test_error_body_becomes_api_error(srv):
    srv.answer(
        409, {"error": {"code": "lease_lost", "message": "job taken over", "details": {"x": 1}}}
    )
    with pytest.raises(ApiError) as info:
        ApiClient(srv.url, retry=FAST).heartbeat("j1", "w", "secret")
    err = info.value
    assert (err.status, err.code, err.message, err.details) == (
        409,
        "lease_lost",
        "job taken over",
        {"x": 1},
    )
    assert not isinstance(err, ServerUnavailable)
    assert len(srv.seen) == 1  # a 4xx is never retried


def test_non_protocol_error_body_still_clear(srv):
    srv.answer(404, b"<html>nope</html>")
    with pytest.raises(ApiError) as info:
        ApiClient(srv.url, retry=FAST).get_run("x")
    assert info.value.status == 404 and info.value.code == "not_found"


def test_503_is_retried_then_succeeds(srv):
    srv.answer(503, {"error": {"code": "store_unavailable", "message": "db down"}})
    srv.answer(503, {"error": {"code": "store_unavailable", "message": "db down"}})
    srv.answer(200, {"id": "r1", "status": "running"})
    assert ApiClient(srv.url, retry=FAST).get_run("r1")["id"] == "r1"
    assert len(srv.seen) == 3


def test_503_forever_raises_server_unavailable(srv):
    for _ in range(4):
        srv.answer(503, {"error": {"code": "store_unavailable", "message": "db down"}})
    with pytest.raises(ServerUnavailable) as info:
        ApiClient(srv.url, retry=FAST).get_run("r1")
    assert info.value.status == 503 and info.value.code == "store_unavailable"
    assert len(srv.seen) == 4


def test_proxy_gateway_errors_are_an_outage_retried_only_when_idempotent(srv):
    # a reverse proxy in front of a restarting server answers 502/504 (HTML, not our JSON)
    srv.answer(502, b"<html>Bad Gateway</html>")
    srv.answer(504, b"<html>Gateway Time-out</html>")
    srv.answer(200, {"accepted": True})
    client = ApiClient(srv.url, retry=FAST)
    assert client.post_result("j1", {"worker_id": "w", "fitness": 1.0}) is True
    assert len(srv.seen) == 3
    srv.answer(504, b"<html>Gateway Time-out</html>")
    with pytest.raises(ServerUnavailable) as info:  # a claim may have run: not repeated
        client.claim_jobs("w", 1, 0.0)
    assert info.value.status == 504 and len(srv.seen) == 4


def test_refused_connection_retried_and_reported():
    port = free_port()
    client = ApiClient(f"http://127.0.0.1:{port}", retry=FAST)
    started = time.monotonic()
    with pytest.raises(ServerUnavailable) as info:
        client.create_run({"problem": {}})  # even non-idempotent calls retry a refused connect
    assert info.value.status == 0 and info.value.code == "unreachable"
    assert time.monotonic() - started < 2


def test_backoff_grows_and_has_jitter():
    policy = Retry(attempts=10, base_s=1.0, max_s=8.0)
    delays = [[policy.delay(k) for _ in range(50)] for k in range(5)]
    assert all(0.5 <= d <= 1.0 for d in delays[0])
    assert all(4.0 <= d <= 8.0 for d in delays[3])
    assert all(4.0 <= d <= 8.0 for d in delays[4])  # capped
    assert len({round(d, 6) for d in delays[2]}) > 10  # jittered, not in lock step


def test_read_timeout_not_retried_for_claims(srv):
    # A claim whose answer is lost may have taken jobs: repeating it would strand them.
    srv.answer(200, {"jobs": []}, delay_s=1.0)
    client = ApiClient(srv.url, retry=FAST, timeout_s=0.2)
    with pytest.raises(ServerUnavailable):
        client.request("POST", "/jobs/claim", json={}, idempotent=False, read_timeout_s=0.2)
    assert len(srv.seen) == 1


def test_answer_cut_mid_body_is_an_outage_not_a_crash(srv):
    # A server killed while sending its answer: the request may have run, so a claim is
    # not repeated, but the caller sees ServerUnavailable (and backs off), not a raw
    # requests exception that would end a worker.
    srv.answer(200, CUT)
    client = ApiClient(srv.url, retry=FAST)
    with pytest.raises(ServerUnavailable):
        client.request("POST", "/jobs/claim", json={}, idempotent=False)
    assert len(srv.seen) == 1
    srv.answer(200, CUT)
    srv.answer(200, {"id": "r"})
    assert client.get_run("r") == {"id": "r"}  # idempotent: repeated
    assert len(srv.seen) == 3


def test_read_timeout_retried_for_idempotent(srv):
    srv.answer(200, {"id": "r"}, delay_s=3.0)
    # a spare answer: on a loaded machine the prompt one may itself outlast the timeout
    srv.answer(200, {"id": "r"})
    srv.answer(200, {"id": "r"})
    client = ApiClient(srv.url, retry=FAST, timeout_s=0.5)
    assert client.get_run("r") == {"id": "r"}
    assert len(srv.seen) in (2, 3)  # the first, delayed answer timed out and was asked again


def test_pages_follow_cursor(srv):
    srv.answer(200, {"evaluations": [{"id": "1"}, {"id": "2"}], "next_cursor": "c2"})
    srv.answer(200, {"evaluations": [{"id": "3"}], "next_cursor": None})
    got = [e["id"] for e in ApiClient(srv.url, retry=FAST).iter_evaluations("r", page_size=2)]
    assert got == ["1", "2", "3"]
    assert "cursor=c2" in srv.seen[1]["path"]


def test_wait_caps_timeout_and_extends_read_timeout(srv):
    srv.answer(200, {"done": [], "pending": ["e"]}, delay_s=0.5)
    client = ApiClient(srv.url, retry=FAST, timeout_s=0.1)  # long poll must not use this
    assert client.wait_evaluations(["e"], timeout_s=500)["pending"] == ["e"]
    assert json.loads(srv.seen[0]["body"])["timeout_s"] == 60


def test_best_none_while_nothing_done(srv):
    srv.answer(204, b"")
    assert ApiClient(srv.url, retry=FAST).best("r") is None
    srv.answer(200, {"id": "e", "fitness": 1.0})
    assert ApiClient(srv.url, retry=FAST).best("r") == {"id": "e", "fitness": 1.0}


def test_best_of_an_unknown_run_raises(srv):
    srv.answer(404, {"error": {"code": "not_found", "message": "no run 'r'"}})
    with pytest.raises(ApiError) as err:
        ApiClient(srv.url, retry=FAST).best("r")
    assert err.value.status == 404


def test_artifact_put_sends_raw_bytes(srv):
    srv.answer(201, {"name": "best.gif", "size": 4})
    ApiClient(srv.url, retry=FAST).put_artifact("r", "best.gif", b"GIF8", "image/gif")
    req = srv.seen[0]
    assert req["method"] == "PUT" and req["body"] == b"GIF8"
    assert req["headers"]["Content-Type"] == "image/gif"


def test_server_from_environment(monkeypatch):
    monkeypatch.setenv("MODGAIT_SERVER", "10.1.2.3:9000/")
    assert ApiClient().base == "http://10.1.2.3:9000/api/v1"


def test_export_streams_bytes(srv):
    srv.answer(200, b'{"id": "1"}\n{"id": "2"}\n')
    chunks = list(ApiClient(srv.url, retry=FAST).export("r", "jsonl"))
    assert b"".join(chunks) == b'{"id": "1"}\n{"id": "2"}\n'
    assert srv.seen[0]["path"] == "/api/v1/runs/r/export?format=jsonl"
