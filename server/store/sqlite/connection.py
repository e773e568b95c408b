"""SQLite connections: one per thread, WAL mode, and the schema.

Several gunicorn processes may open the same file: WAL lets readers proceed while one
writer commits, ``BEGIN IMMEDIATE`` takes the write lock up front so a read-then-write
transaction (a claim) can never interleave with another writer, and ``busy_timeout``
makes a writer wait for the lock instead of failing at once.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TypeVar

from .. import timing
from .combine import MAX_PASSES, Slot, WriteQueue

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
    updated_at   REAL NOT NULL,
    requires     TEXT NOT NULL DEFAULT '[]',
    environment  TEXT,
    validates    TEXT,
    validation_key TEXT,
    tags         TEXT NOT NULL DEFAULT '[]',
    note         TEXT,
    archived     INTEGER NOT NULL DEFAULT 0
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
    finished_at REAL,
    prune_below REAL,
    upper_bound REAL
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
    finished_at      REAL,
    lease_token      TEXT,
    client_addr      TEXT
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
    current_job TEXT,
    plugins     TEXT,
    exited_at   REAL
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


CHECKPOINT_S = 1.0
# the WAL is cut back to this size whenever it is reset (SQLite keeps a WAL file as large as
# it ever grew otherwise, so a burst of writes kept its disk space for good: on a full disk
# freeing space elsewhere then did not bring writes back)
JOURNAL_SIZE_LIMIT = 4 * 1024 * 1024
T = TypeVar("T")


def checkpoint(conn: sqlite3.Connection) -> None:
    """Fold the WAL back into the database file (PASSIVE: never blocks anyone), and when it
    has grown past ``JOURNAL_SIZE_LIMIT`` and is all folded back, truncate it if that can be
    done at once."""
    busy, log_pages, done_pages = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
    page_size = conn.execute("PRAGMA page_size").fetchone()[0]
    if not busy and log_pages > 0 and log_pages == done_pages and log_pages * page_size > JOURNAL_SIZE_LIMIT:
        # without waiting: TRUNCATE takes the write lock and then waits for readers of the
        # old WAL, so a busy handler would hold every writer off meanwhile; busy now, the
        # next round tries again
        (timeout,) = conn.execute("PRAGMA busy_timeout").fetchone()
        conn.execute("PRAGMA busy_timeout = 0")
        try:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
        finally:
            conn.execute(f"PRAGMA busy_timeout = {int(timeout)}")


def _run_in_savepoint(conn: sqlite3.Connection, slot: Slot) -> None:
    """One op of a group: its own failure undoes only its own writes. A failure that broke
    the transaction itself (ROLLBACK TO fails) propagates and fails the whole group."""
    conn.execute("SAVEPOINT op")
    slot.started = time.perf_counter()
    try:
        slot.result = slot.op(conn)  # type: ignore[misc]
    except Exception as exc:
        slot.error = exc
        conn.execute("ROLLBACK TO op")
    finally:
        slot.finished = time.perf_counter()
    conn.execute("RELEASE op")


class Database:
    """Hands each thread its own connection to one SQLite file."""

    def __init__(self, path: str, busy_timeout_ms: int = 10_000) -> None:
        self.path = path
        self.busy_timeout_ms = busy_timeout_ms
        self._local = threading.local()
        self._lock = threading.Lock()
        # Writers queue here rather than in SQLite's busy handler, which polls by sleeping
        # 1, 2, 5, 10, ... 100 ms and so adds tens of ms under load: threads of one process
        # in a FIFO queue whose head runs the queued writes too (combine.py), processes on
        # a sidecar flock polled at sub-millisecond steps. SQLite's own lock and
        # busy_timeout still guard against writers that do not take these locks (another
        # program, an old server).
        self._writes = WriteQueue()
        self._lock_path = f"{path}-writelock"
        self._lock_fds: dict[int, int] = {}
        # (owning thread, connection): connections of finished threads are closed when the
        # next one is opened (werkzeug's threaded server runs each request on a new thread)
        self._all: list[tuple[threading.Thread, sqlite3.Connection]] = []
        self._owner_pid = os.getpid()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self._closed = threading.Event()
        self._checkpointer_pid: int | None = None
        # CREATE ... IF NOT EXISTS is safe when several processes start on one file at once
        self.conn().executescript(SCHEMA)
        self._add_columns()

    def _add_columns(self) -> None:
        """Columns added after a database was created: a file from an older modgait gets
        them (its runs require no plugin and record no environment)."""
        conn = self.conn()
        added = (("runs", "requires", "TEXT NOT NULL DEFAULT '[]'"), ("runs", "environment", "TEXT"),
                 ("workers", "plugins", "TEXT"), ("workers", "exited_at", "REAL"), ("jobs", "lease_token", "TEXT"),
                 ("jobs", "client_addr", "TEXT"), ("runs", "validates", "TEXT"), ("runs", "validation_key", "TEXT"),
                 ("evaluations", "prune_below", "REAL"), ("evaluations", "upper_bound", "REAL"),
                 ("runs", "tags", "TEXT NOT NULL DEFAULT '[]'"), ("runs", "note", "TEXT"),
                 ("runs", "archived", "INTEGER NOT NULL DEFAULT 0"))  # fmt: skip
        for table, name, decl in added:
            have = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
            if name not in have:
                with suppress(sqlite3.OperationalError):  # another process added it first
                    conn.execute(f"ALTER TABLE {table} ADD COLUMN {name} {decl}")
        # on the added columns, so after them (a NULL key, every other run's, is never a duplicate)
        conn.execute("CREATE INDEX IF NOT EXISTS runs_by_validates ON runs (validates, created_at)")
        conn.execute("CREATE UNIQUE INDEX IF NOT EXISTS runs_by_validation_key ON runs (validation_key)")

    def _open(self) -> sqlite3.Connection:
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
        # no checkpoint inside a request's COMMIT (it fsyncs the database file, which can
        # take long on a busy disk, while writers wait): a background thread does them
        conn.execute("PRAGMA wal_autocheckpoint = 0")
        conn.execute(f"PRAGMA journal_size_limit = {JOURNAL_SIZE_LIMIT}")
        return conn

    def _connect(self) -> sqlite3.Connection:
        """A new connection for the calling thread, registered so ``close`` finds it."""
        conn = self._open()
        with self._lock:
            if self._owner_pid != os.getpid():
                # forked: the parent's connections are the parent's business, never touch them
                self._all, self._owner_pid = [], os.getpid()
            dead = [c for t, c in self._all if not t.is_alive()]
            self._all = [(t, c) for t, c in self._all if t.is_alive()]
            self._all.append((threading.current_thread(), conn))
        for old in dead:
            with suppress(sqlite3.Error):
                old.close()
        return conn

    def conn(self) -> sqlite3.Connection:
        """This thread's connection (a new one after fork, never one shared with the parent)."""
        local = self._local
        if getattr(local, "pid", None) != os.getpid():
            local.conn = self._connect()
            local.pid = os.getpid()
            self._ensure_checkpointer()
        return local.conn

    def _ensure_checkpointer(self) -> None:
        """One daemon thread per process folds the WAL back into the database file every
        ``CHECKPOINT_S`` (PASSIVE: it never blocks readers or writers)."""
        if self._checkpointer_pid == os.getpid():
            return
        self._checkpointer_pid = os.getpid()
        threading.Thread(target=self._checkpoint_loop, name="sqlite-checkpoint", daemon=True).start()

    def _checkpoint_loop(self) -> None:
        conn: sqlite3.Connection | None = None  # its own, unregistered: only this thread closes it
        pid = os.getpid()
        while not self._closed.wait(CHECKPOINT_S) and os.getpid() == pid:
            try:
                conn = conn or self._open()
                checkpoint(conn)
            except sqlite3.Error:
                if conn is not None:
                    with suppress(sqlite3.Error):
                        conn.close()
                conn = None  # the file may be away for a moment; try again next time
        if conn is not None:
            with suppress(sqlite3.Error):
                conn.close()

    def _lock_fd(self) -> int:
        pid = os.getpid()  # flocks belong to open files: one per process, never inherited
        fd = self._lock_fds.get(pid)
        if fd is None:
            fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            self._lock_fds = {pid: fd}
        return fd

    def _acquire_file_lock(self, deadline: float) -> int:
        fd = self._lock_fd()
        pause = 0.0001
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return fd
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise sqlite3.OperationalError("database is locked (write lock held by another process)") from None
                time.sleep(pause)
                pause = min(pause * 2, 0.002)

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """A write transaction holding the database's write lock from its first statement
        (for writes that are not hot enough to be worth ``run``)."""
        slot = Slot(None)
        conn = self.conn()  # before queueing, as in ``run``
        self._wait_turn(slot)  # a write block is never run by another thread: our turn
        try:
            with self._transaction(conn):
                yield conn
        finally:
            self._writes.hand_on()

    @contextmanager
    def _transaction(self, conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
        """One write transaction on ``conn`` under the cross-process file lock: committed
        when the block ends, rolled back when it (or COMMIT) raises. The caller holds this
        process's write turn."""
        fd = self._acquire_file_lock(time.monotonic() + self.busy_timeout_ms / 1000)
        try:
            if conn.in_transaction:  # a ROLLBACK that failed earlier: never build on it
                conn.rollback()
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
                conn.execute("COMMIT")
            except BaseException:
                # also when COMMIT itself failed (disk full, I/O error): a transaction
                # left open would make every later BEGIN on this thread's connection
                # fail, and the server would answer 503 until restarted
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)

    def run(self, op: Callable[[sqlite3.Connection], T]) -> T:
        """``op(conn)`` in a write transaction, and its result (or exception). Under load the
        transaction may be shared with other threads' ops, each in a savepoint of its own,
        and run by whichever thread holds the write role (``combine``): ``op`` must only
        use the connection it is given, and is answered once the transaction committed."""
        slot = Slot(op)
        # this thread's connection before it queues: opening one (a request thread's first
        # write: connect, pragmas, the schema read, statements prepared anew) costs about
        # as much as a write, better not spent holding the write role while others wait;
        # and when it cannot open (out of file descriptors), only this op fails
        self.conn()
        t0 = time.perf_counter()
        if self._wait_turn(slot):
            try:
                group, passes = [slot, *self._writes.take_ops()], 0
                while group:
                    self._run_group(group)
                    passes += 1
                    group = self._writes.take_ops() if passes < MAX_PASSES else []
            finally:
                self._writes.hand_on()
        timing.add("lockwait", slot.started - t0)
        timing.add("lock", slot.finished - slot.started)
        # after its own writes until it is answered: the rest of its group, the COMMIT and,
        # for the thread that ran the group, the further groups it ran for others
        timing.add("commit", time.perf_counter() - slot.finished)
        return slot.outcome()

    def _wait_turn(self, slot: Slot) -> bool:
        try:
            return self._writes.wait_turn(slot, self.busy_timeout_ms / 1000)
        except TimeoutError:
            raise sqlite3.OperationalError("database is locked (by other threads of this process)") from None

    def _run_group(self, group: list[Slot]) -> None:
        """Run the ops of ``group`` in one transaction (each in a savepoint when there are
        several) and wake their threads. When the transaction fails, every op of the group
        fails (nothing of it was written)."""
        try:
            # inside the try: the ops of ``group`` are out of the queue, so however this
            # fails (a new thread's connection may not open), their threads must be woken
            with self._transaction(self.conn()) as conn:
                if len(group) == 1:
                    slot = group[0]
                    slot.started = time.perf_counter()
                    slot.result = slot.op(conn)  # type: ignore[misc]
                    slot.finished = time.perf_counter()
                else:
                    for slot in group:
                        _run_in_savepoint(conn, slot)
        except BaseException as exc:
            for slot in group:
                slot.result = None
                slot.error = slot.error or exc
                slot.finished = slot.finished or time.perf_counter()
                slot.started = slot.started or slot.finished
        finally:
            for slot in group:
                slot.done.set()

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
        """Close this thread's connection and those of finished threads. Connections of
        threads still running (a request in flight) are left to them: closing a connection
        another thread is using can crash the interpreter. They are closed when freed."""
        self._closed.set()
        me = threading.current_thread()
        with self._lock:
            conns = [c for t, c in self._all if t is me or not t.is_alive()]
            self._all = []
        if getattr(self._local, "pid", None) == os.getpid():
            del self._local.conn, self._local.pid
        for conn in conns:
            with suppress(sqlite3.Error):
                conn.close()
        fds, self._lock_fds = self._lock_fds, {}
        for fd in fds.values():
            with suppress(OSError):
                os.close(fd)
