"""SQLite connections: one per thread, WAL mode, and the schema.

Several gunicorn processes may open the same file: WAL lets readers proceed while one
writer commits, ``BEGIN IMMEDIATE`` takes the write lock up front so a read-then-write
transaction (a claim) can never interleave with another writer, and ``busy_timeout``
makes a writer wait for the lock instead of failing at once.
"""

from __future__ import annotations

import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    seq          INTEGER PRIMARY KEY AUTOINCREMENT,
    id           TEXT NOT NULL UNIQUE,
    name         TEXT NOT NULL,
    status       TEXT NOT NULL,
    problem      TEXT NOT NULL,
    dimension    INTEGER NOT NULL,
    algorithm    TEXT NOT NULL,
    budget       TEXT NOT NULL,
    trials       INTEGER NOT NULL,
    aggregate    TEXT NOT NULL,
    seed         INTEGER NOT NULL,
    generation   INTEGER NOT NULL DEFAULT 0,
    next_index   INTEGER NOT NULL DEFAULT 0,
    best_eval    TEXT,
    best_fitness REAL,
    pool         TEXT NOT NULL,
    legacy_key   TEXT UNIQUE,
    created_at   REAL NOT NULL,
    updated_at   REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS runs_by_created ON runs (created_at, id);
CREATE INDEX IF NOT EXISTS runs_by_status ON runs (status, created_at, id);

CREATE TABLE IF NOT EXISTS evaluations (
    id          TEXT PRIMARY KEY,
    run_id      TEXT NOT NULL,
    generation  INTEGER NOT NULL,
    idx         INTEGER NOT NULL,
    params      TEXT NOT NULL,
    status      TEXT NOT NULL,
    fitness     REAL,
    batch_key   TEXT,
    created_at  REAL NOT NULL,
    updated_at  REAL NOT NULL,
    finished_at REAL
);
CREATE UNIQUE INDEX IF NOT EXISTS evals_by_index ON evaluations (run_id, idx);
CREATE INDEX IF NOT EXISTS evals_by_generation ON evaluations (run_id, generation, fitness);
CREATE INDEX IF NOT EXISTS evals_by_fitness ON evaluations (run_id, fitness, idx);
CREATE INDEX IF NOT EXISTS evals_by_status ON evaluations (run_id, status);

CREATE TABLE IF NOT EXISTS batches (
    run_id      TEXT NOT NULL,
    batch_key   TEXT NOT NULL,
    ids         TEXT NOT NULL,
    params_hash TEXT NOT NULL,
    PRIMARY KEY (run_id, batch_key)
);

CREATE TABLE IF NOT EXISTS jobs (
    seq              INTEGER PRIMARY KEY AUTOINCREMENT,
    id               TEXT NOT NULL UNIQUE,
    run_id           TEXT NOT NULL,
    evaluation_id    TEXT NOT NULL,
    trial            INTEGER NOT NULL,
    seed             INTEGER NOT NULL,
    pool             TEXT NOT NULL,
    status           TEXT NOT NULL,
    attempt          INTEGER NOT NULL DEFAULT 0,
    worker_id        TEXT,
    lease_expires_at REAL,
    fitness          REAL,
    metrics          TEXT,
    error            TEXT,
    wall_time_s      REAL,
    started_at       REAL,
    finished_at      REAL
);
CREATE INDEX IF NOT EXISTS jobs_pending ON jobs (pool, status, seq);
CREATE INDEX IF NOT EXISTS jobs_pending_by_run ON jobs (run_id, status, seq);
CREATE INDEX IF NOT EXISTS jobs_by_lease ON jobs (status, lease_expires_at);
CREATE INDEX IF NOT EXISTS jobs_by_evaluation ON jobs (evaluation_id, trial);

CREATE TABLE IF NOT EXISTS workers (
    worker_id   TEXT PRIMARY KEY,
    host        TEXT,
    first_seen  REAL NOT NULL,
    last_seen   REAL NOT NULL,
    jobs_done   INTEGER NOT NULL DEFAULT 0,
    jobs_failed INTEGER NOT NULL DEFAULT 0,
    current_job TEXT
);

CREATE TABLE IF NOT EXISTS artifacts (
    run_id       TEXT NOT NULL,
    name         TEXT NOT NULL,
    content_type TEXT NOT NULL,
    size         INTEGER NOT NULL,
    data         BLOB NOT NULL,
    created_at   REAL NOT NULL,
    PRIMARY KEY (run_id, name)
);

CREATE TABLE IF NOT EXISTS legacy_counters (
    optim_problem TEXT PRIMARY KEY,
    next_run      INTEGER NOT NULL
);
"""


class Database:
    """Hands each thread its own connection to one SQLite file."""

    def __init__(self, path: str, busy_timeout_ms: int = 10_000) -> None:
        self.path = path
        self.busy_timeout_ms = busy_timeout_ms
        self._local = threading.local()
        self._lock = threading.Lock()
        self._all: list[sqlite3.Connection] = []
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        # CREATE ... IF NOT EXISTS is safe when several processes start on one file at once
        self.conn().executescript(SCHEMA)

    def _connect(self) -> sqlite3.Connection:
        # isolation_level=None: we issue BEGIN/COMMIT ourselves; check_same_thread=False
        # only so close() may run from another thread, each connection is used by one.
        conn = sqlite3.connect(
            self.path,
            timeout=self.busy_timeout_ms / 1000,
            isolation_level=None,
            check_same_thread=False,
        )
        conn.row_factory = sqlite3.Row
        conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_ms)}")
        conn.execute("PRAGMA journal_mode = WAL")
        # NORMAL is durable against process crashes in WAL mode (only an OS crash may lose
        # the last transactions) and makes commits cheap.
        conn.execute("PRAGMA synchronous = NORMAL")
        with self._lock:
            self._all.append(conn)
        return conn

    def conn(self) -> sqlite3.Connection:
        """This thread's connection (a new one after fork, never one shared with the parent)."""
        local = self._local
        if getattr(local, "pid", None) != os.getpid():
            local.conn = self._connect()
            local.pid = os.getpid()
        return local.conn

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """A write transaction holding the database's write lock from its first statement."""
        conn = self.conn()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")

    @contextmanager
    def read(self) -> Iterator[sqlite3.Connection]:
        """A read transaction: one consistent snapshot for several SELECTs."""
        conn = self.conn()
        conn.execute("BEGIN")
        try:
            yield conn
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    def close(self) -> None:
        with self._lock:
            conns, self._all = self._all, []
        for conn in conns:
            with suppress(sqlite3.Error):
                conn.close()
