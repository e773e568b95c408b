"""The test helpers other parts use: a real HTTP server in-process, on either backend;
and a smoke run of the load benchmark so it cannot rot."""

from __future__ import annotations

import importlib.util
import os
import time
import uuid
from pathlib import Path

import pytest
import requests
from modgait.server.embedded import live_server

from modgait.local_server import server_process

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("backend", ["sqlite", "mongomock"])
def test_full_cycle_over_http(tmp_path, backend):
    url = f"sqlite:///{tmp_path}/m.db" if backend == "sqlite" else f"mongomock://live{uuid.uuid4().hex[:8]}"
    with live_server(url, token="tok") as srv:
        assert srv.startswith("http://127.0.0.1:") and srv.url == str(srv)
        h = srv.headers()
        api = f"{srv}/api/v1"
        assert requests.get(f"{api}/runs", timeout=5).status_code == 401
        run = requests.post(f"{api}/runs", json={"problem": {"kind": "benchmark", "function": "rosenbrock", "dimension": 2},
                                                 "trials": 3, "seed": 1}, headers=h, timeout=5).json()  # fmt: skip
        ids = requests.post(f"{api}/runs/{run['id']}/evaluations", json={"params": [[0.0, 0.0], [0.5, 0.5]], "batch_key": "g0"},
                            headers=h, timeout=5).json()["ids"]  # fmt: skip
        jobs = requests.post(f"{api}/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 10, "wait_s": 1}, headers=h, timeout=5).json()["jobs"]
        assert len(jobs) == 6
        for job in jobs:
            r = requests.post(f"{api}/jobs/{job['job_id']}/result",
                              json={"lease_token": job["lease_token"], "worker_id": "w-1-0", "fitness": float(job["trial"]) - job["params"][0]}, headers=h, timeout=5)  # fmt: skip
            assert r.json() == {"accepted": True}
        waited = requests.post(f"{api}/evaluations/wait", json={"ids": ids, "timeout_s": 5}, headers=h, timeout=10).json()
        assert waited["pending"] == [] and [e["fitness"] for e in waited["done"]] == [0.0, -0.5]
        hist = requests.get(f"{api}/runs/{run['id']}/history", headers=h, timeout=5).json()["generations"]
        assert hist[0]["best"] == 0.0 and hist[0]["median"] == -0.25
        assert srv.store.get_run(run["id"])["counts"]["done"] == 2


def test_load_bench_smoke(tmp_path):
    spec = importlib.util.spec_from_file_location("server_load", ROOT / "bench" / "server_load.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    with live_server(f"sqlite:///{tmp_path}/m.db") as url:
        for batched in (False, True):
            result = bench.load_round(url, n_workers=4, jobs=60, batch=4, procs=2, batched=batched)
            assert result["exactly_once"] and result["trials"] == 60 and result["trials_per_s"] > 0
            assert result["steady_p99_ms"] is None or result["steady_p99_ms"] >= 0
            assert result["claims_peak"] >= 0 and result["claims_mean_per_window"] >= 0
        h = bench.history_latency(url, f"sqlite:///{tmp_path}/m.db", 2000, 20)
        assert h["evaluations"] == 2000 and h["history_median_ms"] > 0


def test_server_process_in_a_session_of_its_own(tmp_path):
    with server_process(f"sqlite:///{tmp_path}/m.db", threads=4, new_session=True) as srv:
        assert os.getsid(srv.proc.pid) == srv.proc.pid != os.getsid(0)
        assert requests.get(f"{srv}/api/v1/health", timeout=5).status_code == 200
    assert srv.proc.poll() is not None  # stopped on exit all the same


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="pinning the server apart needs 2 CPUs")
def test_load_bench_pins_the_server_apart_from_the_load(tmp_path):
    spec = importlib.util.spec_from_file_location("server_load", ROOT / "bench" / "server_load.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    mine = os.sched_getaffinity(0)
    cpu = min(mine)
    try:
        with server_process(f"sqlite:///{tmp_path}/m.db", workers=2, threads=4) as srv:
            # the server answers once one gunicorn worker is up; the second may fork later
            deadline = time.monotonic() + 60.0
            while len(bench._process_tree(srv.proc.pid)) < 3 and time.monotonic() < deadline:
                time.sleep(0.1)
            bench.pin_server(srv.proc.pid, {cpu})
            procs = bench._process_tree(srv.proc.pid)
            assert len(procs) >= 3  # gunicorn's master and its two workers
            threads = [int(t.name) for p in procs for t in Path(f"/proc/{p}/task").iterdir()]
            assert {frozenset(os.sched_getaffinity(t)) for t in threads} == {frozenset({cpu})}
            assert os.sched_getaffinity(0) == mine - {cpu}
            assert requests.get(f"{srv}/api/v1/health", timeout=5).status_code == 200
    finally:
        os.sched_setaffinity(0, mine)


def test_stopping_answers_long_polls_and_waits_for_requests_in_flight(tmp_path):
    """Leaving ``live_server`` ends the claims that wait (instead of leaving them to be cut
    off when the interpreter exits, which aborts a process inside pydantic-core) and
    returns only once the requests in flight have answered."""
    import threading

    answers: list[int] = []
    with live_server(f"sqlite:///{tmp_path}/m.db") as srv:
        def claim() -> None:
            r = requests.post(f"{srv}/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 1, "wait_s": 30}, timeout=60)
            answers.append(r.status_code)

        waiter = threading.Thread(target=claim)
        waiter.start()
        deadline = time.monotonic() + 30
        while srv.app.extensions["modgait"].slots.waiting == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert srv.app.extensions["modgait"].slots.waiting == 1
        started = time.monotonic()
    assert time.monotonic() - started < 20  # the 30 s wait was cut short
    waiter.join(timeout=10)
    assert answers == [200]
    assert srv.app.extensions["modgait"].slots.waiting == 0


def test_end_long_polls_answers_a_waiting_claim_while_the_server_runs_on(tmp_path):
    """``LiveServer.end_long_polls`` (what `modgait demo` calls before stopping its workers)
    answers a claim parked in its 30 s poll at once, and the server goes on answering."""
    import threading

    answers: list[dict] = []
    with live_server(f"sqlite:///{tmp_path}/m.db") as srv:
        def claim() -> None:
            r = requests.post(f"{srv}/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 1, "wait_s": 30}, timeout=60)
            answers.append(r.json())

        waiter = threading.Thread(target=claim)
        waiter.start()
        deadline = time.monotonic() + 30
        while srv.app.extensions["modgait"].slots.waiting == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert srv.app.extensions["modgait"].slots.waiting == 1
        srv.end_long_polls()
        waiter.join(timeout=20)  # far below the poll's 30 s: answered by end_long_polls
        assert not waiter.is_alive() and answers == [{"jobs": []}]
        assert requests.get(f"{srv}/api/v1/health", timeout=5).status_code == 200



def test_stopping_ends_a_connection_whose_request_never_comes(tmp_path):
    """A client interrupted between connecting and sending its request (Ctrl-C in
    `modgait demo` lands there often) keeps its socket open until its exception is done
    with; leaving ``live_server`` ends that connection instead of waiting for it for the
    10 s allowed to requests in flight."""
    import socket
    import threading

    def handlers() -> set[threading.Thread]:
        return {t for t in threading.enumerate() if "process_request_thread" in t.name}

    with live_server(f"sqlite:///{tmp_path}/m.db") as srv:
        host, port = srv.rsplit("//", 1)[1].split(":")
        before = handlers()
        conn = socket.create_connection((host, int(port)), timeout=30)
        conn.sendall(b"GET /api/v1/health HTTP/1.1\r\n")  # and never the rest
        deadline = time.monotonic() + 30
        while not handlers() - before and time.monotonic() < deadline:
            time.sleep(0.02)
        mine = handlers() - before
        assert mine, "the server took the connection"
    conn.settimeout(5)  # a server that waited for the request still holds it open here
    try:
        while conn.recv(65536):  # the truncated request may get its 400 first
            pass
    finally:
        conn.close()  # the end of the stream came: the server closed it
    assert not any(t.is_alive() for t in mine)
