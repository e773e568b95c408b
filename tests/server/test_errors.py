"""Store outages answer 503 and recover by themselves; unexpected errors are a bare 500."""

from __future__ import annotations

import logging
import sqlite3

from modgait.server import create_app
from modgait.server.store import StoreUnavailable, open_store


class FlakyStore:
    """Delegates to a real store, but raises what ``failure`` holds while it is set."""

    def __init__(self, inner):
        self.inner = inner
        self.url = inner.url
        self.failure = None

    def __getattr__(self, name):
        attr = getattr(self.inner, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            if self.failure is not None:
                raise self.failure
            return attr(*args, **kwargs)

        return call


def test_store_outage_is_503_then_recovers(tmp_path, error_of):
    flaky = FlakyStore(open_store(f"sqlite:///{tmp_path}/m.db"))
    client = create_app({"STORE": flaky}).test_client()
    assert client.get("/api/v1/runs").status_code == 200
    flaky.failure = StoreUnavailable("store unavailable: ServerSelectionTimeoutError")
    for path in ("/api/v1/runs", "/api/v1/health", "/api/v1/workers"):
        resp = client.get(path)
        error_of(resp, 503, "store_unavailable")
        assert resp.headers["Retry-After"] == "1"
    resp = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "wait_s": 5})
    error_of(resp, 503, "store_unavailable")
    flaky.failure = None
    assert client.get("/api/v1/runs").status_code == 200


def test_sqlite_driver_errors_become_503(tmp_path, error_of):
    store = open_store(f"sqlite:///{tmp_path}/m.db")
    client = create_app({"STORE": store}).test_client()
    conn = sqlite3.connect(f"{tmp_path}/m.db", isolation_level=None)
    conn.execute("BEGIN EXCLUSIVE")  # another process holding the write lock for too long
    try:
        store._db.busy_timeout_ms = 50
        store._db.conn().execute("PRAGMA busy_timeout = 50")
        resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}})
        error_of(resp, 503, "store_unavailable")
    finally:
        conn.execute("ROLLBACK")
        conn.close()
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2}})
    assert resp.status_code == 201


def test_unreachable_mongodb_is_503_not_a_hang(error_of):
    # nothing listens on port 9 of loopback: server selection fails fast
    client = create_app({"STORE_URL": "mongodb://127.0.0.1:9/modgait?serverSelectionTimeoutMS=300&connectTimeoutMS=300"}).test_client()
    error_of(client.get("/api/v1/runs"), 503, "store_unavailable")


def test_unexpected_error_is_generic_500(tmp_path, caplog, error_of):
    flaky = FlakyStore(open_store(f"sqlite:///{tmp_path}/m.db"))
    flaky.failure = RuntimeError("secret internal detail")
    client = create_app({"STORE": flaky}).test_client()
    caplog.set_level(logging.ERROR)
    resp = client.get("/api/v1/runs")
    err = error_of(resp, 500, "internal_error")
    assert "secret" not in resp.get_data(as_text=True) and err["message"] == "internal server error"
    assert "secret internal detail" in caplog.text  # logged for the operator


def test_a_full_disk_is_said_as_such_and_writes_come_back(tmp_path, error_of, caplog):
    """Issue 33, item 6: a full disk was reported as "store is unreachable"."""
    from tests.server.store.test_sqlite_connection import FailingCommit

    store = open_store(f"sqlite:///{tmp_path}/m.db")
    client = create_app({"STORE": store}).test_client()
    body = {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 1}}
    conn = FailingCommit(store._db.conn())
    store._db.conn = lambda: conn  # this thread's writes: the next COMMIT fails as on a full disk
    with caplog.at_level(logging.ERROR, logger="modgait.server"):
        error = error_of(client.post("/api/v1/runs", json=body), 503, "store_full")
    assert "disk is full" in error["message"]
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR][0].startswith("store full")
    assert client.post("/api/v1/runs", json=body).status_code == 201  # space again: writes work
    assert len(client.get("/api/v1/runs").json["runs"]) == 1
