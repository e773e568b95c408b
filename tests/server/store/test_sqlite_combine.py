"""SQLite's write queue: writes waiting behind the writer are run by it, in their order, in
one transaction where each op's failure is its own (``server/store/sqlite/combine.py``)."""

from __future__ import annotations

import sqlite3
import threading
import time
from typing import Any

import pytest
from modgait.server.store.sqlite.connection import Database

from tests.server.store.test_sqlite_connection import FailingCommit


def insert(name: str, record: list[tuple[str, str]] | None = None, fail: bool = False) -> Any:
    def op(conn: sqlite3.Connection) -> str:
        conn.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES (?, 1)", (name,))
        if record is not None:
            record.append((name, threading.current_thread().name))
        if fail:
            raise ValueError(f"{name} refused")
        return name

    return op


def names(db: Database) -> list[str]:
    return [row[0] for row in db.conn().execute("SELECT optim_problem FROM legacy_counters ORDER BY optim_problem")]


def queue_behind_a_write(db: Database, ops: list[Any]) -> tuple[list[threading.Thread], dict[int, Any]]:
    """Start one thread per op while this thread holds the write lock, each queued before
    the next starts; returns the threads and where their outcomes go."""
    outcomes: dict[int, Any] = {}

    def call(i: int, op: Any) -> None:
        try:
            outcomes[i] = db.run(op)
        except Exception as exc:  # the test looks at it
            outcomes[i] = exc

    threads = []
    for i, op in enumerate(ops):
        t = threading.Thread(target=call, args=(i, op), name=f"t{i}")
        t.start()
        threads.append(t)
        deadline = time.monotonic() + 10
        while len(db._writes._queue) < i + 1:  # bounded: the thread queues itself at once
            assert time.monotonic() < deadline, "op never queued"
            time.sleep(0.001)
    return threads, outcomes


def test_ops_waiting_behind_a_writer_run_in_their_order_in_one_thread(tmp_path: Any) -> None:
    db = Database(str(tmp_path / "t.db"))
    record: list[tuple[str, str]] = []
    with db.write() as conn:
        conn.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('block', 1)")
        threads, outcomes = queue_behind_a_write(db, [insert(f"op{i}", record) for i in range(5)])
    for t in threads:
        t.join(10)
    assert outcomes == {i: f"op{i}" for i in range(5)}  # each caller gets its own result
    assert [name for name, _ in record] == [f"op{i}" for i in range(5)]  # in the order they queued
    assert {thread for _, thread in record} == {"t0"}  # the first one ran the others' too
    assert names(db) == ["block", "op0", "op1", "op2", "op3", "op4"]
    db.close()


def test_a_failing_op_undoes_only_its_own_writes(tmp_path: Any) -> None:
    db = Database(str(tmp_path / "t.db"))
    with db.write():
        ops = [insert("a"), insert("b", fail=True), insert("c")]
        threads, outcomes = queue_behind_a_write(db, ops)
    for t in threads:
        t.join(10)
    assert outcomes[0] == "a" and outcomes[2] == "c"
    assert isinstance(outcomes[1], ValueError) and str(outcomes[1]) == "b refused"
    assert names(db) == ["a", "c"]
    db.close()


