"""What a hostile client's requests cost the task server (issue 33, items 2-4).

Each scenario runs in the Flask app in this process (no HTTP, one thread, a temporary
SQLite file) and prints the answer, the wall time and the peak of Python's allocations
during the request (``tracemalloc``; the test client's own copy of the body included):

* an 8.4 MB body of params for a run of dimension 3 (refused before it is parsed);
* a page of evaluations with the largest metrics a trial may carry (``fields=full``,
  ``limit=1000``; the page ends at its byte budget);
* a result forged from what ``GET /workers`` shows (the job and its holder's id);
* one client claiming 100 jobs under each of six worker ids (the per-address cap).

    python bench/hostile_clients.py
    python bench/hostile_clients.py --trials 200    # trials of 60 KB of metrics in the page
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

from modgait.server import create_app

PROBLEM = {"kind": "benchmark", "function": "sphere", "dimension": 3}


def measured(label: str, call: Callable[[], Any]) -> Any:
    tracemalloc.start()
    t0 = time.perf_counter()
    resp = call()
    took = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    size = len(resp.get_data())
    print(f"{label}: {resp.status_code} in {took * 1000:.0f} ms, {size / 1e6:.2f} MB answered, "
          f"peak {peak / 1e6:.1f} MB allocated")  # fmt: skip
    return resp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=200, help="trials of 60 KB of metrics in the listed run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        app = create_app({"STORE_URL": f"sqlite:///{tmp}/bench.db"})
        c = app.test_client()
        run = c.post("/api/v1/runs", json={"problem": PROBLEM, "algorithm": {"name": "random"}, "trials": 1}).json

        body = json.dumps({"params": [[0.123456789] * 3] * 200_000})  # 8.4 MB
        measured(f"params body of {len(body) / 1e6:.1f} MB, dimension 3",
                 lambda: c.post(f"/api/v1/runs/{run['id']}/evaluations", data=body, content_type="application/json"))

        c.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.1, 0.2, 0.3]] * args.trials})
        blob = {"path": "x" * 60_000}
        while jobs := c.post("/api/v1/jobs/claim", json={"worker_id": "bench-1-0", "max_jobs": 100}).json["jobs"]:
            results = [{"job_id": j["job_id"], "lease_token": j["lease_token"], "fitness": 1.0, "metrics": blob} for j in jobs]
            c.post("/api/v1/jobs/results", json={"worker_id": "bench-1-0", "results": results})
        page = measured(f"GET evaluations?limit=1000 of {args.trials} trials with 60 KB metrics",
                        lambda: c.get(f"/api/v1/runs/{run['id']}/evaluations?limit=1000"))
        print(f"  the page holds {len(page.json['evaluations'])} evaluations, next_cursor "
              f"{'set' if page.json['next_cursor'] else 'null'}")  # fmt: skip

        c.post(f"/api/v1/runs/{run['id']}/evaluations", json={"params": [[0.3, 0.2, 0.1]] * 1000})
        (job,) = c.post("/api/v1/jobs/claim", json={"worker_id": "honest-1-0"}).json["jobs"]
        forged = {"worker_id": "honest-1-0", "fitness": 1.797e308}
        measured("result forged with the job and worker ids only",
                 lambda: c.post(f"/api/v1/jobs/{job['job_id']}/result", json=forged))
        measured("result forged with a guessed secret",
                 lambda: c.post(f"/api/v1/jobs/{job['job_id']}/result", json={**forged, "lease_token": "A" * 43}))

        taken = [len(c.post("/api/v1/jobs/claim", json={"worker_id": f"hoarder-{i}", "max_jobs": 100}).json["jobs"])
                 for i in range(6)]  # fmt: skip
        other = app.test_client()
        other.environ_base["REMOTE_ADDR"] = "192.0.2.7"
        honest = len(other.post("/api/v1/jobs/claim", json={"worker_id": "elsewhere-1-0", "max_jobs": 100}).json["jobs"])
        print(f"one address, six worker ids claiming 100 each: took {taken} (cap {app.config['MAX_LEASED_PER_ADDRESS']}"
              f" per address, including honest-1-0's one); a worker elsewhere then got {honest}")  # fmt: skip
        app.extensions["modgait"].store_holder.close()


if __name__ == "__main__":
    main()
