"""`modgait server`: flags, refusal of a public address without a token, the real server
(gunicorn processes, waitress I/O): long polls, slow clients, header deadline, address cap."""

from __future__ import annotations

import concurrent.futures
import socket
import time
from contextlib import ExitStack

import pytest
import requests
from click.testing import CliRunner

from modgait.cli.server_cmd import is_loopback, longpoll_slots, server
from modgait.local_server import server_process


def test_refuses_public_host_without_token(tmp_path):
    result = CliRunner().invoke(server, ["--host", "0.0.0.0", "--store", f"sqlite:///{tmp_path}/m.db"], env={"MODGAIT_TOKEN": ""})
    assert result.exit_code == 2
    assert "refusing to listen on 0.0.0.0 without a token" in result.output


def test_help_shows_env_vars():
    result = CliRunner().invoke(server, ["--help"])
    for var in ("MODGAIT_HOST", "MODGAIT_PORT", "MODGAIT_STORE", "MODGAIT_TOKEN", "MODGAIT_DATA_DIR"):
        assert var in result.output


def test_bad_store_url_is_a_usage_error():
    result = CliRunner().invoke(server, ["--store", "postgres://x"])
    assert result.exit_code == 2 and "unknown store URL" in result.output


@pytest.mark.parametrize(("host", "loop"), [("127.0.0.1", True), ("localhost", True), ("::1", True), ("127.1.2.3", True),
                                            ("0.0.0.0", False), ("192.168.1.4", False), ("lab-server", False)])  # fmt: skip
def test_is_loopback(host, loop):
    assert is_loopback(host) is loop


def test_longpoll_slots_keep_a_reserve():
    assert longpoll_slots(128) == 112 and longpoll_slots(8) == 4 and longpoll_slots(2) == 1


@pytest.mark.slow
def test_gunicorn_serves_more_long_polls_than_threads(tmp_path):
    """8 threads, 24 workers long-polling: ordinary requests still answer fast, and new
    work reaches the waiting claims at once, across two server processes."""
    with server_process(f"sqlite:///{tmp_path}/m.db", workers=2, threads=8, log_path=str(tmp_path / "server.log")) as url:
        api = f"{url}/api/v1"
        run = requests.post(f"{api}/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2},
                                                  "trials": 1}, timeout=10).json()  # fmt: skip

        def poll(i):
            body = requests.post(f"{api}/jobs/claim", json={"worker_id": f"w-{i}-0", "wait_s": 6}, timeout=30).json()
            return time.monotonic(), body

        with concurrent.futures.ThreadPoolExecutor(24) as pool:
            futures = [pool.submit(poll, i) for i in range(24)]
            time.sleep(1.0)
            start = time.monotonic()
            for _ in range(5):
                assert requests.get(f"{api}/runs", timeout=10).status_code == 200
            ordinary = (time.monotonic() - start) / 5
            posted = time.monotonic()
            requests.post(f"{api}/runs/{run['id']}/evaluations", json={"params": [[0.1, 0.1]] * 4}, timeout=10)
            results = [f.result(timeout=30) for f in futures]
        assert ordinary < 1.0, ordinary  # not queued behind the 6 s polls
        got = [body for _, body in results if body["jobs"]]
        busy = [body for _, body in results if body.get("retry_after_s")]
        assert sum(len(b["jobs"]) for b in got) == 4
        # the claims that got the new jobs were waiting, and were woken promptly (in the
        # other process by its store re-check, at most CLAIM_POLL_MAX_S = 1 s later), well
        # before their 6 s wait ended (a slow machine's margin, still far from the timeout)
        assert all(0 <= done_at - posted < 4.0 for done_at, body in results if body["jobs"])
        assert busy, "with 2x8 threads some of 24 polls must have been told to come back"
        assert requests.get(f"{api}/health", timeout=5).json()["status"] == "ok"


