"""A live server (real HTTP on loopback, SQLite in tmp) with worker threads, and a grid
cell on a benchmark problem so a whole grid runs in a second without pybullet."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from modgait.protocol.client import ApiClient, Retry
from modgait.server.embedded import live_server
from modgait.worker import Worker, WorkerConfig

from modgait.experiment.grid import Cell

FAST_RETRY = Retry(attempts=3, base_s=0.05, max_s=0.2)


@dataclass(frozen=True)
class BenchCell(Cell):
    """A grid cell whose problem is 4-D sphere (same naming, spec and budget logic)."""

    def problem(self) -> dict[str, Any]:
        return {"kind": "benchmark", "function": "sphere", "dimension": 4}


@contextmanager
def serving(directory: Path, workers: int = 2) -> Iterator[str]:
    """A live server on a SQLite file in `directory`, with `workers` worker threads; its URL.

    Threads share one process, and pybullet is not thread-safe (two trials simulated at once
    in one process give other fitnesses): a test that simulates robots needs one thread.
    `modgait worker` runs one process per worker."""
    n_workers = workers
    with live_server(f"sqlite:///{directory}/modgait.db") as url:
        workers = [Worker(lambda: ApiClient(url, retry=FAST_RETRY), f"exp-test-{i}",
                          WorkerConfig(wait_s=0.5, batch=4, final_flush_s=2.0)) for i in range(n_workers)]
        threads = [threading.Thread(target=w.work, daemon=True) for w in workers]
        for t in threads:
            t.start()
        try:
            yield url
        finally:
            for w in workers:
                w.shutdown.request("test over")
            for t in threads:
                t.join(timeout=10)


@pytest.fixture
def server(tmp_path) -> Iterator[Any]:
    with serving(tmp_path) as url:
        yield url


@pytest.fixture
def robot_server(tmp_path) -> Iterator[Any]:
    """A live server with one worker thread, for tests that simulate robots (see `serving`)."""
    with serving(tmp_path, workers=1) as url:
        yield url


@pytest.fixture
def make_client(server):
    return lambda: ApiClient(server, retry=FAST_RETRY)


@pytest.fixture
def bench_cell():
    """``bench_cell(method, seed=0, budget=16)``: a 1-trial sphere cell named like a grid run."""
    return lambda method, seed=0, budget=16: BenchCell("cpg", method, seed, budget, 10.0, 1, "quadruped",
                                                       prefix="t")


# (method, seed, budget): the report's GA (population 16 on 4-D, then 8 per generation:
# 28 = 16 + 8 + 4 cuts the third), CMA-ES (population 8: 20 cuts the third) and the
# report's sequential simplex
REPLAY_CELLS = (("ga-report", 3, 28), ("cma-es", 4, 20), ("nm-report", 5, 16))


@pytest.fixture(scope="module")
def exported_grid(tmp_path_factory) -> Path:
    """A folder of committed data (evaluations.jsonl.gz, runs.json) exported from runs of
    REPLAY_CELLS driven through a real server and workers; made once per test module."""
    from modgait.experiment.execute import GridExecutor
    from modgait.experiment.export import export

    base = tmp_path_factory.mktemp("grid")
    cells = [BenchCell("cpg", m, seed, budget, 10.0, 1, "quadruped", prefix="t") for m, seed, budget in REPLAY_CELLS]
    with serving(base) as url:
        outcomes = GridExecutor(lambda: ApiClient(url, retry=FAST_RETRY), concurrency=3).run(cells)
        assert all(o.status == "finished" for o in outcomes), outcomes
        with ApiClient(url, retry=FAST_RETRY) as client:
            export(client, [("grid", cells)], base / "experiments", server_note="test server", held_out=False)
    return base / "experiments"
