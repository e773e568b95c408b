"""A short load test: 64 concurrent fake workers on loopback, one of them killed mid-way.

The server runs as a real `modgait server` process (gunicorn, SQLite, 2 s leases). 63 fake
workers are threads of this process; the 64th is a separate process that is SIGKILLed
while it holds leased jobs. Every job must be done exactly once (one accepted result per
job, nothing lost, nothing twice), the killed worker's jobs by somebody else after their
leases expired. The figures are printed.
"""

from __future__ import annotations

import collections
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import requests

from modgait.local_server import server_process

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]

THREADS = 63  # + 1 worker process = 64
JOBS = 2000
LEASE_S = 2.0
BATCH = 4
DEADLINE_S = 90.0

VICTIM = r"""
import sys, time, requests
url, run_id = sys.argv[1], sys.argv[2]
s = requests.Session()
while True:
    jobs = s.post(f"{url}/api/v1/jobs/claim", json={"worker_id": "victim-0", "max_jobs": 4, "wait_s": 1,
                                                   "run_id": run_id}, timeout=30).json()["jobs"]
    for job in jobs:
        time.sleep(0.05)  # a slow trial: it nearly always holds a lease
        x = job["params"]
        r = s.post(f"{url}/api/v1/jobs/{job['job_id']}/result",
                   json={"lease_token": job["lease_token"], "worker_id": "victim-0", "fitness": -sum(v * v for v in x)}, timeout=30).json()
        if r.get("accepted"):
            print(job["evaluation_id"], job["trial"], flush=True)
"""


class Tally:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.accepted: list[tuple[str, int, str]] = []  # (evaluation id, trial, worker id)
        self.ignored = 0  # accepted: false (a result for a job already done)
        self.lost = 0  # 409 lease_lost
        self.claim_ms: list[float] = []
        self.result_ms: list[float] = []
        self.empty_claims = 0
        self.errors: list[str] = []


def fake_worker(url: str, run_id: str, wid: str, tally: Tally, finished: threading.Event) -> None:
    s = requests.Session()
    deadline = time.monotonic() + DEADLINE_S
    try:
        while not finished.is_set() and time.monotonic() < deadline:
            t0 = time.perf_counter()
            resp = s.post(f"{url}/api/v1/jobs/claim", timeout=30,
                          json={"worker_id": wid, "max_jobs": BATCH, "wait_s": 0.5, "run_id": run_id})
            claim_ms = (time.perf_counter() - t0) * 1000
            if resp.status_code != 200:
                raise AssertionError(f"claim {resp.status_code} {resp.text[:200]}")
            body = resp.json()
            jobs = body["jobs"]
            with tally.lock:
                tally.claim_ms.append(claim_ms)
                tally.empty_claims += not jobs
            if not jobs:
                if body.get("retry_after_s"):
                    time.sleep(body["retry_after_s"])
                continue
            for job in jobs:
                fitness = -sum(v * v for v in job["params"])
                t0 = time.perf_counter()
                r = s.post(f"{url}/api/v1/jobs/{job['job_id']}/result", timeout=30,
                           json={"worker_id": wid, "lease_token": job["lease_token"], "fitness": fitness})
                with tally.lock:
                    tally.result_ms.append((time.perf_counter() - t0) * 1000)
                    if r.status_code == 200 and r.json()["accepted"]:
                        tally.accepted.append((job["evaluation_id"], job["trial"], wid))
                    elif r.status_code == 200:
                        tally.ignored += 1
                    elif r.status_code == 409:
                        tally.lost += 1
                    else:
                        tally.errors.append(f"result {r.status_code} {r.text[:200]}")
    except Exception as exc:  # reported by the test, not swallowed
        with tally.lock:
            tally.errors.append(f"{wid}: {type(exc).__name__}: {exc}")
    finally:
        s.close()


def pct(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100)[int(q) - 1] if len(values) >= 2 else float("nan")


