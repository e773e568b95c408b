"""The embedded SQLite backend (the default): one file, no server to install."""

from __future__ import annotations

import sqlite3
from typing import Any

from ..translate import translate_errors
from .artifacts import SqliteArtifacts
from .evaluations import SqliteEvaluations
from .legacy import SqliteLegacy
from .runs import SqliteRuns


@translate_errors((sqlite3.DatabaseError,), bugs=(sqlite3.IntegrityError, sqlite3.ProgrammingError))
class SqliteStore(SqliteRuns, SqliteEvaluations, SqliteLegacy, SqliteArtifacts):
    """The SQLite store: its sections (each a ``SqliteBase``) put together. Arguments as
    in ``SqliteBase``."""


def sqlite_store(url: str, **kwargs: Any) -> SqliteStore:
    """``sqlite:///relative/path.db`` or ``sqlite:////absolute/path.db``."""
    path = url.removeprefix("sqlite://")
    path = path[1:] if path.startswith("/") else path
    if not path:
        raise ValueError("sqlite store URL needs a path: sqlite:///path/to/modgait.db")
    return SqliteStore(path, **kwargs)


__all__ = ["SqliteStore", "sqlite_store"]
