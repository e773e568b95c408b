"""A live server (real HTTP on loopback, SQLite in tmp) and in-process worker threads."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from modgait.protocol.client import ApiClient, Retry
from modgait.server.embedded import live_server
from modgait.worker import Worker, WorkerConfig

FAST_RETRY = Retry(attempts=3, base_s=0.05, max_s=0.2)


@pytest.fixture
def server(tmp_path) -> Iterator[Any]:
    with live_server(f"sqlite:///{tmp_path}/modgait.db", config={"MAX_ATTEMPTS": 2}) as url:
        yield url


@pytest.fixture
def client(server) -> Iterator[ApiClient]:
    with ApiClient(server, retry=FAST_RETRY) as c:
        yield c


@contextmanager
def worker_threads(
    url: str, n: int = 2, evaluate: Callable[..., Any] | None = None, batch: int = 4
) -> Iterator[list[Worker]]:
    """n workers in threads of this process (benchmark problems need no pybullet)."""
    workers = [
        Worker(
            lambda: ApiClient(url, retry=FAST_RETRY),
            f"test-0-{i}",
            WorkerConfig(wait_s=0.5, batch=batch, final_flush_s=2.0),
            evaluate=evaluate,
        )
        for i in range(n)
    ]
    threads = [threading.Thread(target=w.work, name=w.worker_id, daemon=True) for w in workers]
    for t in threads:
        t.start()
    try:
        yield workers
    finally:
        for w in workers:
            w.shutdown.request("test over")
        for t in threads:
            t.join(timeout=10)
        assert not any(t.is_alive() for t in threads), "a worker thread did not stop"


@pytest.fixture
def workers(server) -> Callable[..., Any]:
    """``with workers(n=2, evaluate=None):`` runs worker threads against the live server."""
    return lambda **kw: worker_threads(server, **kw)
