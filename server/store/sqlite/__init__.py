"""The embedded SQLite backend (the default): one file, no server to install."""

from __future__ import annotations

import sqlite3
from typing import Any

from ..base import Store
from ..common import translate_errors
from ..errors import StoreUnavailable
from .artifacts import ArtifactsMixin
from .connection import Database
from .evaluations import EvaluationsMixin
from .jobs import JobsMixin
from .runs import RunsMixin


@translate_errors((sqlite3.DatabaseError,), bugs=(sqlite3.IntegrityError, sqlite3.ProgrammingError))
class SqliteStore(RunsMixin, EvaluationsMixin, JobsMixin, ArtifactsMixin, Store):
    """Store in one SQLite file (WAL mode; safe for several processes on one machine).

    Args:
        path: the database file (created with its folder if missing).
        busy_timeout_ms: how long a writer waits for the write lock before the request
            fails with ``StoreUnavailable`` (503).
    """

    def __init__(self, path: str, *, busy_timeout_ms: int = 10_000, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.path = path
        self.url = f"sqlite:///{path}"
        self._problems: dict[str, str] = {}
        self._aggregates: dict[str, str] = {}
        try:
            self._db = Database(path, busy_timeout_ms=busy_timeout_ms)
        except sqlite3.Error as exc:
            raise StoreUnavailable(f"cannot open SQLite database {path!r}: {exc}") from exc

    def ping(self) -> None:
        self._db.conn().execute("SELECT 1").fetchone()

    def close(self) -> None:
        self._db.close()


def sqlite_store(url: str, **kwargs: Any) -> SqliteStore:
    """``sqlite:///relative/path.db`` or ``sqlite:////absolute/path.db``."""
    path = url.removeprefix("sqlite://")
    path = path[1:] if path.startswith("/") else path
    if not path:
        raise ValueError("sqlite store URL needs a path: sqlite:///path/to/modgait.db")
    return SqliteStore(path, **kwargs)


__all__ = ["SqliteStore", "sqlite_store"]