def test_lease_limits_are_flags_and_environment_variables(tmp_path, monkeypatch):
    """Issue 33, item 3: the caps on leases per worker and per address, and the longest
    lease, reach the app (flags, or MODGAIT_SERVER_* variables through the group)."""
    import modgait.cli.server_cmd as server_cmd
    from modgait.cli import main as cli

    seen: list[dict] = []
    monkeypatch.setattr(server_cmd, "_gunicorn", lambda app_config, options, limits: seen.append(app_config))
    store = ["--store", f"sqlite:///{tmp_path}/m.db"]
    flags = ["--max-lease-s", "900", "--max-leased-per-worker", "7", "--max-leased-per-address", "70"]
    assert CliRunner().invoke(server, [*store, *flags]).exit_code == 0
    env = {"MODGAIT_SERVER_MAX_LEASE_S": "901", "MODGAIT_SERVER_MAX_LEASED_PER_WORKER": "8",
           "MODGAIT_SERVER_MAX_LEASED_PER_ADDRESS": "80"}  # fmt: skip
    assert CliRunner().invoke(cli, ["server", *store], env=env).exit_code == 0
    limits = [(c["MAX_LEASE_S"], c["MAX_LEASED_PER_WORKER"], c["MAX_LEASED_PER_ADDRESS"]) for c in seen]
    assert limits == [(900.0, 7, 70), (901.0, 8, 80)]
    refused = CliRunner().invoke(server, [*store, "--lease-s", "600", "--max-lease-s", "300"])
    assert refused.exit_code == 2 and "--max-lease-s" in refused.output


def test_public_hosts_reach_the_app_and_need_a_token(tmp_path, monkeypatch):
    """Issue 33, item 5: the Host names answered besides loopback ones."""
    import modgait.cli.server_cmd as server_cmd

    seen: list[dict] = []
    monkeypatch.setattr(server_cmd, "_gunicorn", lambda app_config, options, limits: seen.append(app_config))
    store = ["--store", f"sqlite:///{tmp_path}/m.db"]
    env = {"MODGAIT_TOKEN": "t0k3n-for-the-test", "MODGAIT_PUBLIC_HOST": "lab.example.org 10.0.0.5"}
    assert CliRunner().invoke(server, store, env=env).exit_code == 0
    assert CliRunner().invoke(server, [*store, "--public-host", "a.example", "--public-host", "b.example"],
                              env={"MODGAIT_TOKEN": "t0k3n-for-the-test"}).exit_code == 0  # fmt: skip
    assert [c["PUBLIC_HOSTS"] for c in seen] == [("lab.example.org", "10.0.0.5"), ("a.example", "b.example")]
    refused = CliRunner().invoke(server, [*store, "--public-host", "a.example"], env={"MODGAIT_TOKEN": ""})
    assert refused.exit_code == 2 and "needs a token" in refused.output


def _open_slow(url: str, source: str = "127.0.0.1") -> socket.socket:
    """A connection that has sent a request line and one header, and not the blank line."""
    host, port = url.rsplit("//", 1)[1].split(":")
    sock = socket.create_connection((host, int(port)), timeout=30, source_address=(source, 0))
    sock.sendall(b"POST /api/v1/jobs/claim HTTP/1.1\r\nHost: 127.0.0.1\r\n")
    return sock


def _closed_by_server(sock: socket.socket) -> bytes:
    """What the server sent before it closed the connection (waits up to the socket timeout)."""
    chunks = []
    try:
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    except ConnectionResetError:
        pass
    return b"".join(chunks)


@pytest.mark.e2e
def test_partial_headers_are_closed_after_the_header_timeout(tmp_path):
    with server_process(f"sqlite:///{tmp_path}/m.db", extra_args=["--header-timeout", "1"]) as url, \
            _open_slow(url) as sock:  # fmt: skip
        answer = _closed_by_server(sock)  # 30 s socket timeout: TimeoutError if never closed
        assert answer.startswith(b"HTTP/1.1 408 "), answer
        assert requests.get(f"{url}/api/v1/health", timeout=10).status_code == 200


