"""Cost of the run document's labels (``parameters``, ``fitness_unit``): `python bench/run_labels.py`.

An in-process server on a temporary SQLite file holds 100 hexapod runs (cpg, fourier and
lsm in turn: 18 to 30 named parameters each). It prints the size and the median time of
``GET /runs?limit=100`` (the list carries only ``fitness_unit``) and of ``GET /runs/{id}``
(with every name), each with the labels and with the run as stored, and the time of the
first (uncached) naming of 100 runs. On a shared machine compare the pairs, not absolutes.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import modgait.server.api.runs as runs_api
from modgait.server import create_app

RUNS = 100
REPEATS = 30


def _median_ms(call: Callable[[], Any]) -> float:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def _server(folder: str) -> tuple[Any, list[str]]:
    client = create_app({"STORE_URL": f"sqlite:///{folder}/bench.db", "TESTING": True}).test_client()
    ids = []
    for i in range(RUNS):
        controller = ("cpg", "fourier", "lsm")[i % 3]
        problem = {"kind": "locomotion", "robot": {"preset": "hexapod"}, "controller": {"type": controller},
                   "sim": {"duration_s": 1.0 + i}}
        ids.append(client.post("/api/v1/runs", json={"problem": problem}).json["id"])
    return client, ids


def main() -> None:
    labelled = runs_api.named
    with tempfile.TemporaryDirectory() as folder:
        client, ids = _server(folder)
        runs_api._LABELS.clear()
        start = time.perf_counter()
        client.get(f"/api/v1/runs?limit={RUNS}")
        cold = (time.perf_counter() - start) * 1000
        for label, named in (("labels", labelled), ("as stored", lambda run, **_: run)):
            runs_api.named = named
            listing = client.get(f"/api/v1/runs?limit={RUNS}").data
            one = client.get(f"/api/v1/runs/{ids[2]}").data  # an lsm run: 30 names
            print(f"{label:>9}: GET /runs?limit={RUNS} {len(listing) / 1000:.0f} kB, "
                  f"{_median_ms(lambda: client.get(f'/api/v1/runs?limit={RUNS}')):.1f} ms; "
                  f"GET /runs/{{id}} (lsm) {len(one) / 1000:.1f} kB, "
                  f"{_median_ms(lambda: client.get(f'/api/v1/runs/{ids[2]}')):.2f} ms (medians of {REPEATS})")
        runs_api.named = labelled
        print(f"first GET /runs?limit={RUNS} after a server start (every run named anew): {cold:.1f} ms")


if __name__ == "__main__":
    main()