def test_a_failed_commit_fails_every_op_of_the_group_and_the_next_write_works(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = Database(str(tmp_path / "t.db"))
    failing = FailingCommit(db.conn())
    with db.write():
        monkeypatch.setattr(db, "conn", lambda: failing)  # the group's writer gets this one
        threads, outcomes = queue_behind_a_write(db, [insert("a"), insert("b"), insert("c")])
    for t in threads:
        t.join(10)
    assert all(isinstance(o, sqlite3.OperationalError) and "disk is full" in str(o) for o in outcomes.values())
    assert not failing.in_transaction
    assert db.run(insert("d")) == "d"
    monkeypatch.undo()
    assert names(db) == ["d"]  # nothing of the failed group was written
    db.close()


def test_a_failed_commit_leaves_an_op_that_failed_first_its_own_error(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = Database(str(tmp_path / "t.db"))
    failing = FailingCommit(db.conn())
    with db.write():
        monkeypatch.setattr(db, "conn", lambda: failing)
        threads, outcomes = queue_behind_a_write(db, [insert("a"), insert("b", fail=True)])
    for t in threads:
        t.join(10)
    assert isinstance(outcomes[0], sqlite3.OperationalError) and "disk is full" in str(outcomes[0])
    assert isinstance(outcomes[1], ValueError) and str(outcomes[1]) == "b refused"  # not the COMMIT's error
    monkeypatch.undo()
    assert names(db) == []
    db.close()


def test_an_op_taken_by_the_writer_is_waited_for_past_its_timeout(tmp_path: Any) -> None:
    """Once the writer has taken an op out of the queue, the op's thread waits for its
    answer however long the writer takes: it was not withdrawn, so giving up would leave
    a write done (or to be done) that its caller was told had failed."""
    timeout_s = 0.5
    db = Database(str(tmp_path / "t.db"), busy_timeout_ms=int(timeout_s * 1000))
    queued: dict[str, float] = {}

    def slow(conn: sqlite3.Connection) -> str:
        # run by the writer with "late" already taken along: outlast late's timeout, from
        # when it queued (waiting on the clock, not for a fixed time, so a slow machine
        # only makes this longer)
        deadline = queued["late"] + timeout_s + 0.3
        while time.monotonic() < deadline:
            time.sleep(0.01)
        return insert("slow")(conn)

    with db.write():
        threads, outcomes = queue_behind_a_write(db, [slow, insert("late")])
        queued["late"] = time.monotonic()
    for t in threads:
        t.join(10)
    assert outcomes == {0: "slow", 1: "late"}
    assert names(db) == ["late", "slow"]
    db.close()


def test_an_op_that_cannot_start_in_time_is_withdrawn(tmp_path: Any) -> None:
    db = Database(str(tmp_path / "t.db"), busy_timeout_ms=200)
    with db.write():
        threads, outcomes = queue_behind_a_write(db, [insert("late")])
        threads[0].join(10)  # gives up while this block still holds the lock
    assert isinstance(outcomes[0], sqlite3.OperationalError) and "locked" in str(outcomes[0])
    assert not db._writes._queue
    assert db.run(insert("next")) == "next"
    assert names(db) == ["next"]
    db.close()


def test_write_blocks_and_ops_share_the_queue(tmp_path: Any) -> None:
    """A write block queued among ops takes its turn in its own thread; the ops queued
    after it run after it."""
    db = Database(str(tmp_path / "t.db"))
    record: list[tuple[str, str]] = []

    def block() -> None:
        with db.write() as conn:
            conn.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('block', 1)")
            record.append(("block", threading.current_thread().name))

    def wait_queued(n: int) -> None:
        deadline = time.monotonic() + 10
        while len(db._writes._queue) < n:
            assert time.monotonic() < deadline, "never queued"
            time.sleep(0.001)

    with db.write():
        first, _ = queue_behind_a_write(db, [insert("a", record)])
        blocker = threading.Thread(target=block, name="blocker")
        blocker.start()
        wait_queued(2)
        later = threading.Thread(target=db.run, args=(insert("b", record),), name="later")
        later.start()
        wait_queued(3)
    for t in [*first, blocker, later]:
        t.join(10)
    assert record == [("a", "t0"), ("block", "blocker"), ("b", "later")]
    assert names(db) == ["a", "b", "block"]
    db.close()


def test_a_writer_whose_connection_cannot_open_fails_at_once_without_queueing(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A writer whose connection cannot open (a new request thread's first write, out of
    file descriptors) fails its own op only, before it queues: it neither waits for the
    write role nor holds it (a connection opens outside it), and the ops queued go on."""
    db = Database(str(tmp_path / "t.db"))
    opened = db.conn

    def conn() -> sqlite3.Connection:
        if threading.current_thread().name == "t1":
            raise sqlite3.OperationalError("unable to open database file")
        return opened()

    outcomes: dict[int, Any] = {}

    def call(i: int) -> None:
        try:
            outcomes[i] = db.run(insert(f"op{i}"))
        except Exception as exc:  # the test looks at it
            outcomes[i] = exc

    with db.write():
        monkeypatch.setattr(db, "conn", conn)
        # daemon threads: with a bug, one may wait forever and must not hold pytest's exit up
        threads = [threading.Thread(target=call, args=(i,), name=f"t{i}", daemon=True) for i in range(2)]
        threads[0].start()
        deadline = time.monotonic() + 10
        while len(db._writes._queue) < 1:  # bounded: the thread queues itself at once
            assert time.monotonic() < deadline, "op never queued"
            time.sleep(0.001)
        threads[1].start()
        threads[1].join(10)  # while the write block still holds the role: t1 never waited for it
        assert not threads[1].is_alive(), "the op whose connection failed waited for the write role"
        assert len(db._writes._queue) == 1
    threads[0].join(10)
    assert not threads[0].is_alive(), "an op queued behind the writer was never answered"
    assert isinstance(outcomes[1], sqlite3.OperationalError) and "unable to open" in str(outcomes[1])
    assert outcomes[0] == "op0"
    monkeypatch.undo()
    assert db.run(insert("next")) == "next"  # the write role was handed on
    assert names(db) == ["next", "op0"]
    db.close()


def test_a_connection_left_inside_a_transaction_is_rolled_back_before_the_next_write(tmp_path: Any) -> None:
    # e.g. a ROLLBACK that failed: the thread's next write must neither fail on BEGIN
    # ("cannot start a transaction within a transaction") nor commit the stale statements
    db = Database(str(tmp_path / "t.db"))
    conn = db.conn()
    conn.execute("BEGIN")
    conn.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('stale', 1)")
    assert db.run(insert("a")) == "a"
    with db.write() as c:
        c.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('b', 1)")
    assert names(db) == ["a", "b"]
    db.close()