@pytest.mark.e2e
def test_health_and_claims_answer_with_more_slow_connections_than_threads(tmp_path):
    """8 request threads and 40 connections that never finish their headers (the old
    gthread setup gave each a thread, and froze): other clients are still answered."""
    with server_process(f"sqlite:///{tmp_path}/m.db", threads=8, extra_args=["--header-timeout", "600"]) as url, \
            ExitStack() as stack:  # fmt: skip
        slow = [stack.enter_context(_open_slow(url, "127.0.0.2")) for _ in range(40)]
        for sock in slow:
            sock.sendall(b"X-Slow: 1\r\n")  # still sending, still not finished
        assert requests.get(f"{url}/api/v1/health", timeout=10).json()["status"] == "ok"
        claim = requests.post(f"{url}/api/v1/jobs/claim", json={"worker_id": "w-probe-0", "wait_s": 0}, timeout=10)
        assert claim.status_code == 200 and claim.json() == {"jobs": []}


@pytest.mark.e2e
def test_connections_over_the_cap_per_address_are_closed(tmp_path):
    log = tmp_path / "server.log"
    with server_process(f"sqlite:///{tmp_path}/m.db", extra_args=["--conns-per-addr", "4"], log_path=str(log)) as url, \
            ExitStack() as stack:  # fmt: skip
        for _ in range(4):
            stack.enter_context(_open_slow(url, "127.0.0.2"))
        with _open_slow(url, "127.0.0.2") as extra:
            assert _closed_by_server(extra) == b""  # closed unanswered
        assert requests.get(f"{url}/api/v1/health", timeout=10).status_code == 200  # from 127.0.0.1
    assert "refusing connections from 127.0.0.2" in log.read_text()


def test_sigterm_answers_a_waiting_claim(tmp_path):
    """A stopping server answers the long polls in flight (instead of holding them until its
    10 s graceful timeout and then dropping them): the worker is told 'no job' and connects
    again later. Timing-free: the claim waits 30 s, longer than the graceful timeout, so
    only an answer given by the drain itself can reach the client."""
    import os
    import signal
    import threading

    with server_process(f"sqlite:///{tmp_path}/m.db", threads=4) as srv:
        session = requests.Session()  # one kept-alive connection for both requests
        assert session.get(f"{srv}/api/v1/health", timeout=10).status_code == 200
        answers: list[object] = []

        def claim() -> None:
            try:
                answers.append(session.post(f"{srv}/api/v1/jobs/claim", json={"worker_id": "w-1-0", "wait_s": 30}, timeout=60))
            except requests.RequestException as err:
                answers.append(err)

        waiter = threading.Thread(target=claim)
        waiter.start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and requests.get(f"{srv}/api/v1/health", timeout=10).json()["long_polls_waiting"] < 1:
            time.sleep(0.05)
        os.kill(srv.proc.pid, signal.SIGTERM)
        waiter.join(timeout=60)
        assert srv.proc.wait(timeout=60) == 0
    (answer,) = answers
    assert isinstance(answer, requests.Response), answer
    assert answer.status_code == 200 and answer.json()["jobs"] == []


def test_the_drain_closes_idle_connections_and_waits_for_busy_ones():
    """What the graceful stop does to each open connection (``serving._close_idle_channels``):
    one with nothing in flight is closed (a kept-alive worker connection would otherwise
    bring its next claim and keep the stop busy to its timeout); one with a request queued,
    one being read and one with an answer not yet sent are left to finish."""
    from types import SimpleNamespace

    from modgait.server.serving import _close_idle_channels

    def channel(**state):
        return SimpleNamespace(**{"requests": [], "request": None, "total_outbufs_len": 0, "will_close": False, **state})

    idle, queued, reading, sending = channel(), channel(requests=[object()]), channel(request=object()), channel()
    sending.total_outbufs_len = 10
    servers = [SimpleNamespace(active_channels={1: idle, 2: queued}), SimpleNamespace(active_channels={3: reading, 4: sending})]
    assert _close_idle_channels(servers) is True
    assert [c.will_close for c in (idle, queued, reading, sending)] == [True, False, False, False]
    queued.requests, reading.request, sending.total_outbufs_len = [], None, 0
    assert _close_idle_channels(servers) is False and all(c.will_close for c in (queued, reading, sending))
