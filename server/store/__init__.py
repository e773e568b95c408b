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
from .errors import (
    Conflict,
    InvalidArgument,
    InvalidResult,
    LeaseLost,
    NotFound,
    StoreError,
    StoreUnavailable,
)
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


# query options that carry a secret: MongoDB's tlsCertificateKeyFilePassword (and the older
# sslPEMKeyPassword), authMechanismProperties (e.g. AWS_SESSION_TOKEN:...), and anything named
# like a password, secret or token
_SECRET_OPTION_WORDS = ("password", "secret", "token", "authmechanismproperties")


def redact_url(url: str) -> str:
    """The URL with every secret replaced (the password of its user, and the values of
    query options that carry one), fit for logs, the startup banner and ``/health``."""
    if "://" not in url:
        return url
    scheme, rest = url.split("://", 1)
    rest, hash_, fragment = rest.partition("#")
    rest, question, query = rest.partition("?")
    if "@" in rest:
        creds, host = rest.rsplit("@", 1)
        user = creds.split(":", 1)[0]
        rest = f"{user}:***@{host}"
    if query:
        query = "&".join(_redact_option(part) for part in query.split("&"))
    return f"{scheme}://{rest}{question}{query}{hash_}{fragment}"


def _redact_option(part: str) -> str:
    name, eq, value = part.partition("=")
    if eq and value and any(word in name.lower() for word in _SECRET_OPTION_WORDS):
        return f"{name}=***"
    return part


__all__ = [
    "DEFAULT_STORE_URL",
    "Conflict",
    "InvalidArgument",
    "InvalidResult",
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
