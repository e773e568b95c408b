"""The MongoDB backend (pymongo; ``mongomock://`` for tests).

Server processes keep nothing of their own: any number of gunicorn workers, or servers on
other machines, may share one database. Every state change is a single-document atomic
update (``find_one_and_update`` with the expected state in the filter), so concurrent
writers can never both win.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

import pymongo
import pymongo.errors

from ..translate import translate_errors
from .artifacts import MongoArtifacts
from .evaluations import MongoEvaluations
from .legacy import MongoLegacy
from .runs import MongoRuns


@translate_errors((pymongo.errors.PyMongoError,), bugs=(pymongo.errors.DuplicateKeyError,))
class MongoStore(MongoRuns, MongoEvaluations, MongoLegacy, MongoArtifacts):
    """The MongoDB store: its sections (each a ``MongoBase``) put together. Arguments as
    in ``MongoBase``."""


def mongo_store(url: str, *, server_selection_timeout_ms: int = 3000, **kwargs: Any) -> MongoStore:
    """``mongodb://host:27017/dbname`` (database defaults to ``modgait``), or
    ``mongomock://dbname`` for an in-memory fake (tests only)."""
    if url.startswith("mongomock://"):
        import mongomock

        name = url.removeprefix("mongomock://").strip("/") or "modgait"
        return MongoStore(mongomock.MongoClient(), name, url=url, **kwargs)
    # short timeouts: a request fails with 503 within seconds instead of hanging while
    # the database is away, and the driver reconnects by itself when it is back
    options = {
        "serverSelectionTimeoutMS": server_selection_timeout_ms,
        "connectTimeoutMS": server_selection_timeout_ms,
        "socketTimeoutMS": 30_000,
    }
    query = urlsplit(url).query.lower()
    options = {key: value for key, value in options.items() if f"{key.lower()}=" not in query}  # the URL wins
    client = pymongo.MongoClient(url, **options)
    name = urlsplit(url).path.strip("/") or "modgait"
    return MongoStore(client, name, url=url, **kwargs)


__all__ = ["MongoStore", "mongo_store"]