def test_64_workers_one_killed_every_job_done_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with server_process(f"sqlite:///{tmp_path}/load.db", threads=128, lease_s=LEASE_S,
                        log_path=str(tmp_path / "server.log")) as url:
        api = requests.Session()
        run = api.post(f"{url}/api/v1/runs", timeout=10, json={
            "name": "load", "problem": {"kind": "benchmark", "function": "sphere", "dimension": 4},
            "algorithm": {"name": "random"}, "trials": 1, "seed": 1,
        }).json()
        run_id = run["id"]
        params = [[((i * 7 + k) % 200) / 100 - 1 for k in range(4)] for i in range(JOBS)]
        posted = api.post(f"{url}/api/v1/runs/{run_id}/evaluations", timeout=60,
                          json={"generation": 0, "batch_key": "g0", "params": params})
        assert posted.status_code == 201, posted.text

        tally = Tally()
        finished = threading.Event()
        victim = subprocess.Popen([sys.executable, "-c", VICTIM, url, run_id], stdout=subprocess.PIPE, text=True,
                                  start_new_session=True)
        threads = [threading.Thread(target=fake_worker, args=(url, run_id, f"load-{i}", tally, finished), daemon=True)
                   for i in range(THREADS)]
        started = time.perf_counter()
        for t in threads:
            t.start()
        try:
            # mid-way, stop the victim at a moment it holds leases, then kill it
            while len(tally.accepted) < JOBS // 2 and time.perf_counter() - started < DEADLINE_S:
                time.sleep(0.02)
            held = 0
            for _ in range(100):
                os.killpg(victim.pid, signal.SIGSTOP)
                workers = {w["worker_id"]: w for w in api.get(f"{url}/api/v1/workers", timeout=10).json()["workers"]}
                held = workers.get("victim-0", {}).get("running_jobs", 0)
                # two or more: at most one of them can be a result already on its way
                if held >= 2:
                    break
                os.killpg(victim.pid, signal.SIGCONT)
                time.sleep(0.01)
            os.killpg(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
            killed_at = time.perf_counter() - started
            assert held >= 2, "the victim never held two leases"
            lines = victim.stdout.read().splitlines() if victim.stdout else []
            victim_accepted = [(ev, int(trial), "victim-0") for ev, trial in (line.split() for line in lines)]

            def all_done() -> bool:
                return api.get(f"{url}/api/v1/runs/{run_id}", timeout=10).json()["counts"]["done"] == JOBS

            while not all_done() and time.perf_counter() - started < DEADLINE_S:
                time.sleep(0.1)
            elapsed = time.perf_counter() - started
        finally:
            finished.set()
            for t in threads:
                t.join(timeout=40)
            if victim.poll() is None:
                os.killpg(victim.pid, signal.SIGKILL)
                victim.wait()

        assert not tally.errors, tally.errors[:5]
        counts = api.get(f"{url}/api/v1/runs/{run_id}", timeout=10).json()["counts"]
        assert counts == {"pending": 0, "running": 0, "done": JOBS, "failed": 0}, counts
        export = api.get(f"{url}/api/v1/runs/{run_id}/export", params={"format": "jsonl"}, timeout=30).text
        assert len(export.strip().splitlines()) == JOBS
        stored: dict[tuple[str, int], tuple[str, int]] = {}  # (evaluation, trial) -> (worker, attempts)
        cursor = None
        while True:
            query: dict[str, Any] = {"sort": "index", "limit": 1000, **({"cursor": cursor} if cursor else {})}
            page = api.get(f"{url}/api/v1/runs/{run_id}/evaluations", params=query, timeout=30).json()
            for ev in page["evaluations"]:
                for t in ev["trials"]:
                    assert t["status"] == "done", t
                    stored[(ev["id"], t["trial"])] = (t["worker_id"], t["attempts"])
            cursor = page["next_cursor"]
            if not cursor:
                break
        assert len(stored) == JOBS
        # exactly once: no job accepted twice, and every accepted result is the stored one
        acknowledged = collections.Counter((ev, trial) for ev, trial, _ in tally.accepted + victim_accepted)
        twice = [key for key, n in acknowledged.items() if n > 1]
        assert not twice, f"accepted twice: {twice[:5]}"
        for ev, trial, wid in tally.accepted + victim_accepted:
            assert stored[(ev, trial)][0] == wid, "the stored result is the accepted one"
        # the only results stored without an acknowledgement: ones the victim had in flight
        # when it was stopped (the server accepted them; the answer never reached it)
        unacknowledged = [key for key in stored if key not in acknowledged]
        assert all(stored[key][0] == "victim-0" for key in unacknowledged), unacknowledged
        assert len(unacknowledged) <= 1, unacknowledged
        retried = sum(1 for _, attempts in stored.values() if attempts > 1)
        assert retried >= 1, "the killed worker's leased jobs were redone by others"
        with capsys.disabled():
            print(
                f"\nload test: {THREADS + 1} workers, {JOBS} jobs in {elapsed:.2f} s = {JOBS / elapsed:.0f} trials/s; "
                f"claims: {len(tally.claim_ms)} ({tally.empty_claims} empty), latency p50 {pct(tally.claim_ms, 50):.1f} ms "
                f"p99 {pct(tally.claim_ms, 99):.1f} ms; results p50 {pct(tally.result_ms, 50):.1f} ms "
                f"p99 {pct(tally.result_ms, 99):.1f} ms; victim killed at {killed_at:.2f} s holding {held} job(s), "
                f"{len(victim_accepted)} done by it; {tally.lost} late results refused (409), "
                f"{tally.ignored} ignored duplicates; {retried} jobs retried after a lease expired"
            )
        assert elapsed < DEADLINE_S
