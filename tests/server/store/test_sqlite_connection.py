"""SQLite's write transactions recover from a failed COMMIT (the backend's own plumbing)."""

from __future__ import annotations

import sqlite3
from typing import Any

import pytest
from modgait.server.store.sqlite.connection import Database


class FailingCommit:
    """A connection whose next COMMIT fails, as on a full disk."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self._conn = conn
        self.fail_next_commit = True

    def execute(self, sql: str, *args: Any) -> Any:
        if sql == "COMMIT" and self.fail_next_commit:
            self.fail_next_commit = False
            raise sqlite3.OperationalError("database or disk is full")
        return self._conn.execute(sql, *args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


def test_failed_commit_rolls_back_and_the_next_write_works(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    db = Database(str(tmp_path / "t.db"))
    conn = FailingCommit(db.conn())
    monkeypatch.setattr(db, "conn", lambda: conn)
    with pytest.raises(sqlite3.OperationalError, match="disk is full"), db.write() as c:
        c.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('a', 1)")
    assert not conn.in_transaction  # left open, every later BEGIN IMMEDIATE would fail
    with db.write() as c:
        c.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('b', 1)")
    names = [row[0] for row in db.conn().execute("SELECT optim_problem FROM legacy_counters")]
    assert names == ["b"]
    monkeypatch.undo()
    db.close()


def test_the_wal_is_bounded_and_truncated_after_a_burst(tmp_path: Any) -> None:
    """Issue 33, item 6: the WAL kept the size of its largest burst for good (no
    journal_size_limit), so freeing disk space elsewhere did not bring writes back."""
    import os

    from modgait.server.store.sqlite.connection import JOURNAL_SIZE_LIMIT, checkpoint

    db = Database(str(tmp_path / "t.db"))
    assert db.conn().execute("PRAGMA journal_size_limit").fetchone()[0] == JOURNAL_SIZE_LIMIT
    blob = os.urandom(1024 * 1024)
    for i in range(3):  # 3 transactions of 3 MB: a WAL of about 9 MB
        with db.write() as c:
            c.executemany("INSERT INTO artifacts VALUES ('r', ?, 'x', 1, ?, 0)", [(f"{i}-{k}", blob) for k in range(3)])
    wal = tmp_path / "t.db-wal"
    assert wal.stat().st_size > 2 * JOURNAL_SIZE_LIMIT
    checkpoint(db.conn())
    assert wal.stat().st_size <= JOURNAL_SIZE_LIMIT
    with db.write() as c:  # and writing goes on
        c.execute("INSERT INTO legacy_counters (optim_problem, next_run) VALUES ('a', 1)")
    db.close()


def test_a_database_from_before_several_objectives_gets_their_columns(tmp_path: Any) -> None:
    path = str(tmp_path / "old.db")
    conn = sqlite3.connect(path)
    conn.executescript(_without_fitnesses())  # the schema as an older modgait made it
    conn.close()
    conn = Database(path).conn()
    for table in ("jobs", "evaluations"):
        assert "fitnesses" in {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}


def _without_fitnesses() -> str:
    from modgait.server.store.sqlite.connection import SCHEMA

    lines = [line for line in SCHEMA.splitlines() if not line.strip().startswith("fitnesses ")]
    assert len(lines) == len(SCHEMA.splitlines()) - 2
    return "\n".join(lines)
