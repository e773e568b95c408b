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

from ..base import Store
from ..common import translate_errors
from ..errors import StoreUnavailable
from .artifacts import ArtifactsMixin
from .evaluations import EvaluationsMixin
from .jobs import JobsMixin
from .runs import RunsMixin

ASC, DESC = pymongo.ASCENDING, pymongo.DESCENDING

INDEXES: dict[str, list[tuple[list[tuple[str, int]], dict[str, Any]]]] = {
    "runs": [
        ([("created_at", DESC), ("_id", DESC)], {}),
        ([("status", ASC), ("created_at", DESC), ("_id", DESC)], {}),
        ([("legacy_key", ASC)], {"unique": True, "sparse": True}),
    ],
    "evaluations": [
        ([("run_id", ASC), ("idx", ASC)], {"unique": True}),
        ([("run_id", ASC), ("generation", ASC), ("fitness", ASC)], {}),
        ([("run_id", ASC), ("fitness", DESC), ("idx", ASC)], {}),
        ([("run_id", ASC), ("status", ASC)], {}),
        ([("staging", ASC)], {"sparse": True}),  # only evaluations of a post in progress
    ],
    "jobs": [
        ([("pool", ASC), ("status", ASC), ("created_at", ASC), ("idx", ASC), ("trial", ASC)], {}),
        ([("run_id", ASC), ("status", ASC), ("created_at", ASC), ("idx", ASC), ("trial", ASC)], {}),
        ([("status", ASC), ("lease_expires_at", ASC)], {}),
        ([("evaluation_id", ASC), ("trial", ASC)], {}),
    ],
    "artifact_chunks": [([("artifact", ASC), ("version", ASC), ("n", ASC)], {})],
}


@translate_errors((pymongo.errors.PyMongoError,), bugs=(pymongo.errors.DuplicateKeyError,))
class MongoStore(RunsMixin, EvaluationsMixin, JobsMixin, ArtifactsMixin, Store):
    """Store in a MongoDB database.

    Args:
        client: a ``pymongo.MongoClient`` (or ``mongomock.MongoClient``).
        db_name: the database to use.
    """

    def __init__(self, client: Any, db_name: str, *, url: str = "", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.url = url
        self._client = client
        # primary reads whatever the URL says: a claim reads the evaluations it just
        # marked running, and a secondary may not have them yet (read-your-writes)
        self._mdb = client.get_database(db_name, read_preference=pymongo.ReadPreference.PRIMARY)
        self._problems: dict[str, str] = {}
        self._next_sweep = 0.0
        try:
            for coll, specs in INDEXES.items():
                for keys, opts in specs:
                    self._mdb[coll].create_index(keys, **opts)
        except pymongo.errors.PyMongoError as exc:
            raise StoreUnavailable(f"cannot reach MongoDB: {type(exc).__name__}") from exc

    @property
    def _runs(self) -> Any:
        return self._mdb.runs

    @property
    def _evals(self) -> Any:
        return self._mdb.evaluations

    @property
    def _jobs(self) -> Any:
        return self._mdb.jobs

    def ping(self) -> None:
        self._mdb.command("ping")

    def close(self) -> None:
        self._client.close()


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
