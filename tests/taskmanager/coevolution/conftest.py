"""The live server on both stores, and real worker processes (`modgait worker --procs n`)
against it: pybullet simulations are not to share a process's threads."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from modgait.server.embedded import live_server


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
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("MODGAIT_TOKEN", None)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "modgait",
            "worker",
            "--server",
            url,
            "--procs",
            str(n),
            "--batch",
            "1",
            "--wait",
            "0.5",
            "-q",
        ],
        env=env,
    )
    try:
        yield proc
    finally:
        proc.send_signal(signal.SIGTERM)  # the supervisor stops its workers and exits
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def worker_processes(server) -> Callable[..., Any]:
    """``with worker_processes(n=2):`` runs `modgait worker` processes on the live server."""
    return lambda n=2: worker_procs(server, n)
