"""Stores: where runs, evaluations, jobs, workers and artifacts live.

``open_store(url)`` picks the backend from the URL scheme:

* ``sqlite:///path/to/modgait.db`` — embedded SQLite (default; nothing to install)
* ``mongodb://host:27017/dbname`` (or ``mongodb+srv://``) — MongoDB through pymongo
* ``mongomock://dbname`` — in-memory fake MongoDB, for tests only (single process)
"""

from __future__ import annotations

from typing import Any

from modgait.protocol.wire import TrialOutcome

from .base import Store
from .errors import Conflict, InvalidArgument, LeaseLost, NotFound, StoreError, StoreUnavailable
from .legacy import LegacyStore

DEFAULT_STORE_URL = "sqlite:///./modgait-data/modgait.db"


def open_store(url: str, **kwargs: Any) -> Store:
    """Open the store at ``url``; ``kwargs`` (``lease_s``, ``max_attempts``, ``clock``)
    go to the backend. Raises ``ValueError`` for an unknown scheme and
    ``StoreUnavailable`` when the database cannot be opened."""
    if url.startswith("sqlite://"):
        from .sqlite import sqlite_store

        return sqlite_store(url, **kwargs)
    if url.startswith(("mongodb://", "mongodb+srv://", "mongomock://")):
        from .mongo import mongo_store

        return mongo_store(url, **kwargs)
    raise ValueError(f"unknown store URL {url!r}: use sqlite:///path.db or mongodb://host/db")


def redact_url(url: str) -> str:
    """The URL with any password replaced, fit for logs and the startup banner."""
    if "@" not in url or "://" not in url:
        return url
    scheme, rest = url.split("://", 1)
    creds, host = rest.rsplit("@", 1)
    user = creds.split(":", 1)[0]
    return f"{scheme}://{user}:***@{host}"


__all__ = [
    "DEFAULT_STORE_URL",
    "Conflict",
    "InvalidArgument",
    "LeaseLost",
    "LegacyStore",
    "NotFound",
    "Store",
    "StoreError",
    "StoreUnavailable",
    "TrialOutcome",
    "open_store",
    "redact_url",
]
