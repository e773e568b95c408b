"""The live server on both stores, and real worker processes (`modgait worker --procs n`)
against it: pybullet simulations are not to share a process's threads."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from modgait.server.embedded import live_server

from modgait.local_workers import start_workers, stop_workers


@pytest.fixture(params=["sqlite", "mongomock"])
def server(request, tmp_path) -> Iterator[str]:
    """A live server on SQLite and on MongoDB (mongomock): what a co-evolution stores goes
    through the store interface, so it must work on both."""
    url = (
        f"sqlite:///{tmp_path}/modgait.db" if request.param == "sqlite" else "mongomock://coevolve"
    )
    with live_server(url, config={"MAX_ATTEMPTS": 2}) as base:
        yield base


@contextmanager
def worker_procs(url: str, n: int = 2) -> Iterator[subprocess.Popen[bytes]]:
    """`n` processes claiming one job at a time, so that a small generation spreads over them."""
    proc = start_workers(url, n, batch=1, wait_s=0.5, quiet=True)
    try:
        yield proc
    finally:
        stop_workers(proc)  # warm: the supervisor stops its workers and exits


@pytest.fixture
def worker_processes(server) -> Callable[..., Any]:
    """``with worker_processes(n=2):`` runs `modgait worker` processes on the live server."""
    return lambda n=2: worker_procs(server, n)
