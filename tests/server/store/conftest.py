"""One contract suite for every store backend (Optuna-style).

Backends: ``sqlite`` (a temp file), ``mongomock`` (in-memory fake, single-threaded) and
``mongo`` (a live MongoDB at ``MODGAIT_TEST_MONGO_URI``, skipped without it). Every test
that takes the ``store`` fixture runs once per backend.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import pytest
from modgait.server.store import Store, TrialOutcome, open_store

MONGO_URI = os.environ.get("MODGAIT_TEST_MONGO_URI")
BACKENDS = ["sqlite", "mongomock", "mongo"]


class FakeClock:
    """Deterministic time: leases expire when a test says so, not when the machine is slow."""

    def __init__(self, start: float = 1_800_000_000.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def _mongo_store(**kwargs: Any) -> tuple[Store, Callable[[], None]]:
    import pymongo
    from modgait.server.store.mongo import MongoStore

    client = pymongo.MongoClient(MONGO_URI, serverSelectionTimeoutMS=3000)
    name = f"modgait_test_{uuid.uuid4().hex[:12]}"
    parts = urlsplit(MONGO_URI)
    url = urlunsplit((parts.scheme, parts.netloc, f"/{name}", parts.query, ""))  # openable by other processes
    store = MongoStore(client, name, url=url, **kwargs)

    def cleanup() -> None:
        client.drop_database(name)
        client.close()

    return store, cleanup


def make_store(backend: str, tmp_path: Any, **kwargs: Any) -> tuple[Store, Callable[[], None]]:
    if backend == "sqlite":
        store = open_store(f"sqlite:///{tmp_path}/store-{uuid.uuid4().hex[:6]}.db", **kwargs)
        return store, store.close
    if backend == "mongomock":
        store = open_store(f"mongomock://t{uuid.uuid4().hex[:12]}", **kwargs)
        return store, store.close
    if not MONGO_URI:
        pytest.skip("live MongoDB tests need MODGAIT_TEST_MONGO_URI (e.g. mongodb://127.0.0.1:27017)")
    return _mongo_store(**kwargs)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def store(backend: str, tmp_path: Any, clock: FakeClock) -> Iterator[Store]:
    st, cleanup = make_store(backend, tmp_path, lease_s=60.0, max_attempts=3, clock=clock)
    yield st
    cleanup()


def run_spec(**overrides: Any) -> dict[str, Any]:
    dimension = overrides.pop("dimension", 3)
    spec = {
        "name": "test-run",
        "problem": {"kind": "benchmark", "function": "sphere", "dimension": dimension},
        "dimension": dimension,
        "algorithm": {"name": "random", "options": {"batch": 4}},
        "budget": {"max_evaluations": 100, "max_generations": None},
        "trials": 3,
        "aggregate": "min",
        "seed": 7,
    }
    spec.update(overrides)
    return spec


@pytest.fixture
def make_run(store: Store) -> Callable[..., dict[str, Any]]:
    """``make_run(trials=2, aggregate="mean", ...)`` -> a new Run."""

    def make(**overrides: Any) -> dict[str, Any]:
        return store.create_run(run_spec(**overrides))

    return make


@pytest.fixture
def finish() -> Callable[..., None]:
    """``finish(store, jobs, fitness_of)``: post a result for each job as its claimer."""

    def post(store: Store, jobs: list[dict[str, Any]], worker: str, fitness_of: Callable[[dict[str, Any]], float]) -> None:
        for job in jobs:
            assert store.post_result(job["job_id"], worker, job["lease_token"], TrialOutcome(fitness=fitness_of(job), metrics={"trial": job["trial"]}))

    return post


@pytest.fixture
def spec_factory() -> Callable[..., dict[str, Any]]:
    return run_spec


@pytest.fixture
def store_factory(tmp_path: Any) -> Iterator[Callable[..., Store]]:
    """``store_factory(backend, **kwargs)`` -> a fresh store, closed after the test."""
    cleanups: list[Callable[[], None]] = []

    def factory(backend_name: str, **kwargs: Any) -> Store:
        st, cleanup = make_store(backend_name, tmp_path, **kwargs)
        cleanups.append(cleanup)
        return st

    yield factory
    for cleanup in cleanups:
        cleanup()


@pytest.fixture
def reopen_work() -> Callable[[Store, list[str]], None]:
    """``reopen_work(store, evaluation_ids)``: put evaluations and their jobs back to pending
    behind the store's back: what a close that a crash interrupted leaves in a closed run
    (MongoDB closes in steps), or a database written by an older server."""

    def reopen(store: Store, ids: list[str]) -> None:
        from modgait.server.store.sqlite import SqliteStore

        if isinstance(store, SqliteStore):
            marks = ",".join("?" * len(ids))
            with store._db.write() as conn:
                conn.execute(f"UPDATE evaluations SET status = 'pending', finished_at = NULL WHERE id IN ({marks})", ids)
                conn.execute(f"UPDATE jobs SET status = 'pending', finished_at = NULL WHERE evaluation_id IN ({marks})", ids)
        else:
            store._evals.update_many({"_id": {"$in": ids}}, {"$set": {"status": "pending", "finished_at": None}})
            store._jobs.update_many({"evaluation_id": {"$in": ids}}, {"$set": {"status": "pending", "finished_at": None}})

    return reopen
