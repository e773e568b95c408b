"""The store going away for a few seconds: the server answers 503, clients ride it out.

An embedded SQLite file cannot become "unreachable" the way a database server can (there is
no connection to lose, and as root a chmod does not lock the server out), so two faults
stand in for it:

* an outage injected in-process: a store wrapper that raises ``StoreUnavailable`` on every
  call for a few seconds, behind the real app and a real HTTP server, with real worker and
  task-manager processes as clients: exactly what a stopped MongoDB looks like to the server;
* the real SQLite failure that comes closest: another process holding the database's write
  lock (a stuck `sqlite3` shell, a backup tool) for longer than the server's busy timeout,
  so that writes fail with "database is locked" and are answered 503.

For MongoDB, what can be tested without a mongod on this machine is the real driver's
failure path: a server whose MongoDB does not answer (nothing listens on its port) serves
503s promptly, without hanging requests, and workers wait for it. The recovery half needs a
MongoDB that can be stopped and started, which is not available here (the store contract
suite covers MongoDB through mongomock and, with MODGAIT_TEST_MONGO_URI, a live one).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from typing import Any

import pytest
import requests
from modgait.server.embedded import free_port, live_server
from modgait.server.store import StoreUnavailable, open_store

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]


class FlakyStore:
    """Wraps a real store; while `down` is set, every call raises StoreUnavailable."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.down = threading.Event()
        self.refused = 0
        self._lock = threading.Lock()

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._inner, name)
        if not callable(attr) or name == "close":
            return attr

        def call(*args: Any, **kwargs: Any) -> Any:
            if self.down.is_set():
                with self._lock:
                    self.refused += 1
                raise StoreUnavailable("injected outage")
            return attr(*args, **kwargs)

        return call


def assert_unavailable(resp: requests.Response) -> None:
    assert resp.status_code == 503, resp.text
    assert resp.json()["error"]["code"] == "store_unavailable"
    assert "Traceback" not in resp.text and "injected" not in resp.text


def test_store_outage_gives_503_then_everyone_recovers(cluster: Any, reference: Any, tmp_path: Any) -> None:
    c = cluster
    flaky = FlakyStore(open_store(f"sqlite:///{tmp_path}/outage.db", lease_s=c.lease_s))
    with live_server(config={"STORE": flaky, "LEASE_S": c.lease_s}) as url:
        c.attach(url)
        workers = [c.start_worker(), c.start_worker()]
        tm = c.start_optimise()
        run_id = c.wait_run_id()
        c.wait_until(lambda: (c.counts(run_id) or {}).get("done", 0) >= 6, 60, "6 evaluations done", proc=tm, poll_s=0.01)
        done_before = c.counts(run_id)["done"]
        flaky.down.set()
        try:
            assert_unavailable(requests.get(f"{url}/api/v1/health", timeout=5))
            assert_unavailable(requests.get(f"{url}/api/v1/runs/{run_id}", timeout=5))
            assert_unavailable(requests.post(f"{url}/api/v1/jobs/claim", json={"worker_id": "probe"}, timeout=5))
            time.sleep(3.0)  # longer than a lease
            for proc in [*workers, tm]:
                assert proc.alive(), f"{proc.name} gave up during the outage\n{proc.output()[-2000:]}"
            refused = flaky.refused
            assert refused > 3, "the clients kept trying (and got 503s)"
        finally:
            flaky.down.clear()
        c.finish(tm)
        snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    assert 0 < done_before < 24


LOCKER = """
import sqlite3, sys, time
conn = sqlite3.connect(sys.argv[1], isolation_level=None, timeout=30)
conn.execute("BEGIN IMMEDIATE")  # the write lock: every other writer waits, then fails
print("locked", flush=True)
time.sleep(float(sys.argv[2]))
conn.execute("ROLLBACK")
print("released", flush=True)
"""


@pytest.mark.slow
def test_sqlite_write_lock_held_elsewhere_gives_503_then_recovers(cluster: Any, reference: Any) -> None:
    c = cluster
    c.start_server()
    workers = [c.start_worker(), c.start_worker()]
    tm = c.start_optimise()
    run_id = c.wait_run_id()
    c.wait_until(lambda: (c.counts(run_id) or {}).get("done", 0) >= 6, 60, "6 evaluations done", proc=tm, poll_s=0.01)
    # the server's busy timeout is 10 s: hold the lock for longer, so writes time out
    locker = subprocess.Popen([sys.executable, "-c", LOCKER, str(c.db), "12"], stdout=subprocess.PIPE, text=True)
    try:
        assert locker.stdout is not None and locker.stdout.readline().strip() == "locked"
        started = time.monotonic()
        # a write (creating a run) waits for the lock, then gets the contract's 503
        probe = requests.post(f"{c.url}/api/v1/runs", timeout=30,
                              json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}})
        waited = time.monotonic() - started
        assert_unavailable(probe)
        assert 5 < waited < 15, waited
        # reads go on in WAL mode: the dashboard and task managers still see the run
        assert requests.get(f"{c.url}/api/v1/runs/{run_id}", timeout=5).status_code == 200
        assert locker.wait(timeout=20) == 0
    finally:
        if locker.poll() is None:
            locker.kill()
            locker.wait()
    for proc in [*workers, tm]:
        assert proc.alive(), f"{proc.name} gave up while the store was locked\n{proc.output()[-2000:]}"
    c.finish(tm)
    c.snapshot(run_id).assert_same_as(reference)


def test_unreachable_mongodb_gives_prompt_503s(cluster: Any) -> None:
    c = cluster
    nobody = free_port()  # nothing listens there: connection refused, like a stopped mongod
    c.start_server(store_url=f"mongodb://127.0.0.1:{nobody}/modgait", wait=c.answers)
    worker = c.start_worker()

    # many clients at once: each must get its 503 within about one connect attempt (3 s),
    # not queue behind the others' attempts (the N-th used to wait N x 3 s: 48 s for the 16th;
    # the bound below leaves a slow machine room and still tells the two apart)
    answers: list[tuple[float, requests.Response | Exception]] = []

    def one() -> None:
        started = time.monotonic()
        try:
            resp: requests.Response | Exception = requests.get(f"{c.url}/api/v1/runs", timeout=60)
        except requests.RequestException as exc:
            resp = exc
        answers.append((time.monotonic() - started, resp))

    threads = [threading.Thread(target=one) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=90)
    assert len(answers) == 16
    for _, resp in answers:
        assert isinstance(resp, requests.Response), resp
        assert_unavailable(resp)
    slowest = max(seconds for seconds, _ in answers)
    assert slowest < 20, f"requests queued behind each other: slowest {slowest:.1f} s"

    for method, path, body in (("GET", "/health", None),
                               ("POST", "/jobs/claim", {"worker_id": "probe-0", "wait_s": 5}),
                               ("POST", "/runs", {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}})):
        started = time.monotonic()
        resp = c.http.request(method, f"{c.url}/api/v1{path}", json=body, timeout=30)
        assert_unavailable(resp)
        assert resp.headers.get("Retry-After")
        assert time.monotonic() - started < 20, f"{path} took too long to give up"
    assert worker.alive(), f"the worker gave up on a server whose store is away\n{worker.output()[-2000:]}"
    assert c.server is not None and c.server.alive()
